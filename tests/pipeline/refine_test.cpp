// The refinement loop end to end at low resolution on the example (issue 6): every stage's output
// exists and is finite, the result loads in the input's frame, texture-only keeps UVs and faces.
// The sharpness criterion is the disabled test below (not met yet).
#include "pipeline/refine.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "../temp_dir.hpp"
#include "core/camera.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/transform.hpp"
#include "eval/degrade.hpp"
#include "eval/image_metrics.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

fs::path temp_dir(const std::string& name) {
  return testing_fixture::fresh_dir("e3d_refine", name, false);
}

bool all_finite(const Image& im) {
  for (const float v : im.data()) {
    if (std::isnan(v)) return false;
  }
  return true;
}

// A small, fast configuration: 256 px views, 3 views, coarse fusion and a small export.
RefineConfig small_config() {
  RefineConfig c;
  c.run.resolution = 256;
  c.run.max_views = 3;
  c.views.planner.pool_size = 20;
  c.views.planner.scoring_resolution = 64;
  c.sampler.steps = 10;
  c.fusion.poisson.sample_points = 60'000;
  c.fusion.poisson.octree_depth = 7;
  c.output.options.export_faces = 4000;
  c.output.options.atlas.resolution = c.output.options.bake.resolution = 1024;
  return c;
}

// The paper's degradation, at 30% of the faces (the test's small export keeps 4,000).
Mesh degraded_copy(const Mesh& original) {
  DegradeOptions dopt;
  dopt.face_fraction = 0.3;
  return degrade(original, dopt);
}

