// The loop's transfer of what the models give (issue 15), measured with the identity and
// reference backends (backends/backend.hpp) on an analytic fixture: a UV-textured sphere.
//   - identity, texture only: the models say "no change", so the refined model's texture is the
//     input's bit for bit (the residual blend) and its renders equal the input's;
//   - reference, texture only, on a blurred copy: the renders move toward the sharp source by a
//     clear margin, and a reference shifted by one pixel's worth does not get there — the
//     reference is placed in the input's frame and seen from the same cameras.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>

#include <opencv2/imgproc.hpp>

#include "../temp_dir.hpp"
#include "core/camera.hpp"
#include "core/primitives.hpp"
#include "eval/evaluate.hpp"
#include "io/mesh_io.hpp"
#include "pipeline/refine.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

// A smooth colour field on the sphere's (u, v): low frequencies only, so that 128 px views
// resolve it; `detail` adds a finer pattern (the part a blur removes).
Image sphere_texture(int w, int h, double detail) {
  Image t(h, w, 4, 1.0f);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const double u = (x + 0.5) / w, v = (y + 0.5) / h;
      const double fine =
          detail * std::sin(2 * std::numbers::pi * 12 * u) * std::sin(2 * std::numbers::pi * 6 * v);
      t.at(y, x, 0) = static_cast<float>(0.5 + 0.3 * std::sin(2 * std::numbers::pi * 2 * u) + fine);
      t.at(y, x, 1) = static_cast<float>(0.5 + 0.3 * std::cos(2 * std::numbers::pi * 1.5 * v));
      t.at(y, x, 2) =
          static_cast<float>(0.5 + 0.2 * std::sin(2 * std::numbers::pi * (u + v)) - 0.5 * fine);
    }
  }
  return t;
}

// A latitude–longitude sphere of radius 0.5 (diameter 1: the normalization is the identity)
// with UVs (a seam at u = 0/1, separate UVs there) and `texture` as its base colour.
Mesh textured_sphere(const Image& texture, int rings = 48, int segments = 96) {
  Mesh m;
  for (int i = 0; i <= rings; ++i) {
    const double theta = std::numbers::pi * i / rings;
    for (int j = 0; j <= segments; ++j) {
      const double phi = 2 * std::numbers::pi * j / segments;
      if (j < segments) {
        m.positions.emplace_back(static_cast<float>(0.5 * std::sin(theta) * std::cos(phi)),
                                 static_cast<float>(0.5 * std::cos(theta)),
                                 static_cast<float>(-0.5 * std::sin(theta) * std::sin(phi)));
      }
      m.uvs.emplace_back(static_cast<float>(double(j) / segments),
                         static_cast<float>(double(i) / rings));
    }
  }
  auto p = [&](int i, int j) { return i * segments + (j % segments); };
  auto t = [&](int i, int j) { return i * (segments + 1) + j; };
  for (int i = 0; i < rings; ++i) {
    for (int j = 0; j < segments; ++j) {
      // Counter-clockwise seen from outside.
      if (i > 0) {
        m.faces.emplace_back(p(i, j), p(i + 1, j), p(i, j + 1));
        m.uv_faces.emplace_back(t(i, j), t(i + 1, j), t(i, j + 1));
      }
      if (i < rings - 1) {
        m.faces.emplace_back(p(i, j + 1), p(i + 1, j), p(i + 1, j + 1));
        m.uv_faces.emplace_back(t(i, j + 1), t(i + 1, j), t(i + 1, j + 1));
      }
    }
  }
  Material mat;
  mat.base_color_texture = std::make_shared<const Image>(texture);
  m.materials.push_back(mat);
  compute_vertex_normals(m);
  return m;
}

Image blurred(const Image& im, double sigma) {
  cv::Mat out;
  cv::GaussianBlur(to_mat(im), out, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT101);
  return from_mat(out);
}

RefineConfig identity_texture_config() {
  RefineConfig c;
  c.run.backend = "identity";
  c.run.texture_only = true;
  c.run.resolution = 128;
  c.views.planner.pool_size = 30;
  c.views.planner.scoring_resolution = 64;
  return c;
}

EvalOptions eval_options() {
  EvalOptions o;
  o.views = 8;
  o.resolution = 128;
  o.surface_samples = 2000;
  return o;
}

// Whether `a`'s first material has `b`'s texture colours, bit for bit (RGB; the export writes RGB).
bool same_texture(const Mesh& a, const Mesh& b) {
  const Image& x = *a.materials.at(0).base_color_texture;
  const Image& y = *b.materials.at(0).base_color_texture;
  if (x.height() != y.height() || x.width() != y.width()) return false;
  for (int r = 0; r < x.height(); ++r) {
    for (int c = 0; c < x.width(); ++c) {
      for (int k = 0; k < 3; ++k) {
        if (x.at(r, c, k) != y.at(r, c, k)) {
          std::printf("texel (%d, %d, %d): %.9g vs %.9g\n", r, c, k, x.at(r, c, k), y.at(r, c, k));
          return false;
        }
      }
    }
  }
  return true;
}

