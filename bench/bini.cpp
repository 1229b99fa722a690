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
//
// Reference mode: bench_bini ref DATA_DIR REF_DIR [REPEATS]
// integrates one of Cao et al.'s published example maps (DATA_DIR/normal_map.png and mask.png,
// e.g. data/Fig5_owl of github.com/xucao-42/bilateral_normal_integration) with the reference's
// parameters (k = 2, outer tolerance 1e−4, CG tolerance 1e−3, caps 150 / 5000, no prior, pixel
// size 1) and the map decoded and used as the reference uses it (RGB, n = 2c − 1, not normalized,
// n_z not clamped: min_normal_z −1; the axes are e3d's, see apps/integrate.cpp). MINNZ=v
// normalizes and clamps n_z at v (as bench/bini_reference.py --min-nz v does); NORMALIZE=1 only
// normalizes (--normalize there). JACOBI=1 picks the Jacobi preconditioner. REF_DIR is
// where bench/bini_reference.py wrote the reference's run: its summary.json gives the reference's
// time for the ratio column; our depth (pixel units, NaN off the mask) is written to
// REF_DIR/e3d_depth.npy for bench/bini_compare.py. REPEATS (default 1) runs the
// solve that many times and prints each. K=v, TOL=v, CGTOL=v and MAXOUTER=n override k, the outer
// and CG tolerances and the outer cap. In both modes PREDICT=0 turns BiniOptions::predict_start
// off (CG warm-started from the last z alone, as the reference does).

#include <omp.h>

#include <time.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "core/camera.hpp"
#include "core/image_io.hpp"
#include "core/primitives.hpp"
#include "core/transform.hpp"
#include "geometry/bini.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"

namespace {

bool env_is(const char* name, const char* value) {
  const char* v = std::getenv(name);
  return v != nullptr && std::string(v) == value;
}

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
    o.predict_start = !env_is("PREDICT", "0");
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

// H×W float64 .npy (version 1.0), NaN where `mask` is 0.
void write_npy(const std::string& path, const e3d::Image& depth, const e3d::Image& mask) {
  std::string header = "{'descr': '<f8', 'fortran_order': False, 'shape': (" +
                       std::to_string(depth.height()) + ", " + std::to_string(depth.width()) +
                       "), }";
  while ((10 + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::ofstream out(path, std::ios::binary);
  out.write("\x93NUMPY\x01\x00", 8);
  const auto len = static_cast<std::uint16_t>(header.size());
  const char len_bytes[2] = {static_cast<char>(len & 0xff), static_cast<char>(len >> 8)};
  out.write(len_bytes, 2);
  out.write(header.data(), static_cast<std::streamsize>(header.size()));
  for (std::size_t i = 0; i < depth.pixel_count(); ++i) {
    const double v = mask.data()[i] > 0.5f ? static_cast<double>(depth.data()[i])
                                           : std::numeric_limits<double>::quiet_NaN();
    out.write(reinterpret_cast<const char*>(&v), sizeof v);
  }
  if (!out) throw std::runtime_error("cannot write " + path);
}

int run_reference(const std::string& data, const std::string& ref, int repeats) {
  const e3d::Image raw = e3d::read_image(data + "/normal_map.png");
  const e3d::Image mask_raw = e3d::read_image(data + "/mask.png");
  e3d::BiniInput in;
  in.normals = e3d::Image(raw.height(), raw.width(), 3);
  in.mask = e3d::Image(raw.height(), raw.width(), 1);
  for (int y = 0; y < raw.height(); ++y) {
    for (int x = 0; x < raw.width(); ++x) {
      for (int c = 0; c < 3; ++c) in.normals.at(y, x, c) = 2.0f * raw.at(y, x, c) - 1.0f;
      in.mask.at(y, x) = mask_raw.at(y, x, 0) > 0.0f ? 1.0f : 0.0f;  // reference: nonzero
    }
  }
  e3d::BiniOptions o;
  o.k = std::getenv("K") ? std::atof(std::getenv("K")) : 2.0;
  o.outer_tolerance = std::getenv("TOL") ? std::atof(std::getenv("TOL")) : 1e-4;
  o.cg_tolerance = std::getenv("CGTOL") ? std::atof(std::getenv("CGTOL")) : 1e-3;
  o.max_outer_iterations = std::getenv("MAXOUTER") ? std::atoi(std::getenv("MAXOUTER")) : 150;
  o.max_cg_iterations = 5000;
  o.lambda1 = 0.0;
  o.lambda2 = 0.0;
  o.min_normal_z = std::getenv("MINNZ") ? std::atof(std::getenv("MINNZ")) : -1.0;
  o.normalize_normals = std::getenv("NORMALIZE") != nullptr || std::getenv("MINNZ") != nullptr;
  o.throw_on_max_iterations = false;
  if (std::getenv("JACOBI")) o.preconditioner = e3d::BiniPreconditioner::kJacobi;
  o.predict_start = !env_is("PREDICT", "0");
  if (std::getenv("TRACE"))
    o.progress = [](int it, double e, int cg) { std::printf("  %d %.9g %d\n", it, e, cg); };
  double ref_seconds = 0.0;
  double ref_cpu = 0.0;
  std::ifstream summary(ref + "/summary.json");
  if (summary) {
    const nlohmann::json j = nlohmann::json::parse(summary);
    ref_seconds = j.at("seconds").get<double>();
    ref_cpu = j.at("cpu").get<double>();
    std::printf("reference: %.3f s (cpu %.3f s), %d outer, %d CG, final energy %.9g\n", ref_seconds,
                ref_cpu, j.at("outer").get<int>(), j.at("cg").get<int>(),
                j.at("energy").get<double>());
  }
  std::printf("threads %d, k %g, outer tol %g, min_normal_z %g, normalized %s\n",
              omp_get_max_threads(), o.k, o.outer_tolerance, o.min_normal_z,
              o.normalize_normals ? "yes" : "no");
  std::printf(
      "map          size   unknowns     time        cpu outer      CG conv   final energy  "
      "ratio(time) ratio(cpu)\n");
  e3d::BiniResult r;
  for (int rep = 0; rep < repeats; ++rep) {
    const double c0 = cpu_seconds();
    const auto t0 = std::chrono::steady_clock::now();
    r = e3d::integrate_bini(in, o);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double cpu = cpu_seconds() - c0;
    std::printf("%-10s %4d×%-4d %8d %8.3f s %8.3f s %5d %7lld %s %14.9g %9.1f× %9.1f×\n",
                data.substr(data.find_last_of('/') + 1).c_str(), raw.width(), raw.height(),
                r.unknowns, s, cpu, r.outer_iterations, static_cast<long long>(r.cg_iterations),
                r.converged ? "yes" : "no ", r.energy.back(), ref_seconds / s, ref_cpu / cpu);
    std::fflush(stdout);
  }
  write_npy(ref + "/e3d_depth.npy", r.depth, in.mask);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]) == "ref") {
    if (argc < 4) {
      std::fprintf(stderr, "usage: bench_bini ref DATA_DIR REF_DIR [REPEATS]\n");
      return 2;
    }
    return run_reference(argv[2], argv[3], argc > 4 ? std::atoi(argv[4]) : 1);
  }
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
