#include "render/gbuffer.hpp"

#include <gtest/gtest.h>

#include "../camera_fixture.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <set>
#include <span>
#include <thread>

#include "core/error.hpp"
#include "core/primitives.hpp"
#include "render/texture_sample.hpp"

namespace e3d {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr float kBackground4[4] = {1.0f, 1.0f, 1.0f, 0.0f};  // colour of background pixels

using testing_fixture::make_camera;

// The ray of pixel (x, y), as the renderer documents it.
struct Ray {
  Eigen::Vector3d o;
  Eigen::Vector3d d;
};
Ray pixel_ray(const Camera& c, double px, double py) {
  return {pixel_to_world(c, {px, py}, 0.0), view_direction(c)};
}

double angle(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

Eigen::Vector3d vec3(const Image& image, int y, int x) {
  const float* p = image.pixel(y, x);
  return {p[0], p[1], p[2]};
}

double psnr(const Image& a, const Image& b, int channels) {
  double se = 0.0;
  std::size_t n = 0;
  for (int y = 0; y < a.height(); ++y) {
    for (int x = 0; x < a.width(); ++x) {
      for (int c = 0; c < channels; ++c) {
        const double d = a.at(y, x, c) - b.at(y, x, c);
        se += d * d;
        ++n;
      }
    }
  }
  const double mse = se / static_cast<double>(n);
  return mse > 0.0 ? 10.0 * std::log10(1.0 / mse) : 1e9;
}

// ---------------------------------------------------------------------------------------------
// Sphere: icosphere(6), r = 0.5, exact vertex normals.
//
// Error bound. All vertices lie on the sphere, so each flat triangle lies inside it, at most its
// sagitta s_f = r − sqrt(r² − R_f²) deep (R_f: the triangle's circumradius; the plane through three
// points of the sphere cuts it in their circumcircle). Along a ray meeting the sphere at incidence
// cos θ, the triangle is hit at most ≈ s/cos θ farther than the sphere (first order; ×2 margin).
// A pixel centre at least 2 px inside the silhouette of radius r_px has
// cos θ ≥ sqrt(1 − ((r_px − 2)/r_px)²). So: |depth − analytic| ≤ 2·s_max/cos_min + 1e−5 (float),
// the same for the position. The interpolated normal: the vertex normals are p_i / r, so
// normalize(Σ w_i n_i) is exactly the radial direction of the hit point on the triangle; it differs
// from the analytic normal at the sphere hit by at most the angle that the two points subtend at
// the centre, ≤ depth bound / (r − s_max), plus float rounding (1e−5).
// ---------------------------------------------------------------------------------------------

struct SphereFixture {
  float r = 0.5f;
  Mesh mesh = make_icosphere(6, 0.5f);
  double s_max = 0.0;
  SphereFixture() {
    for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
      const Eigen::Vector3d a =
          mesh.positions[static_cast<std::size_t>(mesh.faces[f][0])].cast<double>();
      const Eigen::Vector3d b =
          mesh.positions[static_cast<std::size_t>(mesh.faces[f][1])].cast<double>();
      const Eigen::Vector3d c =
          mesh.positions[static_cast<std::size_t>(mesh.faces[f][2])].cast<double>();
      const double la = (b - c).norm(), lb = (c - a).norm(), lc = (a - b).norm();
      const double area2 = (b - a).cross(c - a).norm();  // 2 × area
      const double circumradius = la * lb * lc / (2.0 * area2);
      s_max = std::max(s_max, r - std::sqrt(r * r - circumradius * circumradius));
    }
  }
};

class SphereViews : public ::testing::TestWithParam<std::pair<double, double>> {};

TEST_P(SphereViews, DepthPositionNormalMatchTheAnalyticSphere) {
  static const SphereFixture sphere;  // shared by the views: built once
  static const MeshRenderer renderer(sphere.mesh);
  ASSERT_EQ(sphere.mesh.faces.size(), 81920u);
  const auto [yaw, pitch] = GetParam();
  const Camera cam = make_camera(yaw, pitch, 256, 0.6);
  const GBuffer g = renderer.render(cam);
  ASSERT_EQ(g.depth.width(), 256);
  ASSERT_EQ(g.color.channels(), 4);

  const double r = sphere.r;
  const double s = pixel_size(cam);
  const double r_px = r / s;
  const double margin = 2.0;
  const double cos_min = std::sqrt(1.0 - std::pow((r_px - margin) / r_px, 2));
  const double depth_bound = 2.0 * sphere.s_max / cos_min + 1e-5;
  const double normal_bound = depth_bound / (r - sphere.s_max) + 1e-5;
  ASSERT_LT(depth_bound, 1e-3);  // the brief's bound: 1e−3 of the box size (1)
  ASSERT_LT(normal_bound, 2e-3);
  const Eigen::Matrix3d rot = view_rotation(cam);

  double max_depth = 0.0, max_pos = 0.0, max_normal = 0.0, max_radial = 0.0, max_cos = 0.0;
  double max_bary = 0.0;
  std::size_t fg = 0, checked = 0;
  for (int y = 0; y < cam.height; ++y) {
    for (int x = 0; x < cam.width; ++x) {
      fg += g.foreground.at(y, x) > 0.5f ? 1 : 0;
      const Ray ray = pixel_ray(cam, x + 0.5, y + 0.5);
      const Eigen::Vector3d perp = ray.o - ray.o.dot(ray.d) * ray.d;  // from the centre line
      const double rho = perp.norm() / s;                             // in pixels
      if (rho > r_px + margin) {
        ASSERT_EQ(g.foreground.at(y, x), 0.0f) << x << "," << y;
        ASSERT_EQ(g.face_at(y, x), -1);
        ASSERT_TRUE(std::isinf(g.depth.at(y, x)));
        ASSERT_EQ(g.color.at(y, x, 3), 0.0f);
        ASSERT_EQ(g.color.at(y, x, 0), 1.0f);
        ASSERT_EQ(g.cosine.at(y, x), 0.0f);
        continue;
      }
      if (rho > r_px - margin) continue;
      ASSERT_EQ(g.foreground.at(y, x), 1.0f) << x << "," << y;
      ++checked;
      const double b = ray.o.dot(ray.d);
      const double t = -b - std::sqrt(b * b - (ray.o.squaredNorm() - r * r));
      const Eigen::Vector3d hit = ray.o + t * ray.d;
      const Eigen::Vector3d n_view = rot * (hit / r);
      const Eigen::Vector3d pos = vec3(g.position, y, x);
      const Eigen::Vector3d n = vec3(g.normal, y, x);
      max_depth = std::max(max_depth, std::abs(g.depth.at(y, x) - t));
      max_pos = std::max(max_pos, (pos - hit).norm());
      max_normal = std::max(max_normal, angle(n, n_view));
      max_radial = std::max(max_radial, angle(n, rot * pos));  // interpolation is exact
      max_cos = std::max(max_cos, std::abs(g.cosine.at(y, x) - std::clamp(n.z(), 0.0, 1.0)));
      EXPECT_NEAR(n.norm(), 1.0, 1e-5);
      // Barycentrics reproduce the hit point from the face's three corners.
      const int f = g.face_at(y, x);
      ASSERT_GE(f, 0);
      Eigen::Vector3d from_corners = Eigen::Vector3d::Zero();
      for (int k = 0; k < 3; ++k) {
        const double w = g.barycentric.at(y, x, k);
        ASSERT_GE(w, -1e-5);
        from_corners += w * sphere.mesh
                                .positions[static_cast<std::size_t>(
                                    sphere.mesh.faces[static_cast<std::size_t>(f)][k])]
                                .cast<double>();
      }
      max_bary = std::max(max_bary, (from_corners - pos).norm());
    }
  }
  EXPECT_GT(checked, 30000u);
  EXPECT_LT(max_depth, depth_bound);
  EXPECT_LT(max_pos, depth_bound);
  EXPECT_LT(max_normal, normal_bound);
  EXPECT_LT(max_radial, 2e-5);
  EXPECT_LT(max_cos, 1e-6);
  EXPECT_LT(max_bary, 2e-6);
  const double area = kPi * r_px * r_px;
  EXPECT_NEAR(static_cast<double>(fg), area, 0.01 * area);
}

INSTANTIATE_TEST_SUITE_P(Views, SphereViews,
                         ::testing::Values(std::pair{0.0, 0.0}, std::pair{90.0, 0.0},
                                           std::pair{30.0, 45.0}, std::pair{200.0, -60.0}));

TEST(Render, PositionsProjectBackOntoTheirPixelCentres) {
  const Mesh mesh = make_icosphere(3, 0.5f);
  const MeshRenderer renderer(mesh);
  Camera cam = make_camera(30, 45, 64, 0.6);
  cam.height = 48;  // not square: the pixel size follows the shorter side
  const GBuffer g = renderer.render(cam);
  std::size_t hits = 0;
  for (int y = 0; y < cam.height; ++y) {
    for (int x = 0; x < cam.width; ++x) {
      if (g.foreground.at(y, x) == 0.0f) continue;
      ++hits;
      const Eigen::Vector3d p = vec3(g.position, y, x);
      const Eigen::Vector2d px = world_to_pixel(cam, p);
      EXPECT_NEAR(px.x(), x + 0.5, 1e-3);
      EXPECT_NEAR(px.y(), y + 0.5, 1e-3);
      EXPECT_NEAR(-world_to_view(cam, p).z(), g.depth.at(y, x), 1e-5);
    }
  }
  EXPECT_GT(hits, 1000u);
}

TEST(Render, AsymmetricSceneLandsWhereTheCameraConventionSays) {
  // A small quad at world +X. From yaw 0 (camera at −Z looking along +Z) image right is world −X,
  // so the quad is on the left; from yaw 180 (camera at +Z) it is on the right. Raised to +Y it is
  // in the top half either way.
  Mesh quad = make_quad(0.1f);
  for (auto& p : quad.positions) p += Eigen::Vector3f(0.3f, 0.2f, 0.0f);
  const MeshRenderer renderer(quad);
  for (double yaw : {0.0, 180.0}) {
    const GBuffer g = renderer.render(make_camera(yaw, 0, 64, 0.5));
    double sx = 0.0, sy = 0.0, n = 0.0;
    for (int y = 0; y < 64; ++y) {
      for (int x = 0; x < 64; ++x) {
        if (g.foreground.at(y, x) == 0.0f) continue;
        sx += x + 0.5;
        sy += y + 0.5;
        n += 1.0;
      }
    }
    ASSERT_GT(n, 0.0);
    EXPECT_NEAR(sy / n, 32.0 - 0.2 / (1.0 / 64.0), 0.5);
    EXPECT_NEAR(sx / n, yaw == 0.0 ? 32.0 - 0.3 * 64.0 : 32.0 + 0.3 * 64.0, 0.5) << yaw;
  }
}

// ---------------------------------------------------------------------------------------------
// Cube: flat faces, so depth, position and normal are exact (float rounding only).
// ---------------------------------------------------------------------------------------------

struct BoxHit {
  bool hit = false;
  double t = 0.0;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
};

// Slab intersection with the axis-aligned box [−h, h]³ (first, entering face).
BoxHit intersect_box(const Ray& ray, double h) {
  double t0 = -std::numeric_limits<double>::infinity();
  double t1 = std::numeric_limits<double>::infinity();
  int axis = -1;
  double sign = 0.0;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(ray.d[k]) < 1e-12) {
      if (std::abs(ray.o[k]) > h) return {};
      continue;
    }
    double a = (-h - ray.o[k]) / ray.d[k];
    double b = (h - ray.o[k]) / ray.d[k];
    const double entering_sign = ray.d[k] > 0 ? -1.0 : 1.0;
    if (a > b) std::swap(a, b);
    if (a > t0) {
      t0 = a;
      axis = k;
      sign = entering_sign;
    }
    t1 = std::min(t1, b);
  }
  if (t0 > t1 || axis < 0) return {};
  BoxHit out;
  out.hit = true;
  out.t = t0;
  out.normal[axis] = sign;
  return out;
}

