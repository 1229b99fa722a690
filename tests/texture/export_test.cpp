#include "texture/export.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "core/camera.hpp"
#include "core/error.hpp"
#include "core/primitives.hpp"
#include "core/transform.hpp"
#include "eval/image_metrics.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"
#include "texture/projection_texture.hpp"

#include "../gltf_validator.hpp"
#include "affine_source.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

using testing_fixture::PositionColor;

fs::path temp_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("e3d_export_test_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// PSNR of the colour renders of `a` and `b` (same camera) over `a`'s foreground.
double render_psnr(const MeshRenderer& a, const MeshRenderer& b, const Camera& camera) {
  const GBuffer ga = a.render(camera);
  const GBuffer gb = b.render(camera);
  return psnr(convert_channels(ga.color, 3), convert_channels(gb.color, 3), &ga.foreground);
}

// Spot in the normalized frame, and the similarity back to its file's frame.
struct NormalizedSpot {
  Mesh mesh;
  Similarity to_original;
};
NormalizedSpot normalized_spot() {
  NormalizedSpot s{read_mesh(E3D_EXAMPLES_DIR "/spot/spot.obj"), {}};
  s.to_original = normalize_mesh(s.mesh).inverse();
  return s;
}

TEST(MakeExportMesh, DecimatesBakesAndReturnsToTheOriginalFrame) {
  const Mesh original = read_mesh(E3D_EXAMPLES_DIR "/spot/spot.obj");
  const NormalizedSpot spot = normalized_spot();
  PositionColor source;  // colours the normalized frame
  ExportOptions options;
  options.export_faces = 2000;
  options.bake.resolution = 512;
  options.atlas.resolution = 512;
  ExportStats stats;
  const Mesh out = make_export_mesh(spot.mesh, source, spot.to_original, options, &stats);

  EXPECT_LE(out.faces.size(), 2000u);
  EXPECT_GT(out.faces.size(), 1500u);
  EXPECT_EQ(stats.faces, static_cast<std::int64_t>(out.faces.size()));
  ASSERT_EQ(out.materials.size(), 1u);
  ASSERT_TRUE(out.materials[0].base_color_texture);
  EXPECT_EQ(out.materials[0].base_color_texture->width(), 512);
  EXPECT_EQ(out.materials[0].base_color_texture->channels(), 3);
  ASSERT_TRUE(out.has_uvs());
  for (const auto& uv : out.uvs) {
    ASSERT_TRUE(uv.x() >= 0.0f && uv.x() <= 1.0f && uv.y() >= 0.0f && uv.y() <= 1.0f);
  }
  ASSERT_TRUE(out.has_normals());
  for (const auto& n : out.normals) EXPECT_NEAR(n.norm(), 1.0f, 1e-4f);

  // The bounding box is the input's, in the input's frame (decimation moves it a little).
  const Bounds a = bounding_box(original);
  const Bounds b = bounding_box(out);
  EXPECT_LT((a.min - b.min).norm(), 0.01f * a.diagonal());
  EXPECT_LT((a.max - b.max).norm(), 0.01f * a.diagonal());
  EXPECT_GT(stats.bake.covered_texels, 0);

  // Rendered back in the normalized frame, the texture shows the source's colour.
  Mesh back = out;
  apply_similarity(back, spot.to_original.inverse());
  const MeshRenderer renderer(back);
  const Camera cam = fit_camera(back, 60.0, 25.0, 256, 256);
  EXPECT_GT(testing_fixture::psnr_against_affine(renderer.render(cam)), 40.0);

  // Written as GLB and read back: same faces and texture.
  const fs::path dir = temp_dir("glb");
  const fs::path glb = dir / "spot_export.glb";
  write_mesh(glb, out);
  const Mesh read = read_mesh(glb);
  EXPECT_EQ(read.faces.size(), out.faces.size());
  ASSERT_FALSE(read.materials.empty());
  ASSERT_TRUE(read.materials[0].base_color_texture);
  EXPECT_EQ(read.materials[0].base_color_texture->width(), 512);
  const Bounds c = bounding_box(read);
  EXPECT_LT((c.min - b.min).norm(), 1e-4f * a.diagonal());
  write_mesh(dir / "spot_export.obj", out);
  EXPECT_TRUE(fs::exists(dir / "spot_export.mtl"));
  EXPECT_EQ(read_mesh(dir / "spot_export.obj").faces.size(), out.faces.size());
}

TEST(MakeExportMesh, GlbPassesTheKhronosValidator) {
  const fs::path dir = temp_dir("validator");
  const NormalizedSpot spot = normalized_spot();
  PositionColor source;
  ExportOptions options;
  options.export_faces = 1500;
  options.bake.resolution = 256;
  options.atlas.resolution = 256;
  const Mesh out = make_export_mesh(spot.mesh, source, spot.to_original, options);
  const fs::path glb = dir / "spot.glb";
  write_mesh(glb, out);
  const ::testing_fixture::GltfValidation v = ::testing_fixture::validate_gltf(glb);
  ASSERT_TRUE(v.ran) << v.output;
  EXPECT_EQ(v.errors, 0) << v.output;
  EXPECT_EQ(v.warnings, 0) << v.output;
}

TEST(MakeExportMesh, BadInputIsRefused) {
  PositionColor source;
  Mesh empty;
  EXPECT_THROW((void)make_export_mesh(empty, source, {}), InputError);
  const Mesh cube = make_cube();
  ExportOptions zero;
  zero.export_faces = 0;
  EXPECT_THROW((void)make_export_mesh(cube, source, {}, zero), InputError);
  Similarity flip;
  flip.scale = -1.0f;
  EXPECT_THROW((void)make_export_mesh(cube, source, flip), InputError);
  ExportOptions huge;
  huge.bake.resolution = 20000;
  huge.atlas.resolution = 20000;
  EXPECT_THROW((void)make_export_mesh(cube, source, {}, huge), InputError);
}

// The issue's round trips -------------------------------------------------------------------
//
// Spot rendered from the 12 main views (colour and depth), all marked refined in a
// ProjectionTexture, then (a) a new atlas + bake, (b) a bake into spot's own UVs, each rendered
// from 8 other views and compared with renders of the original. Reduced from the issue's 4096²
// texture to 1024² (and the views to 384²) to keep the test fast; the issue's settings are
// reported from a one-off run.
constexpr int kViewSize = 384;
constexpr int kTextureSize = 1024;

struct RoundTrip {
  int view_size;
  NormalizedSpot spot = normalized_spot();
  std::unique_ptr<MeshRenderer> renderer = std::make_unique<MeshRenderer>(spot.mesh);
  ProjectionTexture projection;
  explicit RoundTrip(int size = kViewSize) : view_size(size) {
    // The main schedule of DESIGN.md section 4 (views/presets.hpp main_schedule(), which this
    // test binary does not link): pitch outer, yaw inner.
    for (const double pitch : {0.0, 45.0, -45.0}) {
      for (const double yaw : {0.0, 90.0, 180.0, 270.0}) {
        const Camera cam = fit_camera(spot.mesh, yaw, pitch, view_size, view_size);
        GBuffer g = renderer->render(cam);
        projection.add_view({cam, std::move(g.color), std::move(g.depth), true});
      }
    }
  }
  std::vector<Camera> test_views() const {
    std::vector<Camera> cams;
    for (const double yaw : {30.0, 120.0, 210.0, 300.0}) {
      for (const double pitch : {20.0, -25.0}) {
        cams.push_back(fit_camera(spot.mesh, yaw, pitch, view_size, view_size));
      }
    }
    return cams;
  }
};

TEST(RoundTrip, NewAtlasAndBakeRendersLikeTheOriginal) {
  const RoundTrip rt;
  ExportOptions options;
  options.bake.resolution = kTextureSize;
  options.atlas.resolution = kTextureSize;
  ExportStats stats;
  // Identity transform and no decimation (spot has 5,856 faces): only the atlas and bake act.
  const Mesh baked = make_export_mesh(rt.spot.mesh, rt.projection, {}, options, &stats);
  EXPECT_EQ(baked.faces.size(), rt.spot.mesh.faces.size());
  const MeshRenderer renderer(baked);
  double worst = 1e9;
  for (const Camera& cam : rt.test_views()) {
    const double p = render_psnr(*rt.renderer, renderer, cam);
    worst = std::min(worst, p);
    EXPECT_GE(p, 30.0) << "yaw " << cam.yaw_deg << " pitch " << cam.pitch_deg;
  }
  std::printf(
      "[ round trip (a) ] atlas %d charts, %.1f%% packed; bake %lld covered, %lld unseen; "
      "worst PSNR %.2f dB\n",
      stats.atlas.charts, 100.0 * stats.atlas.packing_efficiency,
      static_cast<long long>(stats.bake.covered_texels),
      static_cast<long long>(stats.bake.unseen_texels), worst);
}

TEST(RoundTrip, BakeIntoInputUvsRendersLikeTheOriginalAndKeepsItsBuffers) {
  const RoundTrip rt;
  BakeStats stats;
  const Mesh baked = bake_into_input_uvs(rt.spot.mesh, rt.projection, {}, &stats);
  const auto same = [](const auto& a, const auto& b) {
    using T = typename std::decay_t<decltype(a)>::value_type;
    return a.size() == b.size() &&
           (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
  };
  EXPECT_TRUE(same(baked.positions, rt.spot.mesh.positions));
  EXPECT_TRUE(same(baked.faces, rt.spot.mesh.faces));
  EXPECT_TRUE(same(baked.uvs, rt.spot.mesh.uvs));
  EXPECT_TRUE(same(baked.uv_faces, rt.spot.mesh.uv_faces));
  EXPECT_TRUE(same(baked.normals, rt.spot.mesh.normals));
  EXPECT_TRUE(same(baked.normal_faces, rt.spot.mesh.normal_faces));
  EXPECT_NE(baked.materials[0].base_color_texture, rt.spot.mesh.materials[0].base_color_texture);
  const MeshRenderer renderer(baked);
  double worst = 1e9;
  for (const Camera& cam : rt.test_views()) {
    const double p = render_psnr(*rt.renderer, renderer, cam);
    worst = std::min(worst, p);
    EXPECT_GE(p, 33.0) << "yaw " << cam.yaw_deg << " pitch " << cam.pitch_deg;
  }
  std::printf("[ round trip (b) ] bake %lld covered, %lld unseen; worst PSNR %.2f dB\n",
              static_cast<long long>(stats.covered_texels),
              static_cast<long long>(stats.unseen_texels), worst);
}

// Loop subdivision without smoothing: every triangle into four through its edge midpoints
// (shared between the two faces of an edge), positions and faces only.
Mesh subdivide(const Mesh& mesh) {
  Mesh out;
  out.positions = mesh.positions;
  std::map<std::pair<int, int>, int> midpoint;
  const auto mid = [&](int a, int b) {
    const auto key = std::minmax(a, b);
    const auto [it, added] = midpoint.try_emplace(key, static_cast<int>(out.positions.size()));
    if (added) {
      out.positions.push_back(0.5f * (mesh.positions[static_cast<std::size_t>(a)] +
                                      mesh.positions[static_cast<std::size_t>(b)]));
    }
    return it->second;
  };
  for (const auto& f : mesh.faces) {
    const int ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
    out.faces.push_back({f[0], ab, ca});
    out.faces.push_back({ab, f[1], bc});
    out.faces.push_back({ca, bc, f[2]});
    out.faces.push_back({ab, bc, ca});
  }
  return out;
}

// The issue's settings, one-off (minutes, GBs; not part of the normal run):
//   test_bake --gtest_also_run_disabled_tests --gtest_filter='*IssueSettings*'
// Round trips with 512² views and a 4096² texture, then the full export of spot subdivided to
// 374,784 faces: decimated to 100k, atlas, bake at 4096² (the bake seconds of a 100k-face mesh).
TEST(RoundTrip, DISABLED_IssueSettings) {
  const RoundTrip rt(512);
  ExportOptions options;  // 100k faces, 4096² atlas and texture
  ExportStats stats;
  const Mesh baked = make_export_mesh(rt.spot.mesh, rt.projection, {}, options, &stats);
  BakeStats keep_stats;
  const Mesh kept = bake_into_input_uvs(rt.spot.mesh, rt.projection, {}, &keep_stats);
  const MeshRenderer ra(baked), rb(kept);
  double worst_a = 1e9, worst_b = 1e9;
  for (const Camera& cam : rt.test_views()) {
    worst_a = std::min(worst_a, render_psnr(*rt.renderer, ra, cam));
    worst_b = std::min(worst_b, render_psnr(*rt.renderer, rb, cam));
  }
  EXPECT_GE(worst_a, 30.0);
  EXPECT_GE(worst_b, 33.0);
  std::printf(
      "[ issue (a) ] 4096² atlas + bake: worst PSNR %.2f dB over 8 views at 512²; "
      "atlas %.2f s, bake %.2f s, total %.2f s\n",
      worst_a,
      stats.atlas.seconds_charts + stats.atlas.seconds_parameterize + stats.atlas.seconds_pack,
      stats.bake.seconds, stats.seconds_total);
  std::printf("[ issue (b) ] keep-UVs bake (%d²): worst PSNR %.2f dB; %.2f s\n",
              rt.spot.mesh.materials[0].base_color_texture->width(), worst_b, keep_stats.seconds);

  const Mesh dense = subdivide(subdivide(subdivide(rt.spot.mesh)));
  ExportStats big;
  const Mesh exported = make_export_mesh(dense, rt.projection, {}, options, &big);
  EXPECT_LE(exported.faces.size(), 100'000u);
  const MeshRenderer re(exported);
  double worst_e = 1e9;
  for (const Camera& cam : rt.test_views()) {
    worst_e = std::min(worst_e, render_psnr(*rt.renderer, re, cam));
  }
  std::printf(
      "[ issue export ] %zu → %lld faces: decimate %.2f s, atlas %d charts %.1f%% packed "
      "%.2f s, bake 4096² %.2f s (raster + colour %.2f, fill %.2f, pad %.2f; %lld covered, "
      "%lld unseen), total %.2f s; worst PSNR %.2f dB\n",
      dense.faces.size(), static_cast<long long>(big.faces), big.seconds_decimate, big.atlas.charts,
      100.0 * big.atlas.packing_efficiency,
      big.atlas.seconds_charts + big.atlas.seconds_parameterize + big.atlas.seconds_pack,
      big.bake.seconds, big.bake.seconds_raster, big.bake.seconds_fill, big.bake.seconds_pad,
      static_cast<long long>(big.bake.covered_texels),
      static_cast<long long>(big.bake.unseen_texels), big.seconds_total, worst_e);
  // The same bake with a source that costs nothing: the baker's own share.
  BakeStats own;
  (void)bake_texture(exported, PositionColor{}, {}, &own);
  std::printf(
      "[ issue export ] 4096² bake of the 100k-face export with an affine source: %.2f s "
      "(raster %.2f, pad %.2f)\n",
      own.seconds, own.seconds_raster, own.seconds_pad);
}

}  // namespace
}  // namespace e3d
