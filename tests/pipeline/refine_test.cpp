// The refinement loop end to end at low resolution on the example (issue 6): the planned views and
// their records, the first view's mask, score and render recomputed independently, the result in
// the input's frame and textured with the refined views; texture-only keeps the input's buffers;
// the sharpness criterion.
#include "pipeline/refine.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "../temp_dir.hpp"
#include "core/camera.hpp"
#include "core/camera_json.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/image_ops.hpp"
#include "core/mesh_check.hpp"
#include "core/transform.hpp"
#include "eval/degrade.hpp"
#include "eval/image_metrics.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"
#include "views/planner.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

fs::path temp_dir(const std::string& name) {
  return testing_fixture::fresh_dir("e3d_refine", name, false);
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

// The mean of `values` over `foreground` (both H×W×1, foreground > 0.5).
double mean_over(const Image& values, const Image& foreground) {
  double sum = 0.0, n = 0.0;
  for (std::size_t i = 0; i < foreground.data().size(); ++i) {
    if (foreground.data()[i] > 0.5f) {
      sum += values.data()[i];
      n += 1.0;
    }
  }
  return sum / n;
}

// A supersampled render over white, as the loop renders its views.
GBuffer render_view(const MeshRenderer& r, const Camera& cam) {
  RenderOptions ro;
  ro.supersample = true;
  return r.render(cam, ro);
}

// A view's PNG written by the loop (RGBA) over white.
Image view_png(const fs::path& folder, const char* name) {
  return over_white(read_image(folder / name));
}

// 8-bit PNG rounding moves each channel by at most δ = 0.5/255, so a colour a·rgb + (1 − a)
// composited from a rounded rgb and a rounded a moves by at most a·δ + (1 − rgb)·δ + δ² ≈ 2δ =
// 1/255: PSNR ≥ 20·log10(255) = 48.1 dB against the unrounded render.
constexpr double kPngRoundTripPsnr = 48.0;

// The loop end to end (the paper's Poisson fusion) on spot's degraded copy, checked against what
// can be worked out independently of the loop:
//   - views.json: the first three views of the main schedule (views/presets.hpp: yaw 0, 90, 180 at
//     pitch 0, source "main"), each typed by its score with the planner's thresholds;
//   - the first view, before anything is refined: every foreground pixel is unrefined, so its
//     mask is the foreground and its score the mean camera cosine over the foreground (0.7196),
//     both recomputed here from a render of the normalized input with the recorded camera, which
//     is fit_camera's of that input; its render.png is that render (to PNG rounding);
//   - refined.png stays close to render.png (strength 0.5 keeps the content: measured 30.3 to
//     32.9 dB, floor 26);
//   - the export: at most output.faces = 4,000 faces (decimation reaches its target: 4,000), in
//     the input's frame: every face of its bounding box within 3% of the input's largest extent
//     of the input's (Poisson at octree depth 7 rounds thin parts off by a few cells of 1/128 of
//     the box; measured at most 2.5%), and textured with the refined views: its renders from the
//     three views against the input's have PSNR ≥ 22 dB (measured 24.3 to 25.3; the input's own
//     shape with its texture dropped scores 9.8 to 11.2, and the original spot against its
//     blurred copy 19.4 to 21.0).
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
  EXPECT_TRUE(fs::exists(dir / "summary.png"));
  EXPECT_TRUE(fs::exists(dir / "refined.glb"));
  std::ifstream vj(dir / "views.json");
  const auto views = nlohmann::json::parse(vj);
  ASSERT_EQ(views.size(), 3u);
  const double yaws[3] = {0.0, 90.0, 180.0};
  const RefineThresholds thresholds;
  for (int i = 0; i < 3; ++i) {
    const auto& v = views[static_cast<std::size_t>(i)];
    EXPECT_EQ(v["order"], i);
    EXPECT_EQ(v["yaw"].get<double>(), yaws[i]);
    EXPECT_EQ(v["pitch"].get<double>(), 0.0);
    EXPECT_EQ(v["source"], "main");
    EXPECT_EQ(v["type"], to_string(refine_type(v["score"].get<double>(), thresholds)));
    EXPECT_NE(v["type"], "skip");
    const fs::path f = dir / v["folder"].get<std::string>();
    for (const char* name : {"render.png", "mask.png", "refined.png", "depth_prior.exr",
                             "normals_pred.png", "normals_base.png", "normals_blend.png",
                             "depth.exr", "filter_mask.png"}) {
      EXPECT_TRUE(fs::exists(f / name)) << f / name;
    }
    const Image render = read_image(f / "render.png");
    Image fg(render.height(), render.width(), 1);
    for (std::size_t k = 0; k < fg.data().size(); ++k) {
      fg.data()[k] = render.data()[4 * k + 3] > 0.5f ? 1.0f : 0.0f;
    }
    EXPECT_GT(psnr(view_png(f, "refined.png"), over_white(render), &fg), 26.0) << f;
  }

  // The first view, from the normalized input as the loop normalizes it.
  Mesh lq = degraded;
  sanitize_mesh(lq, "the degraded copy");
  const Similarity to_unit = normalize_mesh(lq);
  const MeshRenderer lq_renderer(lq);
  {
    const Camera cam = camera_from_json(views[0]["camera"], "view 0");
    const Camera fit = fit_camera(lq, 0.0, 0.0, 256, 256);
    EXPECT_EQ(cam.half_extent, fit.half_extent);
    EXPECT_EQ(cam.distance, fit.distance);
    const GBuffer g = render_view(lq_renderer, cam);
    EXPECT_NEAR(views[0]["score"].get<double>(), mean_over(g.cosine, g.foreground), 1e-9);
    EXPECT_EQ(views[0]["type"], "significant");  // 0.72 ≥ 0.5
    const fs::path f = dir / views[0]["folder"].get<std::string>();
    const Image mask = read_image(f / "mask.png");
    ASSERT_EQ(mask.data().size(), g.foreground.data().size());
    int differ = 0;
    for (std::size_t k = 0; k < mask.data().size(); ++k) {
      differ += (mask.data()[k] > 0.5f) != (g.foreground.data()[k] > 0.5f) ? 1 : 0;
    }
    EXPECT_EQ(differ, 0);
    EXPECT_GE(psnr(view_png(f, "render.png"), over_white(g.color), &g.foreground),
              kPngRoundTripPsnr);
  }

  // The result loads, lands in the input's frame, and carries the refined texture.
  const Mesh out = read_mesh(dir / "refined.glb");
  EXPECT_LE(static_cast<std::int64_t>(out.faces.size()), 4000);
  EXPECT_GE(static_cast<std::int64_t>(out.faces.size()), 3800);
  ASSERT_FALSE(out.materials.empty());
  ASSERT_NE(out.materials[0].base_color_texture, nullptr);
  const Bounds bi = bounding_box(degraded);
  const Bounds bo = bounding_box(out);
  const float tolerance = 0.03f * bi.extent().maxCoeff();
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(bo.min[k], bi.min[k], tolerance) << k;
    EXPECT_NEAR(bo.max[k], bi.max[k], tolerance) << k;
  }
  Mesh out_unit = out;
  apply_similarity(out_unit, to_unit);
  const MeshRenderer out_renderer(out_unit);
  for (const auto& v : views) {
    const Camera cam = camera_from_json(v["camera"], "view");
    const GBuffer g = render_view(lq_renderer, cam);
    const double p =
        psnr(over_white(render_view(out_renderer, cam).color), over_white(g.color), &g.foreground);
    EXPECT_GT(p, 22.0) << v["folder"];
  }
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
// to the original's than the degraded input's, summed over the refined views (the first three of
// the main schedule: yaw 0 / 90 / 180 at pitch 0; 256 px, over white, one camera fitted to the
// degraded input). The views are small (256 px, 10 steps, 20 candidates, a small export) and the
// fusion is the default one, which since issue 16 is the residual displacement (RefineConfig{}'s
// fusion.method), not Poisson. Measured (2026-12-20, built-in backend, displacement):
//   degraded input                                    1.086 / 1.322 / 1.625   sum 4.033
//   refined (this test)                               0.852 / 1.559 / 1.467   sum 3.878
// (the side view, yaw 90, ends above the input's; the sum is the criterion). Before issue 16 the
// default was Poisson at 1M points and octree depth 9, measured 2026-12-12 at 1.01 / 0.71 / 1.40,
// sum 3.12 (at depth 7 with 60k points Poisson rounded the silhouette off: 5.05); from a copy of
// that run through the CLI (degraded 3.98 there) the geometry-only ablation ended at 3.78, the old
// trapezoid aggregation of the patch prior at 3.51, the tent aggregation at 3.31. About 30 s on 2
// cores.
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
  ASSERT_EQ(views.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(views[static_cast<std::size_t>(i)]["yaw"].get<double>(), 90.0 * i);
    EXPECT_EQ(views[static_cast<std::size_t>(i)]["pitch"].get<double>(), 0.0);
  }
  RecordProperty("gap_lq", std::to_string(gap_lq));
  RecordProperty("gap_refined", std::to_string(gap_rf));
  std::printf("RAPSD high-band gap to the original: degraded %.3f, refined %.3f\n", gap_lq, gap_rf);
  EXPECT_LT(gap_rf, gap_lq);
  fs::remove_all(dir);
}