class CubeViews : public ::testing::TestWithParam<std::pair<double, double>> {};

TEST_P(CubeViews, FlatFacesAreExact) {
  const Mesh cube = make_cube(1.0f);
  const MeshRenderer renderer(cube);
  const auto [yaw, pitch] = GetParam();
  const Camera cam = make_camera(yaw, pitch, 256, 0.9);
  const GBuffer g = renderer.render(cam);
  const Eigen::Matrix3d rot = view_rotation(cam);
  std::set<std::tuple<int, int, int>> faces_seen;
  std::size_t checked = 0;
  for (int y = 0; y < cam.height; ++y) {
    for (int x = 0; x < cam.width; ++x) {
      // Only pixels whose 5 × 5 neighbourhood sees one face (2 px from silhouettes and edges).
      const BoxHit centre = intersect_box(pixel_ray(cam, x + 0.5, y + 0.5), 0.5);
      bool uniform = true;
      for (int dy = -2; dy <= 2 && uniform; ++dy) {
        for (int dx = -2; dx <= 2 && uniform; ++dx) {
          const BoxHit n = intersect_box(pixel_ray(cam, x + 0.5 + dx, y + 0.5 + dy), 0.5);
          uniform = n.hit == centre.hit && (!n.hit || n.normal == centre.normal);
        }
      }
      if (!uniform) continue;
      ++checked;
      if (!centre.hit) {
        ASSERT_EQ(g.foreground.at(y, x), 0.0f) << x << "," << y;
        continue;
      }
      ASSERT_EQ(g.foreground.at(y, x), 1.0f) << x << "," << y;
      const Eigen::Vector3d nv = rot * centre.normal;
      const Ray ray = pixel_ray(cam, x + 0.5, y + 0.5);
      EXPECT_NEAR(g.depth.at(y, x), centre.t, 2e-6);
      EXPECT_LT((vec3(g.position, y, x) - (ray.o + centre.t * ray.d)).norm(), 3e-6);
      EXPECT_LT((vec3(g.normal, y, x) - nv).norm(), 1e-6) << x << "," << y;
      EXPECT_NEAR(g.cosine.at(y, x), nv.z(), 1e-6);
      // The face id is one of the two triangles of that side.
      const Eigen::Vector3f fn = face_normal(cube, static_cast<std::size_t>(g.face_at(y, x)));
      EXPECT_LT((fn.cast<double>() - centre.normal).norm(), 1e-6);
      faces_seen.insert({static_cast<int>(centre.normal.x()), static_cast<int>(centre.normal.y()),
                         static_cast<int>(centre.normal.z())});
    }
  }
  EXPECT_GT(checked, 40000u);
  if (std::abs(pitch) > 1.0 && std::fmod(yaw, 90.0) != 0.0) {
    EXPECT_EQ(faces_seen.size(), 3u);
  } else {
    EXPECT_EQ(faces_seen.size(), 1u);
  }
}

