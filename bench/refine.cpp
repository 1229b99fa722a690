// The refinement loop per stage (pipeline/refine.hpp): seconds of render, plan, sampler, normals,
// BiNI, fusion and projection for every refined view, and of the export, on the example.
//
// Usage: bench_refine [resolution ...]   (default 512; e.g. `bench_refine 512 1024`)
// Environment: MAX_VIEWS=n stops after n refined views (default: the planner's own stop).
// Each run writes its run directory under the system temporary directory and removes it.

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "io/mesh_io.hpp"
#include "pipeline/refine.hpp"

int main(int argc, char** argv) {
  std::vector<int> sizes;
  for (int i = 1; i < argc; ++i) sizes.push_back(std::atoi(argv[i]));
  if (sizes.empty()) sizes.push_back(512);
  const e3d::Mesh spot = e3d::read_mesh(std::string(E3D_EXAMPLES_DIR) + "/spot/spot.obj");
  const char* stages[] = {"render", "plan", "sampler", "normals", "bini", "fusion", "projection"};
  for (const int size : sizes) {
    e3d::RefineConfig config;
    config.run.resolution = size;
    if (const char* mv = std::getenv("MAX_VIEWS")) config.run.max_views = std::atoi(mv);
    const auto dir = std::filesystem::temp_directory_path() /
                     ("e3d_bench_refine_" + std::to_string(size) + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir);
    const e3d::RefineResult r = e3d::refine_mesh(spot, config, dir);
    std::printf("\nspot at %d px per view: %zu views proposed, export %.1f s, total %.1f s\n", size,
                r.views.size(), r.seconds_export, r.seconds_total);
    std::printf("view  yaw  pitch type        ");
    for (const char* s : stages) std::printf("%10s", s);
    std::printf("%10s\n", "no model");
    std::map<std::string, double> sum;
    int refined = 0;
    for (const auto& v : r.views) {
      if (v.type == e3d::RefineType::kSkip) continue;
      ++refined;
      std::printf("%4d %4.0f %6.0f %-11s", v.order + 1, v.angles.yaw_deg, v.angles.pitch_deg,
                  e3d::to_string(v.type));
      double no_model = 0.0;
      for (const char* s : stages) {
        const auto it = v.seconds.find(s);
        const double t = it == v.seconds.end() ? 0.0 : it->second;
        sum[s] += t;
        if (std::string(s) != "sampler") no_model += t;
        std::printf("%10.2f", t);
      }
      sum["no model"] += no_model;
      std::printf("%10.2f\n", no_model);
    }
    std::printf("mean over %d refined views     ", refined);
    for (const char* s : stages) std::printf("%10.2f", refined ? sum[s] / refined : 0.0);
    std::printf("%10.2f\n", refined ? sum["no model"] / refined : 0.0);
    std::filesystem::remove_all(dir);
  }
  return 0;
}