// Texture-only: the geometry stages do not run and the export keeps the input's buffers (its
// positions too, byte for byte: export_model writes the input's own), re-baking its texture at its
// size from the refined views. So, from each view's recorded camera, the export renders like that
// view's refined.png (the image the bake projected: measured 34.7 and 34.3 dB, floor 32), closer
// than the input does (27.5 and 31.2 dB: the bake changed the texture, by at least 2 dB here), and
// the first view's render.png is the input's own render (nothing refined yet; to PNG rounding).
TEST(Refine, TextureOnlyKeepsUvsAndTopology) {
  const Mesh input = read_mesh(fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
  RefineConfig c = small_config();
  c.run.texture_only = true;
  c.run.max_views = 2;
  const fs::path dir = temp_dir("texonly");
  const RefineResult r = refine_mesh(input, c, dir);
  ASSERT_EQ(r.mesh.faces.size(), input.faces.size());
  EXPECT_EQ(r.mesh.uvs.size(), input.uvs.size());
  ASSERT_EQ(r.mesh.positions.size(), input.positions.size());
  EXPECT_TRUE(std::equal(r.mesh.faces.begin(), r.mesh.faces.end(), input.faces.begin()));
  EXPECT_TRUE(std::equal(r.mesh.uv_faces.begin(), r.mesh.uv_faces.end(), input.uv_faces.begin()));
  EXPECT_TRUE(std::equal(r.mesh.uvs.begin(), r.mesh.uvs.end(), input.uvs.begin()));
  EXPECT_TRUE(
      std::equal(r.mesh.positions.begin(), r.mesh.positions.end(), input.positions.begin()));
  ASSERT_FALSE(r.mesh.materials.empty());
  ASSERT_NE(r.mesh.materials[0].base_color_texture, nullptr);
  const Image& tex = *r.mesh.materials[0].base_color_texture;
  const Image& tex_in = *input.materials[0].base_color_texture;
  EXPECT_EQ(tex.width(), tex_in.width());
  EXPECT_EQ(tex.height(), tex_in.height());

  std::ifstream vj(dir / "views.json");
  const auto views = nlohmann::json::parse(vj);
  ASSERT_EQ(views.size(), 2u);
  Mesh in_unit = input;
  const Similarity to_unit = normalize_mesh(in_unit);
  Mesh out_unit = r.mesh;
  apply_similarity(out_unit, to_unit);
  const MeshRenderer in_renderer(in_unit), out_renderer(out_unit);
  for (std::size_t i = 0; i < views.size(); ++i) {
    const auto& v = views[i];
    EXPECT_EQ(v["yaw"].get<double>(), 90.0 * static_cast<double>(i));  // main schedule
    const fs::path f = dir / v["folder"].get<std::string>();
    for (const char* name : {"normals_pred.png", "normals_blend.png", "depth.exr", "mesh.ply"}) {
      EXPECT_FALSE(fs::exists(f / name)) << f / name;  // no geometry stage
    }
    const Camera cam = camera_from_json(v["camera"], "view");
    const GBuffer g = render_view(in_renderer, cam);
    const Image refined = view_png(f, "refined.png");
    const double out_vs_refined =
        psnr(over_white(render_view(out_renderer, cam).color), refined, &g.foreground);
    const double in_vs_refined = psnr(over_white(g.color), refined, &g.foreground);
    EXPECT_GT(out_vs_refined, 32.0) << f;
    EXPECT_GT(out_vs_refined, in_vs_refined + 2.0) << f;
    if (i == 0) {
      EXPECT_GE(psnr(view_png(f, "render.png"), over_white(g.color), &g.foreground),
                kPngRoundTripPsnr);
    }
  }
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