INSTANTIATE_TEST_SUITE_P(Views, CubeViews,
                         ::testing::Values(std::pair{0.0, 0.0}, std::pair{90.0, 0.0},
                                           std::pair{30.0, 45.0}, std::pair{200.0, -60.0}));

TEST(Render, CubeFaceOnHasUnitDepthAndSquareArea) {
  // yaw 0: camera at (0, 0, −1.5), the −Z side at z = −0.5 is 1 in front of the camera plane.
  const Camera cam = make_camera(0, 0, 128, 0.8);
  const GBuffer g = render_gbuffer(make_cube(1.0f), cam);
  std::size_t fg = 0;
  for (int y = 0; y < 128; ++y) {
    for (int x = 0; x < 128; ++x) {
      if (g.foreground.at(y, x) == 0.0f) continue;
      ++fg;
      EXPECT_NEAR(g.depth.at(y, x), 1.0f, 1e-6);
      EXPECT_LT((vec3(g.normal, y, x) - Eigen::Vector3d(0, 0, 1)).norm(), 1e-6);
      EXPECT_FLOAT_EQ(g.cosine.at(y, x), 1.0f);
    }
  }
  // Side 1 over a window of 1.6: 80 × 80 px.
  EXPECT_EQ(fg, 80u * 80u);
}

// The face-normal layer of a smooth-shaded icosahedron: every covered pixel's normal, taken back to
// world space, is its face's plane normal, so that the hit point lies at the inradius along it
// (icosahedron: inradius / circumradius = 0.794654), while the interpolated shading normals bend
// away from it across each face.
TEST(Render, FaceNormalImageIsThePlaneOfEachFace) {
  Mesh ico = make_icosphere(0, 0.5f);
  compute_vertex_normals(ico);
  const Camera cam = make_camera(30, 20, 96, 0.7);
  const GBuffer g = render_gbuffer(ico, cam);
  const Image n = face_normal_image(g, ico);
  const Eigen::Matrix3d r = view_rotation(cam);
  double worst_plane = 0.0, widest_bend = 0.0;
  int covered = 0;
  for (int y = 0; y < 96; ++y) {
    for (int x = 0; x < 96; ++x) {
      if (g.foreground.at(y, x) == 0.0f) {
        EXPECT_EQ(vec3(n, y, x).norm(), 0.0);
        continue;
      }
      ++covered;
      const Eigen::Vector3d nv = vec3(n, y, x);
      EXPECT_NEAR(nv.norm(), 1.0, 1e-6);
      const Eigen::Vector3d nw = r.transpose() * nv;
      const Eigen::Vector3d p = vec3(g.position, y, x);
      worst_plane = std::max(worst_plane, std::abs(p.dot(nw) - 0.5 * 0.794654));
      widest_bend =
          std::max(widest_bend, std::acos(std::clamp(nv.dot(vec3(g.normal, y, x)), -1.0, 1.0)));
    }
  }
  EXPECT_GT(covered, 1000);
  EXPECT_LT(worst_plane, 1e-4);
  EXPECT_GT(widest_bend * 180.0 / std::numbers::pi, 15.0);  // shading is not the face's plane
}

// The largest difference between two normal layers over the covered pixels of `g`.
double max_normal_difference(const GBuffer& g, const Image& a, const Image& b) {
  double worst = 0.0;
  for (int y = 0; y < g.normal.height(); ++y) {
    for (int x = 0; x < g.normal.width(); ++x) {
      if (g.foreground.at(y, x) == 0.0f) continue;
      worst = std::max(worst, (vec3(a, y, x) - vec3(b, y, x)).norm());
    }
  }
  return worst;
}