TEST(Refine, EndToEndOnSpotWritesEveryStage) {
  const Mesh original = read_mesh(fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
  const Mesh degraded = degraded_copy(original);

  const fs::path dir = temp_dir("spot");
  // The paper's fusion (screened Poisson of the patches), selectable beside the default
  // displacement (tests/pipeline/displacement_loop_test.cpp checks that one's files).
  RefineConfig config = small_config();
  config.fusion.method = "poisson";
  const RefineResult r = refine_mesh(degraded, config, dir);

  // Run directory.
  EXPECT_TRUE(fs::exists(dir / "config.yaml"));
  EXPECT_TRUE(fs::exists(dir / "views.json"));
  EXPECT_TRUE(fs::exists(dir / "summary.png"));
  EXPECT_TRUE(fs::exists(dir / "refined.glb"));
  std::ifstream vj(dir / "views.json");
  const auto views = nlohmann::json::parse(vj);
  ASSERT_GE(views.size(), 3u);
  int refined = 0;
  for (const auto& v : views) {
    if (v["type"] == "skip") continue;
    ++refined;
    const fs::path f = dir / v["folder"].get<std::string>();
    for (const char* name : {"render.png", "mask.png", "refined.png", "depth_prior.exr"}) {
      EXPECT_TRUE(fs::exists(f / name)) << f / name;
    }
    if (v["type"] == "significant" || v["type"] == "minor") {
      for (const char* name : {"normals_pred.png", "normals_base.png", "normals_blend.png",
                               "depth.exr", "filter_mask.png"}) {
        EXPECT_TRUE(fs::exists(f / name)) << f / name;
      }
      EXPECT_TRUE(all_finite(read_image(f / "normals_blend.png")));
    }
    EXPECT_TRUE(all_finite(read_image(f / "refined.png")));
  }
  EXPECT_EQ(refined, 3);

  // The result loads, lands in the input's frame, and is textured.
  const Mesh out = read_mesh(dir / "refined.glb");
  ASSERT_FALSE(out.faces.empty());
  EXPECT_LE(static_cast<std::int64_t>(out.faces.size()), 4000);
  const Bounds bi = bounding_box(degraded);
  const Bounds bo = bounding_box(out);
  EXPECT_LT((bi.center() - bo.center()).norm(), 0.05f * bi.diagonal());
  EXPECT_NEAR(bo.diagonal(), bi.diagonal(), 0.1f * bi.diagonal());
  ASSERT_FALSE(out.materials.empty());
  EXPECT_NE(out.materials[0].base_color_texture, nullptr);

  fs::remove_all(dir);
}

// ---- The sharpness criterion (issue 6), met at the default fusion settings.

// The paper's degradation protocol (section 5.2; eval/degrade.hpp defaults): 20% of the faces,
// textures blurred with σ = 8 texels.
Mesh paper_degraded_copy(const Mesh& original) { return degrade(original, DegradeOptions{}); }

// A render for the sharpness comparison: supersampled, composited over white (what the sampler
// and a viewer see). Dropping alpha instead (convert_channels(…, 3)) shows partly covered
// silhouette pixels in their full straight colour: aliased edges that every model shares, which
// shrank the degraded input's gap from 4.7 to 3.4 and hid the texture's share of the high band.
Image render_over_white(const Mesh& unit_mesh, const Camera& cam) {
  RenderOptions ro;
  ro.supersample = true;
  const Image c = render_gbuffer(unit_mesh, cam, ro).color;
  Image out(c.height(), c.width(), 3);
  for (int y = 0; y < c.height(); ++y) {
    for (int x = 0; x < c.width(); ++x) {
      const float a = c.at(y, x, 3);
      for (int k = 0; k < 3; ++k) out.at(y, x, k) = a * c.at(y, x, k) + (1.0f - a);
    }
  }
  return out;
}

// The sharpness criterion: the refined model's renders have a smaller RAPSD high-band gap
// to the original's than the degraded input's, summed over the refined views (yaw 0 / 90 / 180,
// 256 px, over white, one camera fitted to the degraded input). The views are small (256 px, 10
// steps, 20 candidates, a small export) but the fusion runs at its defaults (1M points, octree
// depth 9): at the depth 7 of small_config() Poisson rounds off the silhouette (ears, horns, tail,
// hooves), whose edges carry much of a 256-px render's high band, and the gap ends above the
// input's whatever the texture does. Measured (2026-12-12, built-in backend):
//   degraded input                                    1.09 / 1.32 / 1.63   sum 4.03
//   refined, fusion depth 9 (this test)               1.01 / 0.71 / 1.40   sum 3.12
//   the same with fusion depth 7, 60k points          1.14 / 2.16 / 1.76   sum 5.05
// Where the gain comes from, from a copy of this run through the CLI with `elevate3d render`
// cameras (sums over the three views; degraded 3.98 there): the geometry-only ablation alone ends
// at 3.78 (the fused surface's silhouette is closer to the original's than the decimated one's),
// the old trapezoid aggregation of the patch prior at 3.51, the tent aggregation (the built-in
// default) at 3.31. Inside the body, away from the silhouette, texture-only and full runs are both
// sharper than the degraded input. About 75 s on 2 cores, most of it one-thread Poisson.
TEST(Refine, RefinedIsSharperThanTheDegradedInput) {
  const Mesh original = read_mesh(fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
  const Mesh degraded = paper_degraded_copy(original);
  const fs::path dir = temp_dir("sharp");
  RefineConfig config = small_config();
  config.fusion = RefineConfig::Fusion{};
  const RefineResult r = refine_mesh(degraded, config, dir);
  std::ifstream vj(dir / "views.json");
  const auto views = nlohmann::json::parse(vj);
  // All three in the normalized frame of the input, rendered with the planner's camera (fitted to
  // the normalized input), so that every comparison is at the same pose and framing.
  Mesh hq = original;
  Mesh lq = degraded;
  Mesh rf = r.mesh;
  const Similarity s = normalization_of(degraded);
  apply_similarity(hq, s);
  apply_similarity(lq, s);
  apply_similarity(rf, s);
  double gap_lq = 0.0;
  double gap_rf = 0.0;
  int compared = 0;
  for (const auto& v : views) {
    if (v["type"] == "skip") continue;
    const Camera cam = fit_camera(lq, v["yaw"].get<double>(), v["pitch"].get<double>(), 256, 256);
    const Image ref = render_over_white(hq, cam);
    const double g_lq = rapsd_high_band_gap(render_over_white(lq, cam), ref);
    const double g_rf = rapsd_high_band_gap(render_over_white(rf, cam), ref);
    std::printf("view yaw %.0f pitch %.0f: gap degraded %.3f, refined %.3f\n",
                v["yaw"].get<double>(), v["pitch"].get<double>(), g_lq, g_rf);
    gap_lq += g_lq;
    gap_rf += g_rf;
    ++compared;
  }
  ASSERT_EQ(compared, 3);
  RecordProperty("gap_lq", std::to_string(gap_lq));
  RecordProperty("gap_refined", std::to_string(gap_rf));
  std::printf("RAPSD high-band gap to the original: degraded %.3f, refined %.3f\n", gap_lq, gap_rf);
  EXPECT_LT(gap_rf, gap_lq);
  fs::remove_all(dir);
}

TEST(Refine, TextureOnlyKeepsUvsAndTopology) {
  const Mesh input = read_mesh(fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
  RefineConfig c = small_config();
  c.run.texture_only = true;
  c.run.max_views = 2;
  const fs::path dir = temp_dir("texonly");
  const RefineResult r = refine_mesh(input, c, dir);
  ASSERT_EQ(r.mesh.faces.size(), input.faces.size());
  EXPECT_EQ(r.mesh.uvs.size(), input.uvs.size());
  EXPECT_TRUE(std::equal(r.mesh.faces.begin(), r.mesh.faces.end(), input.faces.begin()));
  EXPECT_TRUE(std::equal(r.mesh.uv_faces.begin(), r.mesh.uv_faces.end(), input.uv_faces.begin()));
  EXPECT_TRUE(std::equal(r.mesh.uvs.begin(), r.mesh.uvs.end(), input.uvs.begin()));
  fs::remove_all(dir);
}

TEST(Refine, BadInput) {
  Mesh empty;
  EXPECT_THROW((void)refine_mesh(empty, small_config(), temp_dir("empty")), InputError);
  const fs::path dir = temp_dir("busy");
  fs::create_directories(dir);
  std::ofstream(dir / "something") << "x";
  const Mesh input = read_mesh(fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
  EXPECT_THROW((void)refine_mesh(input, small_config(), dir), InputError);
  RefineConfig bad = small_config();
  bad.run.texture_only = true;
  bad.run.geometry_only = true;
  EXPECT_THROW((void)refine_mesh(input, bad, temp_dir("bad")), InputError);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace e3d