TEST(Fidelity, IdentityTextureOnlyReturnsTheInput) {
  const fs::path dir = testing_fixture::fresh_dir("e3d_fidelity", "identity", false);
  const Mesh input = textured_sphere(sphere_texture(256, 128, 0.05));
  const RefineResult r = refine_mesh(input, identity_texture_config(), dir);
  // Texture only keeps the input's UVs and faces, and the residual blend (texture.residual) its
  // texture: every view's image is its base, so every change is 0.
  ASSERT_EQ(r.mesh.faces.size(), input.faces.size());
  EXPECT_TRUE(same_texture(r.mesh, input));
  const EvalReport report = evaluate_models(input, {{"identity", r.mesh, 0.0}}, eval_options());
  const ModelMetrics& m = report.models.front();
  std::printf("identity texture-only: PSNR %.2f dB against the input over %zu views\n", m.psnr,
              report.views.size());
  EXPECT_GE(m.psnr, 40.0);
  fs::remove_all(dir);
}

TEST(Fidelity, ReferenceTextureMovesTowardTheSourceAndNeedsItAligned) {
  const fs::path dir = testing_fixture::fresh_dir("e3d_fidelity", "reference");
  const Image sharp = sphere_texture(256, 128, 0.15);
  const Mesh hq = textured_sphere(sharp);
  const Mesh lq = textured_sphere(blurred(sharp, 6.0));
  write_mesh(dir / "hq.glb", hq);
  // One view pixel to the side: the views' zoom fits the unit-diameter sphere at 0.9 of half of
  // 128 px, 2 · (0.5 / 0.9) / 128 world units per pixel.
  Mesh shifted = hq;
  const float pixel = static_cast<float>(2.0 * (0.5 / 0.9) / 128.0);
  for (Eigen::Vector3f& p : shifted.positions) p.x() += pixel;
  write_mesh(dir / "hq_shifted.glb", shifted);

  auto refine_with = [&](const fs::path& reference, const std::string& name) {
    RefineConfig c = identity_texture_config();
    c.run.backend = "reference";
    c.run.reference = reference.string();
    return refine_mesh(lq, c, dir / name).mesh;
  };
  const Mesh aligned = refine_with(dir / "hq.glb", "run_aligned");
  const Mesh off = refine_with(dir / "hq_shifted.glb", "run_shifted");
  const EvalReport report = evaluate_models(
      hq, {{"LQ", lq, 0.0}, {"aligned", aligned, 0.0}, {"shifted", off, 0.0}}, eval_options());
  const double lq_psnr = report.models[0].psnr;
  const double aligned_psnr = report.models[1].psnr;
  const double shifted_psnr = report.models[2].psnr;
  std::printf(
      "reference texture-only: PSNR against HQ: LQ %.2f, refined %.2f (closed %.3f of "
      "the MSE gap), one-pixel-shifted reference %.2f dB\n",
      lq_psnr, aligned_psnr, report.models[1].closed_texture_mse, shifted_psnr);
  EXPECT_GE(aligned_psnr, lq_psnr + 8.0);
  EXPECT_GE(report.models[1].closed_texture_mse, 0.8);
  EXPECT_LE(shifted_psnr, aligned_psnr - 4.0);
  fs::remove_all(dir);
}

// Identity with geometry on (issue 16): every view's target normals are the null blend's, so the
// displacement fusion moves nothing and subdivides nothing — the refined mesh is the input's, bit
// for bit, and the export keeps its buffers.
// Expects that no view of `r` moved a vertex; returns how many views refined geometry.
int still_geometry_views(const RefineResult& r) {
  int geometry_views = 0;
  for (const RefineViewRecord& v : r.views) {
    EXPECT_EQ(v.vertices_moved, 0) << "view " << v.order;
    geometry_views += v.type == RefineType::kSignificant || v.type == RefineType::kMinor;
  }
  return geometry_views;
}

TEST(Fidelity, IdentityWithGeometryLeavesTheMeshBitIdentical) {
  const fs::path dir = testing_fixture::fresh_dir("e3d_fidelity", "identity_geometry", false);
  const Mesh input = textured_sphere(sphere_texture(256, 128, 0.05));
  RefineConfig c = identity_texture_config();
  c.run.texture_only = false;
  const RefineResult r = refine_mesh(input, c, dir);
  int geometry_views = 0;
  for (const RefineViewRecord& v : r.views) {
    EXPECT_EQ(v.vertices_moved, 0) << "view " << v.order;
    if (v.type == RefineType::kSignificant || v.type == RefineType::kMinor) {
      ++geometry_views;
      EXPECT_EQ(v.mesh_faces, static_cast<std::int64_t>(input.faces.size())) << "view " << v.order;
    }
  }
  EXPECT_GE(geometry_views, 4);
  ASSERT_EQ(r.mesh.positions.size(), input.positions.size());
  EXPECT_TRUE(r.mesh.positions == input.positions);
  EXPECT_TRUE(r.mesh.faces == input.faces);
  EXPECT_TRUE(r.mesh.uvs == input.uvs);
  EXPECT_TRUE(same_texture(r.mesh, input));
  const EvalReport report = evaluate_models(input, {{"identity", r.mesh, 0.0}}, eval_options());
  std::printf("identity with geometry: PSNR %.2f dB, Chamfer-L2 %.3g against the input\n",
              report.models.front().psnr, report.models.front().chamfer_l2);
  EXPECT_GE(report.models.front().psnr, 40.0);
  EXPECT_EQ(report.models.front().chamfer_l2, 0.0);
  fs::remove_all(dir);
}