// A cube whose corners carry the averaged normal (each 54.7° from its three faces, the way a
// mesh smooth-shaded across its edges stores them): within the crease angle every corner is a
// crease and the layer is the faces' planes; at 180° it is the renderer's own interpolation. On a
// subdivided sphere (corners within about 4° of their faces) a 30° crease changes nothing.
TEST(Render, CreaseLimitedNormalsKeepCreasesAndSmoothCurves) {
  Mesh cube = make_cube(1.0f);
  cube.normals.clear();
  for (const Eigen::Vector3f& p : cube.positions) cube.normals.push_back(p.normalized());
  cube.normal_faces = cube.faces;
  const Camera cam = make_camera(30, 25, 96, 0.9);
  const GBuffer g = render_gbuffer(cube, cam);
  const Image faces = face_normal_image(g, cube);
  EXPECT_LT(max_normal_difference(g, crease_limited_normal_image(g, cube, 30.0), faces), 1e-6);
  EXPECT_LT(max_normal_difference(g, crease_limited_normal_image(g, cube, 54.0), faces), 1e-6);
  EXPECT_LT(max_normal_difference(g, crease_limited_normal_image(g, cube, 180.0), g.normal), 1e-5);
  EXPECT_GT(max_normal_difference(g, g.normal, faces), 0.3);  // the smooth layer does bend
  EXPECT_LT(max_normal_difference(g, crease_limited_normal_image(g, cube, 0.0), faces), 1e-6);

  Mesh sphere = make_icosphere(3, 0.5f);
  compute_vertex_normals(sphere);
  const GBuffer gs = render_gbuffer(sphere, cam);
  EXPECT_LT(max_normal_difference(gs, crease_limited_normal_image(gs, sphere, 30.0), gs.normal),
            1e-5);
  EXPECT_GT(max_normal_difference(gs, face_normal_image(gs, sphere), gs.normal), 0.02);

  EXPECT_THROW((void)crease_limited_normal_image(g, cube, -1.0), InputError);
  EXPECT_THROW((void)crease_limited_normal_image(g, cube, 181.0), InputError);
  EXPECT_THROW((void)crease_limited_normal_image(g, cube, std::nan("")), InputError);
}

// ---------------------------------------------------------------------------------------------
// Texture, colour, face ids.
// ---------------------------------------------------------------------------------------------

// Face-on camera for make_quad: at +Z looking along −Z, image right = +X, up = +Y (yaw 180).
Camera quad_camera(int size, double half_extent = 0.5) {
  return make_camera(180, 0, size, half_extent);
}

// A smooth, asymmetric RGB pattern of (u, v): different frequencies and phases per channel and
// axis, so that a flipped, transposed or shifted lookup cannot match.
Eigen::Vector3f pattern(double u, double v) {
  return {static_cast<float>(0.5 + 0.4 * std::sin(2 * kPi * (2 * u + 0.1))),
          static_cast<float>(0.5 + 0.4 * std::cos(2 * kPi * (3 * v + 0.2))),
          static_cast<float>(0.5 + 0.3 * std::sin(2 * kPi * (u + 2 * v)))};
}

std::shared_ptr<Image> pattern_texture(int size) {
  auto t = std::make_shared<Image>(size, size, 3);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const Eigen::Vector3f c = pattern((x + 0.5) / size, (y + 0.5) / size);
      for (int k = 0; k < 3; ++k) t->at(y, x, k) = c[k];
    }
  }
  return t;
}

TEST(Render, TexturedQuadFaceOnEqualsTheTextureAtPixelCentres) {
  // Pixel grid = texel grid: pixel (i, j) has uv ((i + 0.5)/64, (j + 0.5)/64), a texel centre.
  // (3 × 3 cells: most faces have no corner at uv (0, 0), so every corner weight matters.)
  Mesh quad = make_quad(0.5f, 3);
  const auto tex = pattern_texture(64);
  quad.materials[0].base_color_texture = tex;
  const GBuffer g = render_gbuffer(quad, quad_camera(64));
  Image expected(64, 64, 3);
  float max_err = 0.0f;
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      ASSERT_EQ(g.foreground.at(y, x), 1.0f);
      EXPECT_EQ(g.color.at(y, x, 3), 1.0f);
      for (int k = 0; k < 3; ++k) {
        expected.at(y, x, k) = tex->at(y, x, k);
        max_err = std::max(max_err, std::abs(g.color.at(y, x, k) - tex->at(y, x, k)));
      }
    }
  }
  EXPECT_GT(psnr(g.color, expected, 3), 60.0);
  EXPECT_LT(max_err, 1e-3f);
}

TEST(Render, TexturedQuadAtAnotherResolutionSamplesTheAnalyticPattern) {
  // 100² pixels over a 64² texture of a smooth pattern: the expected image is the pattern itself
  // at each pixel's uv (computed from the analytic function, not from the texture).
  Mesh quad = make_quad(0.5f, 3);
  quad.materials[0].base_color_texture = pattern_texture(64);
  quad.materials[0].wrap_u = quad.materials[0].wrap_v = WrapMode::kClamp;
  const GBuffer g = render_gbuffer(quad, quad_camera(100));
  Image expected(100, 100, 3);
  for (int y = 0; y < 100; ++y) {
    for (int x = 0; x < 100; ++x) {
      const Eigen::Vector3f c = pattern((x + 0.5) / 100.0, (y + 0.5) / 100.0);
      for (int k = 0; k < 3; ++k) expected.at(y, x, k) = c[k];
    }
  }
  EXPECT_GT(psnr(g.color, expected, 3), 40.0);
}

TEST(Render, HalfResolutionAveragesTwoByTwoTexels) {
  // 128² checker of 1-texel squares rendered at 64²: every pixel centre falls on a texel corner,
  // so bilinear filtering gives exactly the mean of the 2 × 2 texels around it (0.5). A half-texel
  // error in the texel-centre convention would give 0 or 1 instead.
  Mesh quad = make_quad(0.5f, 3);
  auto tex = std::make_shared<Image>(128, 128, 1);
  for (int y = 0; y < 128; ++y) {
    for (int x = 0; x < 128; ++x) tex->at(y, x) = static_cast<float>((x + y) % 2);
  }
  quad.materials[0].base_color_texture = tex;
  const GBuffer g = render_gbuffer(quad, quad_camera(64));
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) EXPECT_NEAR(g.color.at(y, x, 0), 0.5f, 1e-3f) << x << "," << y;
  }
}

