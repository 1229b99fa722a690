// Regularized BiNI (geometry/bini.hpp): time, outer and CG iterations and final energy on normal
// maps of the example asset and of a bumpy sphere, with and without the depth prior.
//
// Usage: bench_bini [max_size] [min_size]   (sizes 256, 512, 1024, 1188 within the range;
// default 1188 and 256). 1188² is the size of the numpy reference map.
//
// Maps: examples/spot/spot.obj normalized (core/transform.hpp), camera fitted at yaw 30,
// pitch 20; an icosphere(8) (1,310,720 faces, the "1M-face sphere") of radius 0.5 with a
// radial bump 0.02·sin(12x)·sin(12y)·sin(12z), smooth area-weighted normals, camera fitted at
// (0, 0). "cpu" is the CPU time of the process (all threads): with one thread it is the number to
// trust on a machine shared with other work.
// The prior is the rendered depth itself (λ1 = 0.008, no kept mask); "none" integrates the
// normals alone. Options are BiniOptions' defaults with pixel_size from the camera, except as
// set by the environment: JACOBI=1, IC=1 or MG=1 pick the preconditioner (default: the
// library's), UNSCALED=1 turns scale_by_normal_z off, MINNZ=v sets min_normal_z, TRACE=1 prints
// energy and CG iterations per outer iteration. OMP_NUM_THREADS sets the threads.

#include <omp.h>

#include <time.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "core/camera.hpp"
#include "core/primitives.hpp"
#include "core/transform.hpp"
#include "geometry/bini.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"

namespace {

double cpu_seconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

e3d::Mesh bumpy_sphere() {
  e3d::Mesh m = e3d::make_icosphere(8, 0.5f);
  for (auto& p : m.positions) {
    const Eigen::Vector3f u = p.normalized();
    const float bump =
        0.02f * std::sin(12.0f * u.x()) * std::sin(12.0f * u.y()) * std::sin(12.0f * u.z());
    p = u * (0.5f + bump);
  }
  m.normals.clear();
  m.normal_faces.clear();
  return m;
}

void run(const char* name, const e3d::MeshRenderer& renderer, const e3d::Mesh& mesh, double yaw,
         double pitch, int size) {
  const e3d::Camera cam = e3d::fit_camera(mesh, yaw, pitch, size, size);
  const e3d::GBuffer gb = renderer.render(cam);
  for (const bool prior : {false, true}) {
    e3d::BiniInput in;
    in.normals = gb.normal;
    in.mask = gb.foreground;
    if (prior) in.prior_depth = gb.depth;
    e3d::BiniOptions o;
    o.pixel_size = e3d::pixel_size(cam);
    o.throw_on_max_iterations = false;
    o.scale_by_normal_z = std::getenv("UNSCALED") == nullptr;
    if (std::getenv("JACOBI")) o.preconditioner = e3d::BiniPreconditioner::kJacobi;
    if (std::getenv("IC")) o.preconditioner = e3d::BiniPreconditioner::kIncompleteCholesky;
    if (std::getenv("MG")) o.preconditioner = e3d::BiniPreconditioner::kMultigrid;
    if (std::getenv("MINNZ")) o.min_normal_z = std::atof(std::getenv("MINNZ"));
    if (std::getenv("TRACE"))
      o.progress = [](int it, double e, int cg) { std::printf("  %d %.9g %d\n", it, e, cg); };
    const double c0 = cpu_seconds();
    const auto t0 = std::chrono::steady_clock::now();
    const e3d::BiniResult r = e3d::integrate_bini(in, o);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double cpu = cpu_seconds() - c0;
    std::printf("%-6s %5d² %8d  %-5s %8.3f s %8.3f s %5d %7lld %s %14.6g %9.1f\n", name, size,
                r.unknowns, prior ? "prior" : "none", s, cpu, r.outer_iterations,
                static_cast<long long>(r.cg_iterations), r.converged ? "yes" : "no ",
                r.energy.back(),
                1e6 * s / static_cast<double>(r.cg_iterations + r.outer_iterations) /
                    static_cast<double>(r.unknowns) * 1e3);
    std::fflush(stdout);
  }
}

}  // namespace

int main(int argc, char** argv) {
  const int max_size = argc > 1 ? std::atoi(argv[1]) : 1188;
  const int min_size = argc > 2 ? std::atoi(argv[2]) : 256;
  e3d::Mesh spot = e3d::read_mesh(std::string(E3D_EXAMPLES_DIR) + "/spot/spot.obj");
  e3d::normalize_mesh(spot);
  const e3d::Mesh sphere = bumpy_sphere();
  const e3d::MeshRenderer spot_renderer(spot);
  const e3d::MeshRenderer sphere_renderer(sphere);
  std::printf("threads %d\n", omp_get_max_threads());
  std::printf(
      "mesh   size   unknowns  prior     time        cpu outer      CG conv   final energy  "
      "ns/(px·it)\n");
  for (const int size : {256, 512, 1024, 1188}) {
    if (size > max_size) break;
    if (size < min_size) continue;
    run("spot", spot_renderer, spot, 30.0, 20.0, size);
    run("sphere", sphere_renderer, sphere, 0.0, 0.0, size);
  }
  return 0;
}
