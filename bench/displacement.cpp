// Fusion by residual displacement (geometry/displacement.hpp): seconds per sub-stage, region
// size, faces in and out, per view of the loop's main schedule, on a degraded spot whose views
// are asked for the high-quality spot's normals (the "reference geometry" experiment of issue 16).
//
// Usage: bench_displacement [view_size] [views] [max_edge_pixels] [phong_shape]   (defaults 1024,
// 4, and DisplacementOptions' defaults)
//
// Input: examples/spot/spot.obj normalized (core/transform.hpp) is the reference (HQ); the mesh
// that is refined (LQ) is its degrade() copy at 20% of the faces (eval/degrade.hpp, no blur: only
// geometry matters here). Views: the main schedule's first `views` (yaw 0, 90, 180, 270 at pitch
// 0, then pitch 45 and −45), each fitted with fit_camera to the LQ mesh at view_size². Per view,
// as the loop does it:
//   render   MeshRenderer of the current mesh (BVH build included), the view and the far side
//            (opposite_camera) for the thickness guard
//   l0       l0_smooth_normals of the rendered normals (DESIGN.md's λ = 0.25, κ = 2)
//   blend    null: the current mesh's face normals; target: n_HQ, the HQ mesh's rendered normals
//            at that camera (the "predicted" normals), n_r where HQ misses
//   displace displace_view with DisplacementOptions' defaults (but those given as arguments),
//            refinement mask all ones
// The displaced mesh is the next view's current mesh, with the state carried along. The first
// row ("identity") runs view 1 with target = null and checks that the mesh comes back identical.
// Columns: region |R| = unknowns, CG iterations, wall seconds of displace_view's sub-stages, its
// CPU seconds (all threads: on a busy machine the wall clock also counts other work), wall
// seconds of the stages around it, faces in → out, vertices moved, step halvings of the flip guard,
// throughput (unknowns per second of the solve), and the error against HQ at that view before →
// after it, over the pixels foreground in both: median |z − z_HQ| in pixels, and the median angle
// between the rendered normals in degrees.

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <vector>

#include "core/camera.hpp"
#include "core/transform.hpp"
#include "eval/degrade.hpp"
#include "geometry/displacement.hpp"
#include "geometry/l0_smoothing.hpp"
#include "geometry/normal_blend.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"