TEST(Render, MaterialWrapModeIsHonoured) {
  // UVs scaled to [0, 2]: with clamp the right half repeats the last texel column, with repeat it
  // shows the texture again.
  Mesh quad = make_quad(0.5f, 2);
  for (auto& uv : quad.uvs) uv *= 2.0f;
  auto tex = std::make_shared<Image>(1, 4, 1);
  for (int x = 0; x < 4; ++x) tex->at(0, x) = 0.1f * static_cast<float>(x + 1);
  quad.materials[0].base_color_texture = tex;
  quad.materials[0].wrap_u = WrapMode::kClamp;
  const GBuffer clamp = render_gbuffer(quad, quad_camera(16));
  quad.materials[0].wrap_u = WrapMode::kRepeat;
  const GBuffer repeat = render_gbuffer(quad, quad_camera(16));
  // Pixel 9 (u = 2·9.5/16 = 1.1875): clamp → last texel 0.4; repeat → u 0.1875, between texels 0
  // and 1 a quarter of the way: 0.125.
  EXPECT_NEAR(clamp.color.at(5, 9, 0), 0.4f, 1e-5f);
  EXPECT_NEAR(repeat.color.at(5, 9, 0), 0.125f, 1e-5f);
}

TEST(Render, FaceIdsAndBarycentricsIndexTheRightFaces) {
  // make_quad(0.5, 1): face 0 = corners (−.5, .5), (−.5, −.5), (.5, −.5) (below the diagonal
  // y = −x), face 1 = (−.5, .5), (.5, −.5), (.5, .5). Two materials of different colours.
  Mesh quad = make_quad(0.5f);
  quad.uvs.clear();
  quad.uv_faces.clear();
  quad.face_materials = {0, 1};
  quad.materials[0].base_color_factor = {1, 0, 0, 1};
  quad.materials.push_back(Material{.name = "green", .base_color_factor = {0, 1, 0, 0.5f}});
  const Camera cam = quad_camera(64);
  const GBuffer g = render_gbuffer(quad, cam);
  std::size_t n0 = 0, n1 = 0;
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      const Eigen::Vector3d p = pixel_to_world(cam, {x + 0.5, y + 0.5}, 0.0);
      if (std::abs(p.x() + p.y()) < 1e-3) continue;  // on the diagonal
      const int f = p.x() + p.y() < 0 ? 0 : 1;
      ASSERT_EQ(g.face_at(y, x), f) << x << "," << y;
      (f == 0 ? n0 : n1)++;
      const Eigen::Vector4f expected =
          f == 0 ? Eigen::Vector4f(1, 0, 0, 1) : Eigen::Vector4f(0, 1, 0, 0.5f);
      for (int k = 0; k < 4; ++k) EXPECT_EQ(g.color.at(y, x, k), expected[k]);
      // Barycentrics by hand: solve p = w0 A + w1 B + w2 C in the plane z = 0.
      const Eigen::Vector3i& t = quad.faces[static_cast<std::size_t>(f)];
      const Eigen::Vector2d a =
          quad.positions[static_cast<std::size_t>(t[0])].head<2>().cast<double>();
      const Eigen::Vector2d b =
          quad.positions[static_cast<std::size_t>(t[1])].head<2>().cast<double>();
      const Eigen::Vector2d c =
          quad.positions[static_cast<std::size_t>(t[2])].head<2>().cast<double>();
      Eigen::Matrix2d m;
      m << b - a, c - a;
      const Eigen::Vector2d w12 = m.inverse() * (p.head<2>() - a);
      EXPECT_NEAR(g.barycentric.at(y, x, 0), 1.0 - w12.x() - w12.y(), 1e-5);
      EXPECT_NEAR(g.barycentric.at(y, x, 1), w12.x(), 1e-5);
      EXPECT_NEAR(g.barycentric.at(y, x, 2), w12.y(), 1e-5);
    }
  }
  EXPECT_GT(n0, 1900u);
  EXPECT_GT(n1, 1900u);
}

TEST(Render, VertexColoursAreInterpolatedAndMultipliedByTheFactor) {
  Mesh quad = make_quad(0.5f);
  quad.uvs.clear();
  quad.uv_faces.clear();
  quad.colors = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}};
  quad.materials[0].base_color_factor = {0.5f, 1.0f, 1.0f, 1.0f};
  const GBuffer g = render_gbuffer(quad, quad_camera(32));
  for (int y = 0; y < 32; ++y) {
    for (int x = 0; x < 32; ++x) {
      const std::size_t f = static_cast<std::size_t>(g.face_at(y, x));
      Eigen::Vector3f c = Eigen::Vector3f::Zero();
      for (int k = 0; k < 3; ++k) {
        c += g.barycentric.at(y, x, k) * quad.colors[static_cast<std::size_t>(quad.faces[f][k])];
      }
      EXPECT_NEAR(g.color.at(y, x, 0), 0.5f * c.x(), 1e-6f);
      EXPECT_NEAR(g.color.at(y, x, 1), c.y(), 1e-6f);
      EXPECT_NEAR(g.color.at(y, x, 2), c.z(), 1e-6f);
      EXPECT_EQ(g.color.at(y, x, 3), 1.0f);
    }
  }
  // Top-left pixel is next to vertex 0 (red), bottom-right next to vertex 3 (white).
  EXPECT_GT(g.color.at(0, 0, 0), 0.45f);
  EXPECT_LT(g.color.at(0, 0, 1), 0.1f);
  EXPECT_GT(g.color.at(31, 31, 2), 0.9f);
}

TEST(Render, BackFacingHitsShowTheSeenSide) {
  // make_quad faces +Z. From yaw 0 the camera is at −Z and sees its back: the normal layer holds
  // the normal of the seen side, toward the camera, and the cosine is 1.
  const Mesh quad = make_quad(0.5f);
  const GBuffer back = render_gbuffer(quad, make_camera(0, 0, 16, 0.6));
  const GBuffer front = render_gbuffer(quad, quad_camera(16, 0.6));
  std::size_t hits = 0;
  for (int y = 0; y < 16; ++y) {
    for (int x = 0; x < 16; ++x) {
      if (back.foreground.at(y, x) == 0.0f) continue;
      ++hits;
      EXPECT_LT((vec3(back.normal, y, x) - Eigen::Vector3d(0, 0, 1)).norm(), 1e-6);
      EXPECT_FLOAT_EQ(back.cosine.at(y, x), 1.0f);
      EXPECT_NEAR(back.depth.at(y, x), 1.5f, 1e-6f);
      // The same point seen from the front: same depth and normal; the image is mirrored.
      EXPECT_LT((vec3(front.normal, y, 15 - x) - Eigen::Vector3d(0, 0, 1)).norm(), 1e-6);
    }
  }
  EXPECT_GT(hits, 150u);
}

