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

// The round trips -------------------------------------------------------------------
//
// Spot rendered from the 12 main views (colour and depth), all marked refined in a
// ProjectionTexture, then (a) a new atlas + bake, (b) a bake into spot's own UVs, each rendered
// from 8 other views and compared with renders of the original. Reduced from the 4096²
// texture to 1024² (and the views to 384²) to keep the test fast; the settings are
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

// Distance from p to the closed triangle abc (Ericson, Real-Time Collision Detection, 5.1.5).
double point_triangle_distance(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                               const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return (p - a).norm();
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return (p - b).norm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return (p - (a + d1 / (d1 - d3) * ab)).norm();
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return (p - c).norm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return (p - (a + d2 / (d2 - d6) * ac)).norm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    return (p - (b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b))).norm();
  }
  const double denom = 1.0 / (va + vb + vc);
  return (p - (a + ab * (vb * denom) + ac * (vc * denom))).norm();
}

// The largest distance from a vertex of `m` to the surface of `surface` (brute force).
double max_vertex_distance(const Mesh& m, const Mesh& surface) {
  double worst = 0.0;
  for (const Eigen::Vector3f& pf : m.positions) {
    const Eigen::Vector3d p = pf.cast<double>();
    double best = 1e300;
    for (const auto& f : surface.faces) {
      best = std::min(best, point_triangle_distance(
                                p, surface.positions[static_cast<std::size_t>(f[0])].cast<double>(),
                                surface.positions[static_cast<std::size_t>(f[1])].cast<double>(),
                                surface.positions[static_cast<std::size_t>(f[2])].cast<double>()));
    }
    worst = std::max(worst, best);
  }
  return worst;
}

// The export's decimation of a dense mesh (the case the one-off run measured at 374,784 →
// 100k faces and 4096², minutes and GBs), reduced to run with the suite: spot subdivided once
// (23,424 faces) exported to at most 8,000, atlas and bake at 1024². Midpoint subdivision without
// smoothing keeps spot's surface exactly, and the decimation can remove midpoints at zero quadric
// error (each lies on an edge of spot's; moving along it stays on its two faces), so the export
// lies on spot's surface: every vertex within float rounding of it (measured 2e-8), hence its
// bounding box inside spot's (and near it: measured 1.6e-4 at one corner, of a 1.51 diagonal).
// Its renders must then match the original's as well as the undecimated export's do (test (a):
// worst 41.5 dB; the dense one measured 41.4), within 1 dB per view.
TEST(RoundTrip, DenseMeshDecimatesBackToTheOriginalSurface) {
  const RoundTrip rt;
  const Mesh dense = subdivide(rt.spot.mesh);
  ASSERT_EQ(dense.faces.size(), 4 * rt.spot.mesh.faces.size());
  ExportOptions options;
  options.export_faces = 8000;
  options.bake.resolution = kTextureSize;
  options.atlas.resolution = kTextureSize;
  const Mesh exported = make_export_mesh(dense, rt.projection, {}, options);
  const Mesh undecimated = make_export_mesh(rt.spot.mesh, rt.projection, {}, options);
  EXPECT_LE(exported.faces.size(), 8000u);
  EXPECT_GT(exported.faces.size(), 7000u);
  EXPECT_LT(max_vertex_distance(exported, rt.spot.mesh), 1e-6);
  const Bounds a = bounding_box(rt.spot.mesh);
  const Bounds b = bounding_box(exported);
  for (int k = 0; k < 3; ++k) {
    EXPECT_GE(b.min[k], a.min[k] - 1e-6f) << k;
    EXPECT_LE(b.max[k], a.max[k] + 1e-6f) << k;
  }
  EXPECT_LT((a.min - b.min).norm(), 1e-3f * a.diagonal());
  EXPECT_LT((a.max - b.max).norm(), 1e-3f * a.diagonal());
  const MeshRenderer renderer(exported), reference(undecimated);
  double worst = 1e9;
  for (const Camera& cam : rt.test_views()) {
    const double p = render_psnr(*rt.renderer, renderer, cam);
    const double q = render_psnr(*rt.renderer, reference, cam);
    worst = std::min(worst, p);
    EXPECT_GE(p, q - 1.0) << "yaw " << cam.yaw_deg << " pitch " << cam.pitch_deg;
  }
  std::printf("[ dense export ] %zu → %zu faces; worst PSNR %.2f dB\n", dense.faces.size(),
              exported.faces.size(), worst);
}

}  // namespace
}  // namespace e3d