namespace {

using Clock = std::chrono::steady_clock;

double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

double median_depth_error(const e3d::GBuffer& a, const e3d::GBuffer& hq, double ps) {
  std::vector<double> e;
  for (std::size_t i = 0; i < a.depth.data().size(); ++i) {
    if (a.foreground.data()[i] > 0.5f && hq.foreground.data()[i] > 0.5f) {
      e.push_back(std::abs(a.depth.data()[i] - hq.depth.data()[i]) / ps);
    }
  }
  if (e.empty()) return 0.0;
  std::nth_element(e.begin(), e.begin() + static_cast<std::ptrdiff_t>(e.size() / 2), e.end());
  return e[e.size() / 2];
}

// Median angle in degrees between the rendered normals of `a` and of `hq` over pixels foreground
// in both: the detail that depth alone does not show.
double median_normal_error(const e3d::GBuffer& a, const e3d::GBuffer& hq) {
  std::vector<double> e;
  for (std::size_t i = 0; i < a.depth.data().size(); ++i) {
    if (a.foreground.data()[i] > 0.5f && hq.foreground.data()[i] > 0.5f) {
      double dot = 0.0;
      for (int k = 0; k < 3; ++k)
        dot += double{a.normal.data()[3 * i + k]} * hq.normal.data()[3 * i + k];
      e.push_back(std::acos(std::clamp(dot, -1.0, 1.0)) * 180.0 / 3.14159265358979);
    }
  }
  if (e.empty()) return 0.0;
  std::nth_element(e.begin(), e.begin() + static_cast<std::ptrdiff_t>(e.size() / 2), e.end());
  return e[e.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  const int size = argc > 1 ? std::atoi(argv[1]) : 1024;
  const int views = argc > 2 ? std::atoi(argv[2]) : 4;
  e3d::DisplacementOptions options;
  if (argc > 3) options.max_edge_pixels = std::atof(argv[3]);
  if (argc > 4) options.phong_shape = std::atof(argv[4]);
  if (size < 32 || views < 1 || views > 12) {
    std::fprintf(stderr, "usage: bench_displacement [view_size >= 32] [views 1..12]\n");
    return 1;
  }
  e3d::Mesh hq = e3d::read_mesh(E3D_EXAMPLES_DIR "/spot/spot.obj");
  e3d::normalize_mesh(hq);
  e3d::DegradeOptions dopt;
  dopt.blur_sigma = 0.0;
  const e3d::Mesh lq = e3d::degrade(hq, dopt);
  const e3d::MeshRenderer hq_renderer(hq);
  std::printf(
      "spot: HQ %zu faces, LQ %zu faces; %d² views; max_edge_pixels %g, phong_shape %g; %d OpenMP "
      "threads\n\n",
      hq.faces.size(), lq.faces.size(), size, options.max_edge_pixels, options.phong_shape,
      omp_get_max_threads());
  std::printf(
      "| view | unknowns | CG | region s | solve s | subdiv s | move s | normals s | displace s "
      "| cpu s "
      "| render s | l0 s | blend s | faces in → out | moved | halved | Mpx/s solve | depth err px "
      "| normal err ° |\n");
  std::printf(
      "|------|---------:|---:|---------:|--------:|---------:|-------:|----------:|-----------:"
      "|------:"
      "|---------:|-----:|--------:|---------------:|------:|-------:|------------:|-------------:|"
      "-------------:|\n");

  std::vector<std::pair<double, double>> angles;
  for (const double pitch : {0.0, 45.0, -45.0}) {
    for (const double yaw : {0.0, 90.0, 180.0, 270.0}) angles.emplace_back(yaw, pitch);
  }
  e3d::Mesh current = lq;
  e3d::DisplacementState state;
  for (int v = -1; v < views; ++v) {
    const bool identity = v < 0;
    const auto [yaw, pitch] = angles[static_cast<std::size_t>(std::max(v, 0))];
    const e3d::Camera cam = e3d::fit_camera(lq, yaw, pitch, size, size);
    const double ps = e3d::pixel_size(cam);
    auto t0 = Clock::now();
    const e3d::MeshRenderer renderer(current);
    e3d::DisplacementView view;
    view.render = renderer.render(cam);
    view.far_render = renderer.render(e3d::opposite_camera(cam));
    const double t_render = since(t0);
    t0 = Clock::now();
    const e3d::Image base = e3d::l0_smooth_normals(view.render.normal, view.render.foreground);
    const double t_l0 = since(t0);
    t0 = Clock::now();
    const e3d::GBuffer ref = hq_renderer.render(cam);
    e3d::Image predicted = view.render.normal;
    for (std::size_t i = 0; i < ref.foreground.data().size(); ++i) {
      if (ref.foreground.data()[i] > 0.5f) {
        for (int k = 0; k < 3; ++k) predicted.data()[3 * i + k] = ref.normal.data()[3 * i + k];
      }
    }
    // As the loop does for a backend of surface normals (pipeline/refine_geometry.cpp): the
    // prediction against the mesh's face normals. The L0 base is timed, as the loop computes it.
    view.null_normals = e3d::face_normal_image(view.render, current);
    view.target_normals = identity ? view.null_normals : predicted;
    view.refine_mask = e3d::Image(size, size, 1, 1.0f);
    const double t_blend = since(t0);
    const double err_before = median_depth_error(view.render, ref, ps);
    e3d::DisplacementState scratch = state;
    const std::clock_t c0 = std::clock();
    const e3d::DisplacementResult r =
        e3d::displace_view(current, view, identity ? scratch : state, options);
    const double cpu = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    const e3d::DisplacementStats& s = r.stats;
    const e3d::GBuffer after = e3d::MeshRenderer(r.mesh).render(cam);
    const double err_after = median_depth_error(after, ref, ps);
    const double angle_before = median_normal_error(view.render, ref);
    const double angle_after = median_normal_error(after, ref);
    char name[32];
    if (identity) {
      const bool same = r.mesh.positions == current.positions && r.mesh.faces == current.faces &&
                        r.mesh.normals == current.normals && scratch == state;
      std::snprintf(name, sizeof(name), "identity%s", same ? "" : " (DIFFERS)");
    } else {
      std::snprintf(name, sizeof(name), "%d (%g,%g)", v + 1, yaw, pitch);
    }
    std::printf(
        "| %s | %8lld | %2d | %8.3f | %7.3f | %8.3f | %6.3f | %9.3f | %10.3f | %5.2f | %8.3f | "
        "%4.2f | "
        "%7.3f | %lld → %lld%s | %lld | %lld | %11.2f | %.3f → %.3f | %.2f → %.2f |\n",
        name, static_cast<long long>(s.region_pixels), s.cg_iterations, s.seconds_region,
        s.seconds_solve, s.seconds_subdivide, s.seconds_move, s.seconds_normals, s.seconds_total,
        cpu, t_render, t_l0, t_blend, static_cast<long long>(s.faces_in),
        static_cast<long long>(s.faces_out), s.cap_hit ? " (cap)" : "",
        static_cast<long long>(s.vertices_moved), static_cast<long long>(s.flip_halvings),
        s.seconds_solve > 0.0 ? 1e-6 * static_cast<double>(s.region_pixels) / s.seconds_solve : 0.0,
        err_before, err_after, angle_before, angle_after);
    std::fflush(stdout);
    if (!identity) current = r.mesh;
  }
  return 0;
}