TEST(Render, MeshWithoutNormalsGetsSmoothOnes) {
  Mesh sphere = make_icosphere(4, 0.5f);
  sphere.normals.clear();
  sphere.normal_faces.clear();
  const Camera cam = make_camera(30, 20, 64, 0.6);
  const GBuffer g = render_gbuffer(sphere, cam);
  const Eigen::Matrix3d rot = view_rotation(cam);
  double max_err = 0.0;
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      if (g.foreground.at(y, x) == 0.0f) continue;
      max_err = std::max(max_err, angle(vec3(g.normal, y, x), rot * vec3(g.position, y, x)));
    }
  }
  // Area-weighted vertex normals of an icosphere are within a fraction of a degree of radial.
  EXPECT_LT(max_err, 0.01);
  EXPECT_GT(max_err, 0.0);
}

// ---------------------------------------------------------------------------------------------
// Supersampling.
// ---------------------------------------------------------------------------------------------

TEST(Render, SupersampledEdgesHaveFractionalAlphaAndInteriorsMatch) {
  // A 64² view of width 2 (1/32 per pixel) and a quad whose edges sit 0.6 px into the border
  // pixels: pixel columns 15 and 48 (rows likewise) are covered at x + 0.75 resp. x + 0.25 only:
  // coverage 1/2, corners 1/4. Their centres (x + 0.5) are inside, so the foreground is 1.
  const double px = 1.0 / 32.0;
  Mesh quad = make_quad(static_cast<float>(0.5 + 0.6 * px));
  quad.uvs.clear();
  quad.uv_faces.clear();
  quad.materials[0].base_color_factor = {0.2f, 0.4f, 0.6f, 1.0f};
  const MeshRenderer renderer(quad);
  const Camera cam = quad_camera(64, 1.0);
  const GBuffer plain = renderer.render(cam);
  const GBuffer ss = renderer.render(cam, {.supersample = true});
  auto coverage_1d = [](int i) {
    return i == 15 || i == 48 ? 0.5 : (i > 15 && i < 48 ? 1.0 : 0.0);
  };
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      const double cov = coverage_1d(x) * coverage_1d(y);
      ASSERT_NEAR(ss.color.at(y, x, 3), cov, 1e-6) << x << "," << y;
      const bool inside = x >= 15 && x <= 48 && y >= 15 && y <= 48;
      EXPECT_EQ(plain.foreground.at(y, x), inside ? 1.0f : 0.0f);
      EXPECT_EQ(plain.color.at(y, x, 3), inside ? 1.0f : 0.0f);
      if (cov > 0.0) {  // straight colour of the covered samples
        EXPECT_NEAR(ss.color.at(y, x, 0), 0.2f, 1e-6f);
        EXPECT_NEAR(ss.color.at(y, x, 1), 0.4f, 1e-6f);
        EXPECT_NEAR(ss.color.at(y, x, 2), 0.6f, 1e-6f);
      } else {
        for (int k = 0; k < 3; ++k) EXPECT_EQ(ss.color.at(y, x, k), 1.0f);
      }
      if (cov == 1.0) {
        for (int k = 0; k < 4; ++k) EXPECT_EQ(ss.color.at(y, x, k), plain.color.at(y, x, k));
      }
    }
  }
  // The other layers are the one-sample-per-pixel ones.
  EXPECT_EQ(ss.depth, plain.depth);
  EXPECT_EQ(ss.normal, plain.normal);
  EXPECT_EQ(ss.foreground, plain.foreground);
  EXPECT_EQ(ss.barycentric, plain.barycentric);
  EXPECT_EQ(ss.face_id, plain.face_id);
}

