// The loop with its default fusion, residual displacement (issue 16), on the degraded example at
// a low resolution: the input's UV charts and texture size survive a full refine, and the result
// is the same bytes whatever the thread count.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <numeric>
#include <sstream>
#include <vector>

#include "../temp_dir.hpp"
#include "eval/degrade.hpp"
#include "io/mesh_io.hpp"
#include "pipeline/refine.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

Mesh degraded_spot() {
  return degrade(read_mesh(fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj"), DegradeOptions{});
}

RefineConfig small_config() {
  RefineConfig c;
  c.run.resolution = 128;
  c.run.max_views = 2;
  c.views.planner.pool_size = 20;
  c.views.planner.scoring_resolution = 64;
  c.sampler.steps = 6;
  c.output.options.export_faces = 20'000;
  return c;
}

// Charts: connected components of faces sharing UV indices.
int chart_count(const Mesh& m) {
  std::vector<int> parent(m.uvs.size());
  std::iota(parent.begin(), parent.end(), 0);
  const auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (const Eigen::Vector3i& f : m.uv_faces) {
    parent[find(f[1])] = find(f[0]);
    parent[find(f[2])] = find(f[0]);
  }
  std::vector<char> root(m.uvs.size(), 0);
  int charts = 0;
  for (const Eigen::Vector3i& f : m.uv_faces) {
    const int r = find(f[0]);
    if (!root[r]) {
      root[r] = 1;
      ++charts;
    }
  }
  return charts;
}

std::string bytes_of(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(DisplacementLoop, FullRefineKeepsTheInputsUvChartsAndTextureSize) {
  const fs::path dir = testing_fixture::fresh_dir("e3d_displacement_loop", "uvs", false);
  const Mesh lq = degraded_spot();
  RefineConfig config = small_config();
  // Without the built-in colour fix the 6-step views change enough to subdivide (with it they
  // only move vertices at this size), and the charts must survive subdivision.
  config.sampler.color_fix_sigma = 0.0;
  const RefineResult r = refine_mesh(lq, config, dir);
  std::int64_t moved = 0;
  for (const RefineViewRecord& v : r.views) {
    moved += v.vertices_moved;
    if (v.type != RefineType::kSignificant && v.type != RefineType::kMinor) continue;
    for (const char* name : {"normals_pred.png", "change_region.png", "delta_depth.exr"}) {
      EXPECT_TRUE(fs::exists(dir / v.folder / name)) << v.folder << "/" << name;
    }
    // The displacement reads the prediction itself: no L0 base or blend is made or written.
    EXPECT_FALSE(fs::exists(dir / v.folder / "normals_blend.png")) << v.folder;
    if (v.vertices_moved > 0) {
      EXPECT_TRUE(fs::exists(dir / v.folder / "mesh.ply")) << v.folder;
    }
  }
  EXPECT_GT(moved, 0) << "the built-in normals should move the surface";
  ASSERT_TRUE(r.mesh.has_uvs());
  EXPECT_GT(r.mesh.faces.size(), lq.faces.size());  // subdivided where the views asked
  // Read back as a user would, both through the GLB writer and reader.
  write_mesh(dir / "lq.glb", lq);
  const Mesh in = read_mesh(dir / "lq.glb");
  const Mesh out = read_mesh(dir / "refined.glb");
  EXPECT_EQ(chart_count(out), chart_count(in));
  ASSERT_EQ(out.materials.size(), in.materials.size());
  for (std::size_t i = 0; i < in.materials.size(); ++i) {
    ASSERT_TRUE(out.materials[i].base_color_texture && in.materials[i].base_color_texture);
    EXPECT_EQ(out.materials[i].base_color_texture->width(),
              in.materials[i].base_color_texture->width());
    EXPECT_EQ(out.materials[i].base_color_texture->height(),
              in.materials[i].base_color_texture->height());
    EXPECT_EQ(out.materials[i].name, in.materials[i].name);
  }
  fs::remove_all(dir);
}

TEST(DisplacementLoop, OneAndTwoThreadsGiveTheSameBytes) {
  const Mesh lq = degraded_spot();
  std::string glb[2];
  for (int threads : {1, 2}) {
    const fs::path dir = testing_fixture::fresh_dir("e3d_displacement_loop",
                                                    "threads" + std::to_string(threads), false);
    RefineConfig c = small_config();
    c.run.threads = threads;
    (void)refine_mesh(lq, c, dir);
    glb[threads - 1] = bytes_of(dir / "refined.glb");
    fs::remove_all(dir);
  }
  ASSERT_FALSE(glb[0].empty());
  EXPECT_TRUE(glb[0] == glb[1]) << "refined.glb differs between 1 and 2 threads";
}

}  // namespace
}  // namespace e3d
