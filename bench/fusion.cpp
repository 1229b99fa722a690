// Fusion by screened Poisson (geometry/fusion.hpp): seconds per stage, points and faces out, on the
// example asset with patches from the 12 main views.
//
// Usage: bench_fusion [view_size] [points] [depths]   (defaults 1024, 1000000, "9,8")
//
// Input: examples/spot/spot.obj normalized (core/transform.hpp). Each view of the main schedule
// (yaw 0, 90, 180, 270 × pitch 0, 45, −45; views/presets.hpp main_schedule(), spelled out here
// because the benchmark does not link elevate3d_views) is fitted with fit_camera at view_size²,
// rendered with MeshRenderer, and its rendered depth and normals with the foreground as "kept"
// become a patch (geometry/unproject.hpp patch_mesh). Then fuse_patches with the 12 cameras and
// the 12 patches, FusionOptions' defaults except the point count and the octree depth.
//
// Columns: the stage timings of FusionStats (remove = frontal_faces + remove_faces; clean =
// islands, concatenation, weld and components; sample; poisson), the total, the points, the faces
// out, and a check of the result: the depth of the fused mesh against the input's, rendered from
// the 12 views, over the pixels that are foreground in both, as median and 99th percentile of
// |Δdepth| in % of the input's bounding-box diagonal. The patches keep the pixels at depth
// discontinuities (no reliability filter here), whose stretched triangles become walls in the
// reconstruction; the 99th percentile shows them.
// THREADS sets FusionOptions::threads (Poisson; default 0: all). On a machine shared with other
// work, OMP_WAIT_POLICY=passive keeps OpenMP threads from spinning.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "core/camera.hpp"
#include "core/transform.hpp"
#include "geometry/fusion.hpp"
#include "geometry/unproject.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"

namespace {

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const auto k = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

}  // namespace

int main(int argc, char** argv) {
  const int size = argc > 1 ? std::atoi(argv[1]) : 1024;
  const long long points = argc > 2 ? std::atoll(argv[2]) : 1'000'000;
  std::vector<int> depths;
  {
    std::stringstream ss(argc > 3 ? argv[3] : "9,8");
    std::string item;
    while (std::getline(ss, item, ',')) depths.push_back(std::atoi(item.c_str()));
  }
  const char* threads_env = std::getenv("THREADS");
  const int threads = threads_env ? std::atoi(threads_env) : 0;
  if (size < 16 || points < 10 || depths.empty()) {
    std::fprintf(stderr, "usage: bench_fusion [view_size >= 16] [points >= 10] [depths]\n");
    return 1;
  }

  e3d::Mesh spot = e3d::read_mesh(E3D_EXAMPLES_DIR "/spot/spot.obj");
  e3d::normalize_mesh(spot);
  const double diag = e3d::bounding_box(spot).diagonal();

  const auto t0 = std::chrono::steady_clock::now();
  const e3d::MeshRenderer renderer(spot);
  std::vector<e3d::Camera> cameras;
  std::vector<e3d::GBuffer> input_views;
  std::vector<e3d::Mesh> patches;
  long long patch_faces = 0;
  for (const double pitch : {0.0, 45.0, -45.0}) {
    for (const double yaw : {0.0, 90.0, 180.0, 270.0}) {
      cameras.push_back(e3d::fit_camera(spot, yaw, pitch, size, size));
      input_views.push_back(renderer.render(cameras.back()));
      const e3d::GBuffer& g = input_views.back();
      patches.push_back(e3d::patch_mesh(g.depth, g.normal, g.foreground, cameras.back()));
      patch_faces += static_cast<long long>(patches.back().faces.size());
    }
  }
  const double seconds_patches =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "spot (%zu faces), 12 main views at %d², patches: %lld faces (%.2f s to render and "
      "triangulate), %lld points, threads %d\n\n",
      spot.faces.size(), size, patch_faces, seconds_patches, points, threads);
  std::printf(
      "| depth | remove s | clean s | sample s | poisson s | total s |    points | "
      "faces out | faces cleaned | depth err p50 / p99 (%% diag) |\n");
  std::printf(
      "|------:|---------:|--------:|---------:|----------:|--------:|----------:|"
      "----------:|--------------:|------------------------------|\n");
  for (const int depth : depths) {
    e3d::FusionOptions opt;
    opt.sample_points = points;
    opt.octree_depth = depth;
    opt.threads = threads;
    e3d::FusionStats s;
    const e3d::Mesh fused = e3d::fuse_patches(spot, cameras, patches, opt, &s);
    const double total = s.seconds_remove + s.seconds_clean + s.seconds_sample + s.seconds_poisson;

    const e3d::MeshRenderer fused_renderer(fused);
    std::vector<double> err;
    for (std::size_t v = 0; v < cameras.size(); ++v) {
      const e3d::GBuffer g = fused_renderer.render(cameras[v]);
      const e3d::GBuffer& in = input_views[v];
      for (int y = 0; y < size; ++y) {
        for (int x = 0; x < size; ++x) {
          if (g.foreground.at(y, x) > 0.5f && in.foreground.at(y, x) > 0.5f) {
            err.push_back(std::abs(g.depth.at(y, x) - in.depth.at(y, x)) / diag * 100.0);
          }
        }
      }
    }
    std::printf(
        "| %5d | %8.2f | %7.2f | %8.2f | %9.2f | %7.2f | %9lld | %9lld | %13lld | "
        "%.3f / %.3f |\n",
        depth, s.seconds_remove, s.seconds_clean, s.seconds_sample, s.seconds_poisson, total,
        static_cast<long long>(s.points), static_cast<long long>(s.faces_out),
        static_cast<long long>(s.faces_cleaned), quantile(err, 0.5), quantile(err, 0.99));
    std::fflush(stdout);
  }
  return 0;
}