TEST(Render, SupersampledLinearTextureEqualsTheCentreSample) {
  // Bilinear filtering reproduces a texture that is linear in the texel coordinates, so the mean
  // of the four sub-samples (symmetric about the centre) equals the centre sample.
  Mesh quad = make_quad(0.5f, 3);
  auto tex = std::make_shared<Image>(64, 64, 3);
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      tex->at(y, x, 0) = static_cast<float>(x) / 63.0f;
      tex->at(y, x, 1) = static_cast<float>(y) / 63.0f;
      tex->at(y, x, 2) = 0.5f * static_cast<float>(x + y) / 63.0f;
    }
  }
  quad.materials[0].base_color_texture = tex;
  quad.materials[0].wrap_u = quad.materials[0].wrap_v = WrapMode::kClamp;
  const MeshRenderer renderer(quad);
  const Camera cam = quad_camera(48);
  const GBuffer plain = renderer.render(cam);
  const GBuffer ss = renderer.render(cam, {.supersample = true});
  for (int y = 2; y < 46; ++y) {
    for (int x = 2; x < 46; ++x) {
      for (int k = 0; k < 4; ++k) {
        EXPECT_NEAR(ss.color.at(y, x, k), plain.color.at(y, x, k), 1e-5f) << x << "," << y;
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Determinism, threads, reuse.
// ---------------------------------------------------------------------------------------------

void expect_same(const GBuffer& a, const GBuffer& b) {
  EXPECT_EQ(a.face_id, b.face_id);
  EXPECT_EQ(a.barycentric, b.barycentric);
  EXPECT_EQ(a.position, b.position);
  EXPECT_EQ(a.normal, b.normal);
  EXPECT_EQ(a.depth, b.depth);
  EXPECT_EQ(a.foreground, b.foreground);
  EXPECT_EQ(a.color, b.color);
  EXPECT_EQ(a.cosine, b.cosine);
}

Mesh textured_sphere() {
  Mesh m = make_icosphere(4, 0.5f);
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f p = m.positions[static_cast<std::size_t>(m.faces[f][k])];
      m.uvs.push_back({p.x() + 0.5f, 0.5f - p.y()});
    }
    const int b = static_cast<int>(3 * f);
    m.uv_faces.push_back({b, b + 1, b + 2});
  }
  m.materials[0].base_color_texture = pattern_texture(32);
  return m;
}

TEST(Render, IsDeterministicAndSafeFromTwoThreads) {
  const MeshRenderer renderer(textured_sphere());
  const Camera a = make_camera(30, 20, 96, 0.6);
  const Camera b = make_camera(200, -60, 80, 0.7);
  const GBuffer ref_a = renderer.render(a, {.supersample = true});
  const GBuffer ref_b = renderer.render(b);
  expect_same(renderer.render(a, {.supersample = true}), ref_a);
  for (int round = 0; round < 3; ++round) {
    GBuffer ga, ga2, gb;
    std::thread t1([&] { ga = renderer.render(a, {.supersample = true}); });
    std::thread t2([&] { gb = renderer.render(b); });
    std::thread t3([&] { ga2 = renderer.render(a, {.supersample = true}); });
    t1.join();
    t2.join();
    t3.join();
    expect_same(ga, ref_a);
    expect_same(ga2, ref_a);
    expect_same(gb, ref_b);
  }
}

TEST(Render, RenderingIntoAnExistingGBufferResetsEveryLayer) {
  const MeshRenderer renderer(textured_sphere());
  const Camera a = make_camera(0, 0, 64, 0.5);
  const Camera b = make_camera(90, 30, 64, 0.9);  // smaller on screen: more background
  GBuffer g = renderer.render(a, {.supersample = true});
  renderer.render(b, g);
  EXPECT_EQ(g.camera.yaw_deg, 90.0);
  expect_same(g, renderer.render(b));
  renderer.render(a, g, {.supersample = true});
  expect_same(g, renderer.render(a, {.supersample = true}));
  renderer.render(make_camera(0, 0, 32, 0.5), g);  // another size: reallocated
  expect_same(g, renderer.render(make_camera(0, 0, 32, 0.5)));
}

TEST(Render, MovedRendererStillRenders) {
  MeshRenderer first(make_cube());
  const GBuffer ref = first.render(make_camera(30, 45, 32, 0.9));
  MeshRenderer second(std::move(first));
  expect_same(second.render(make_camera(30, 45, 32, 0.9)), ref);
  MeshRenderer third(make_quad());
  third = std::move(second);
  expect_same(third.render(make_camera(30, 45, 32, 0.9)), ref);
}

// ---------------------------------------------------------------------------------------------
// RenderOptions::surface_color: the colour of meshes without UVs from a SurfaceColorSource.
// ---------------------------------------------------------------------------------------------

// A source whose colour is a known function of the point and normal it is given; counts calls.
class FunctionSource final : public SurfaceColorSource {
 public:
  // rgb = (0.5 + 0.4 p.x, 0.5 + 0.4 p.y, (n.z + 1)/2), alpha 1, or (n + 1)/2 with `by_normal`.
  explicit FunctionSource(bool by_normal = false) : by_normal_(by_normal) {}
  static Eigen::Vector4f of(const Eigen::Vector3f& p, const Eigen::Vector3f& n, bool by_normal) {
    if (by_normal) return {0.5f * (n.x() + 1), 0.5f * (n.y() + 1), 0.5f * (n.z() + 1), 1.0f};
    return {0.5f + 0.4f * p.x(), 0.5f + 0.4f * p.y(), 0.5f * (n.z() + 1), 1.0f};
  }
  void colors(std::span<const Eigen::Vector3f> points, std::span<const Eigen::Vector3f> normals,
              std::span<Eigen::Vector4f> out) const override {
    calls.fetch_add(1);
    total.fetch_add(points.size());
    std::size_t m = largest.load();
    while (points.size() > m && !largest.compare_exchange_weak(m, points.size())) {
    }
    for (std::size_t i = 0; i < points.size(); ++i) out[i] = of(points[i], normals[i], by_normal_);
  }
  mutable std::atomic<int> calls{0};
  mutable std::atomic<std::size_t> total{0};
  mutable std::atomic<std::size_t> largest{0};

 private:
  bool by_normal_;
};

TEST(RenderSurfaceColor, EveryHitGetsTheSourceColourOfItsPointAndWorldNormal) {
  // Cross-check: the colour layer against the source evaluated on the position layer and the
  // normal layer turned back to world space.
  const MeshRenderer renderer(make_icosphere(4, 0.5f));  // no UVs
  const FunctionSource source;
  const Camera cam = make_camera(30, 20, 100, 0.6);
  const GBuffer g = renderer.render(cam, {.surface_color = &source});
  const Eigen::Matrix3f rot_t = view_rotation(cam).cast<float>().transpose();
  int fg = 0;
  for (int y = 0; y < 100; ++y) {
    for (int x = 0; x < 100; ++x) {
      if (g.foreground.at(y, x) == 0.0f) {
        for (int k = 0; k < 4; ++k) ASSERT_EQ(g.color.at(y, x, k), kBackground4[k]);
        continue;
      }
      ++fg;
      const Eigen::Vector3f p(g.position.pixel(y, x));
      const Eigen::Vector3f n = rot_t * Eigen::Vector3f(g.normal.pixel(y, x));
      const Eigen::Vector4f want = FunctionSource::of(p, n, false);
      for (int k = 0; k < 4; ++k) ASSERT_NEAR(g.color.at(y, x, k), want[k], 1e-5f) << x << "," << y;
    }
  }
  // One call per 32×32 tile with hits (16 tiles at 100²), each with at most a tile's pixels.
  EXPECT_EQ(source.total.load(), static_cast<std::size_t>(fg));
  EXPECT_LE(source.calls.load(), 16);
  EXPECT_GE(source.calls.load(), 4);
  EXPECT_LE(source.largest.load(), 32u * 32u);
  // Every other layer is the plain render's.
  const GBuffer plain = renderer.render(cam);
  EXPECT_EQ(g.depth, plain.depth);
  EXPECT_EQ(g.normal, plain.normal);
  EXPECT_EQ(g.face_id, plain.face_id);
  EXPECT_EQ(g.position, plain.position);
}

TEST(RenderSurfaceColor, BackFacingHitsPassTheNormalOfTheSeenSide) {
  // make_quad faces +Z; the yaw-0 camera at z = −1.5 sees its back: the source must be given the
  // normal (0, 0, −1), toward the camera, like the flipped normal layer.
  Mesh quad = make_quad(0.5f);
  quad.uvs.clear();
  quad.uv_faces.clear();
  const FunctionSource source(true);
  for (const double yaw : {0.0, 180.0}) {
    const GBuffer g =
        render_gbuffer(quad, make_camera(yaw, 0, 32, 0.6), {.surface_color = &source});
    const float nz = yaw == 0.0 ? -1.0f : 1.0f;
    ASSERT_EQ(g.foreground.at(16, 16), 1.0f);
    EXPECT_NEAR(g.color.at(16, 16, 0), 0.5f, 1e-6f);
    EXPECT_NEAR(g.color.at(16, 16, 1), 0.5f, 1e-6f);
    EXPECT_NEAR(g.color.at(16, 16, 2), 0.5f * (nz + 1.0f), 1e-6f);
  }
}

TEST(RenderSurfaceColor, SupersampledHitsAverageLikeTexturedOnes) {
  // The source is linear in the point on the face-on quad, so the mean of the four symmetric
  // sub-samples is its value at the pixel centre; alpha is the same coverage as for a flat
  // material, edge pixels included (edges 0.6 px into the border pixels, as in the test above).
  const double px = 1.0 / 32.0;
  Mesh quad = make_quad(static_cast<float>(0.5 + 0.6 * px), 3);
  quad.uvs.clear();
  quad.uv_faces.clear();
  const MeshRenderer renderer(quad);
  const FunctionSource source;
  const Camera cam = quad_camera(64, 1.0);
  const GBuffer flat = renderer.render(cam, {.supersample = true});
  const GBuffer ss = renderer.render(cam, {.supersample = true, .surface_color = &source});
  const GBuffer one = renderer.render(cam, {.surface_color = &source});
  EXPECT_LE(source.largest.load(), 4u * 32u * 32u);
  int interior = 0;
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      ASSERT_EQ(ss.color.at(y, x, 3), flat.color.at(y, x, 3)) << x << "," << y;
      if (ss.color.at(y, x, 3) == 0.0f) {
        for (int k = 0; k < 3; ++k) EXPECT_EQ(ss.color.at(y, x, k), 1.0f);
      } else if (ss.color.at(y, x, 3) == 1.0f) {
        ++interior;
        for (int k = 0; k < 3; ++k) {
          ASSERT_NEAR(ss.color.at(y, x, k), one.color.at(y, x, k), 1e-5f) << x << "," << y;
        }
      }
    }
  }
  EXPECT_EQ(interior, 32 * 32);
}