// The built-in backend with its sampler off (geometry-only: the refined image is the render): its
// detail normals are measured against its own normals of that render (fusion.detail_null), so no
// view asks for height and the colour's change is 0 — the input comes back bit for bit.
TEST(Fidelity, BuiltinGeometryOnlyOnAnUnchangedImageChangesNothing) {
  const fs::path dir = testing_fixture::fresh_dir("e3d_fidelity", "builtin_geometry", false);
  const Mesh input = textured_sphere(sphere_texture(256, 128, 0.05));
  RefineConfig c = identity_texture_config();
  c.run.backend = "builtin";
  c.run.texture_only = false;
  c.run.geometry_only = true;
  const RefineResult r = refine_mesh(input, c, dir);
  EXPECT_GE(still_geometry_views(r), 4);
  EXPECT_TRUE(r.mesh.positions == input.positions);
  EXPECT_TRUE(r.mesh.faces == input.faces);
  EXPECT_TRUE(same_texture(r.mesh, input));
  // Against the flat null the same run embosses the sphere's colour pattern.
  c.fusion.detail_null = "flat";
  const RefineResult flat = refine_mesh(input, c, dir / "flat");
  std::int64_t moved = 0;
  for (const RefineViewRecord& v : flat.views) moved += v.vertices_moved;
  EXPECT_GT(moved, 0);
  fs::remove_all(dir);
}

// Area-weighted mean of |‖p‖ − 0.5| over seven points of every face: how far a mesh is from the
// sphere of radius 0.5.
double sphere_distance(const Mesh& m) {
  static constexpr double kPoints[7][3] = {{1. / 3, 1. / 3, 1. / 3},
                                           {2. / 3, 1. / 6, 1. / 6},
                                           {1. / 6, 2. / 3, 1. / 6},
                                           {1. / 6, 1. / 6, 2. / 3},
                                           {.5, .5, 0},
                                           {0, .5, .5},
                                           {.5, 0, .5}};
  double sum = 0.0, area = 0.0;
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    const double a = face_area(m, f);
    for (const auto& w : kPoints) {
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      for (int k = 0; k < 3; ++k) p += w[k] * m.positions[m.faces[f][k]].cast<double>();
      sum += a * std::abs(p.norm() - 0.5) / 7.0;
    }
    area += a;
  }
  return sum / area;
}

// fusion.detail_surface "shading" with the image unchanged (geometry only): the only change a
// view asks for is the one from the mesh's faces to the surface its shading normals show. A
// coarse sphere (8 rings, 16 segments) moves toward the sphere its normals describe; at a crease
// angle of 0 the shading surface is the faces and nothing moves; a cube whose corners average
// their faces' normals (54.7° from each) stays a cube at the default crease angle, where the
// interpolated normals would round it.
TEST(Fidelity, BuiltinShadingSurfaceRoundsFacetsAndKeepsCreases) {
  const fs::path dir = testing_fixture::fresh_dir("e3d_fidelity", "shading_surface", false);
  RefineConfig c = identity_texture_config();
  c.run.backend = "builtin";
  c.run.texture_only = false;
  c.run.geometry_only = true;
  c.fusion.detail_surface = "shading";
  const Image texture = sphere_texture(256, 128, 0.05);
  const Mesh sphere = textured_sphere(texture, 8, 16);
  const RefineResult r = refine_mesh(sphere, c, dir / "sphere");
  const double before = sphere_distance(sphere);
  const double after = sphere_distance(r.mesh);
  std::printf("coarse sphere, shading surface: mean distance to the sphere %.3g -> %.3g\n", before,
              after);
  EXPECT_LT(after, 0.6 * before);

  const double default_crease = c.fusion.shading_crease_deg;
  c.fusion.shading_crease_deg = 0.0;
  const RefineResult flat = refine_mesh(sphere, c, dir / "crease0");
  EXPECT_GE(still_geometry_views(flat), 2);
  EXPECT_TRUE(flat.mesh.positions == sphere.positions);

  c.fusion.shading_crease_deg = default_crease;
  Mesh cube = make_cube(1.0f);
  cube.normals.clear();
  for (const Eigen::Vector3f& p : cube.positions) cube.normals.push_back(p.normalized());
  cube.normal_faces = cube.faces;
  Material mat;
  mat.base_color_texture = std::make_shared<const Image>(texture);
  cube.materials = {mat};
  const RefineResult kept = refine_mesh(cube, c, dir / "cube");
  EXPECT_GE(still_geometry_views(kept), 2);
  EXPECT_TRUE(kept.mesh.positions == cube.positions);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace e3d