TEST(RenderSurfaceColor, MeshesWithUvsIgnoreTheSource) {
  const MeshRenderer renderer(textured_sphere());
  const FunctionSource source;
  const Camera cam = make_camera(30, 20, 48, 0.6);
  EXPECT_EQ(renderer.render(cam, {.surface_color = &source}).color, renderer.render(cam).color);
  EXPECT_EQ(source.calls.load(), 0);
}

TEST(RenderSurfaceColor, AnExceptionFromTheSourceLeavesRender) {
  class Throwing final : public SurfaceColorSource {
   public:
    void colors(std::span<const Eigen::Vector3f>, std::span<const Eigen::Vector3f>,
                std::span<Eigen::Vector4f>) const override {
      throw InputError("no colour today");
    }
  };
  const Throwing source;
  const MeshRenderer renderer(make_icosphere(2, 0.5f));
  EXPECT_THROW((void)renderer.render(make_camera(0, 0, 64, 0.6), {.surface_color = &source}),
               InputError);
  EXPECT_THROW((void)renderer.render(make_camera(0, 0, 64, 0.6),
                                     {.supersample = true, .surface_color = &source}),
               InputError);
}

// ---------------------------------------------------------------------------------------------
// Errors and visualisations.
// ---------------------------------------------------------------------------------------------

TEST(Render, RejectsBadMeshesAndCameras) {
  EXPECT_THROW(MeshRenderer(Mesh{}), InputError);
  Mesh bad = make_quad();
  bad.faces[0][1] = 99;
  EXPECT_THROW((MeshRenderer(bad)), InputError);
  Mesh nan = make_quad();
  nan.positions[0].x() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW((MeshRenderer(nan)), InputError);
  Mesh short_normals = make_quad();
  short_normals.normal_faces.pop_back();
  EXPECT_THROW((MeshRenderer(short_normals)), InputError);
  Mesh bad_material = make_quad();
  bad_material.face_materials = {0, 3};
  EXPECT_THROW((MeshRenderer(bad_material)), InputError);
  Mesh colours = make_quad();
  colours.colors = {{1, 0, 0}};
  EXPECT_THROW((MeshRenderer(colours)), InputError);

  const MeshRenderer renderer(make_quad());
  Camera c = make_camera(0, 0, 16, 0.5);
  c.width = 0;
  EXPECT_THROW((void)renderer.render(c), InputError);
  c = make_camera(0, 0, 16, 0.0);
  EXPECT_THROW((void)renderer.render(c), InputError);
  c = make_camera(std::numeric_limits<double>::quiet_NaN(), 0, 16, 0.5);
  EXPECT_THROW((void)renderer.render(c), InputError);
}

TEST(Render, NormalAndDepthVisualisations) {
  const Camera cam = make_camera(0, 0, 65, 0.6);  // odd size: pixel 32 is the centre
  const GBuffer g = render_gbuffer(make_icosphere(4, 0.5f), cam);
  const Image nc = normal_to_color(g);
  const Image dg = depth_to_gray(g);
  ASSERT_EQ(nc.channels(), 3);
  ASSERT_EQ(dg.channels(), 1);
  // Centre: normal (0, 0, 1) → (0.5, 0.5, 1); nearest point → black.
  EXPECT_NEAR(nc.at(32, 32, 0), 0.5f, 1e-2f);
  EXPECT_NEAR(nc.at(32, 32, 1), 0.5f, 1e-2f);
  EXPECT_NEAR(nc.at(32, 32, 2), 1.0f, 1e-3f);
  EXPECT_LT(dg.at(32, 32), 1e-3f);
  // Background white; a pixel above the centre has a normal pointing up (green > 0.5).
  for (int c = 0; c < 3; ++c) EXPECT_EQ(nc.at(0, 0, c), 1.0f);
  EXPECT_EQ(dg.at(0, 0), 1.0f);
  EXPECT_GT(nc.at(10, 32, 1), 0.7f);
  EXPECT_NEAR(nc.at(32, 10, 0), 1.0f - nc.at(32, 54, 0), 1e-2f);  // left/right symmetric
  float lo = 1.0f, hi = 0.0f;
  for (int y = 0; y < 65; ++y) {
    for (int x = 0; x < 65; ++x) {
      if (g.foreground.at(y, x) == 0.0f) continue;
      lo = std::min(lo, dg.at(y, x));
      hi = std::max(hi, dg.at(y, x));
      // Gray is affine in depth: near dark, far light.
      EXPECT_GE(dg.at(y, x), 0.0f);
      EXPECT_LE(dg.at(y, x), 1.0f);
    }
  }
  EXPECT_EQ(lo, 0.0f);
  EXPECT_EQ(hi, 1.0f);
}

}  // namespace
}  // namespace e3d
