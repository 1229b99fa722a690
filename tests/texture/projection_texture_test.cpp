#include "texture/projection_texture.hpp"

#include <gtest/gtest.h>

#include "../camera_fixture.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <random>
#include <vector>

#include "core/camera.hpp"
#include "core/error.hpp"
#include "core/image_ops.hpp"
#include "core/primitives.hpp"
#include "core/transform.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"
#include "texture/bake.hpp"

namespace e3d {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

using testing_fixture::make_camera;

// An image of one colour on the foreground of `g` (alpha 1), white with alpha 0 elsewhere.
Image flat_image(const GBuffer& g, const Eigen::Vector3f& rgb) {
  Image out(g.camera.height, g.camera.width, 4);
  for (int y = 0; y < out.height(); ++y) {
    for (int x = 0; x < out.width(); ++x) {
      const bool fg = g.foreground.at(y, x) > 0.5f;
      for (int k = 0; k < 3; ++k) out.at(y, x, k) = fg ? rgb[k] : 1.0f;
      out.at(y, x, 3) = fg ? 1.0f : 0.0f;
    }
  }
  return out;
}

ProjectionView view_of(const MeshRenderer& renderer, const Camera& cam, const Eigen::Vector3f& rgb,
                       bool refined) {
  const GBuffer g = renderer.render(cam);
  return {cam, flat_image(g, rgb), g.depth, refined};
}

void expect_rgba(const Eigen::Vector4f& got, const Eigen::Vector4f& want, float tol) {
  for (int k = 0; k < 4; ++k) EXPECT_NEAR(got[k], want[k], tol) << "channel " << k;
}

const Eigen::Vector4f kTransparent = Eigen::Vector4f::Zero();
const Eigen::Vector3f kRed(1.0f, 0.0f, 0.0f);
const Eigen::Vector3f kGreen(0.0f, 1.0f, 0.0f);
const Eigen::Vector3f kBlue(0.0f, 0.0f, 1.0f);

// ---------------------------------------------------------------------------------------------
// The weight: smoothstep(0.3, 1, n · d) × (1 | 1e−8).
// ---------------------------------------------------------------------------------------------

TEST(ProjectionWeight, SmoothstepIsTheCubicRamp) {
  EXPECT_EQ(smoothstep(0.3, 1.0, 0.3), 0.0);
  EXPECT_EQ(smoothstep(0.3, 1.0, -1.0), 0.0);
  EXPECT_EQ(smoothstep(0.3, 1.0, 1.0), 1.0);
  EXPECT_EQ(smoothstep(0.3, 1.0, 2.0), 1.0);
  EXPECT_NEAR(smoothstep(0.3, 1.0, 0.65), 0.5, 1e-15);
  EXPECT_NEAR(smoothstep(0.3, 1.0, 0.3 + 0.25 * 0.7), 0.15625, 1e-15);  // t = 1/4: 1/16 · 5/2
  EXPECT_NEAR(smoothstep(0.0, 2.0, 1.5), 0.84375, 1e-15);               // t = 3/4: 9/16 · 3/2
  EXPECT_EQ(smoothstep(0.5, 0.5, 0.4), 0.0);                            // degenerate ramp: a step
  EXPECT_EQ(smoothstep(0.5, 0.5, 0.6), 1.0);
  EXPECT_EQ(smoothstep(0.3, 1.0, std::nan("")), 0.0);
}

TEST(ProjectionWeight, UnrefinedViewsAreScaledByTheFactor) {
  const ProjectionOptions o;
  EXPECT_DOUBLE_EQ(view_weight(0.65, true, o), 0.5);
  EXPECT_DOUBLE_EQ(view_weight(0.65, false, o), 0.5e-8);
  EXPECT_EQ(view_weight(0.2, true, o), 0.0);
  EXPECT_EQ(view_weight(1.0, false, o), 1e-8);
}

// ---------------------------------------------------------------------------------------------
// One plane (make_quad, z = 0, normal +Z) seen by views from +Z.
// ---------------------------------------------------------------------------------------------

// Face-on view of make_quad: yaw 180 puts the camera at +Z looking along −Z.
constexpr double kFaceOn = 180.0;

TEST(Projection, OneRefinedViewGivesItsImageExactly) {
  const Mesh quad = make_quad(0.5f);
  const MeshRenderer renderer(quad);
  const Camera cam = make_camera(kFaceOn, 0, 64, 0.6);
  const GBuffer g = renderer.render(cam);
  // An image linear in the pixel index: bilinear sampling reproduces it between pixel centres.
  Image image(64, 64, 4);
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      image.at(y, x, 0) = static_cast<float>(x) / 64.0f;
      image.at(y, x, 1) = static_cast<float>(y) / 64.0f;
      image.at(y, x, 2) = 0.5f;
      image.at(y, x, 3) = g.foreground.at(y, x);
    }
  }
  ProjectionTexture tex;
  EXPECT_EQ(tex.add_view({cam, image, g.depth, true}), 0);
  const Eigen::Vector3f n(0.0f, 0.0f, 1.0f);
  const double depth = 1.5;  // the plane z = 0 seen from z = 1.5
  for (const auto& [px, py] : {std::pair{20.5, 30.5}, {40.5, 12.5}, {20.75, 30.25}}) {
    const Eigen::Vector3f p = pixel_to_world(cam, {px, py}, depth).cast<float>();
    ASSERT_NEAR(p.z(), 0.0f, 1e-6f);
    const Eigen::Vector4f want(static_cast<float>((px - 0.5) / 64.0),
                               static_cast<float>((py - 0.5) / 64.0), 0.5f, 1.0f);
    expect_rgba(tex.color_at(p, n), want, 1e-5f);
  }
  // The other side of the plane faces away from the camera: no colour.
  const Eigen::Vector3f p = pixel_to_world(cam, {20.5, 30.5}, depth).cast<float>();
  EXPECT_EQ(tex.color_at(p, -n), kTransparent);
  // A normal that is not unit length is normalized.
  expect_rgba(tex.color_at(p, 3.0f * n), {20.0f / 64.0f, 30.0f / 64.0f, 0.5f, 1.0f}, 1e-5f);
}

// ---------------------------------------------------------------------------------------------
// Catmull-Rom inside the surface, bilinear where the 4×4 footprint is not all valid.
// ---------------------------------------------------------------------------------------------

// A face-on view of make_quad(0.5) at 64 px, half extent 0.6: the quad covers pixels 5 … 58 in x
// and y (its edges at px = 32 ± 26.67, see SilhouetteTexelsTakeTheObjectColourNotTheBackground).
// Red is quadratic in the pixel column, green quadratic in the pixel row, blue constant; alpha is
// the foreground. Colour is set on the background too (with alpha 0), so a tap that is wrongly
// used there would not show by its colour: only the validity rule separates the two paths.
constexpr float kCurve = 28.0f;  // red = ((x − 32)/28)², in [0, 1] on the quad's pixels
float quad_red(double u) { return static_cast<float>(std::pow((u - 32.0) / kCurve, 2.0)); }
float quad_green(double v) { return static_cast<float>(std::pow((v - 30.0) / kCurve, 2.0)); }

Image quadratic_image(const GBuffer& g) {
  Image image(g.camera.height, g.camera.width, 4);
  for (int y = 0; y < image.height(); ++y) {
    for (int x = 0; x < image.width(); ++x) {
      image.at(y, x, 0) = std::min(quad_red(x), 1.0f);
      image.at(y, x, 1) = std::min(quad_green(y), 1.0f);
      image.at(y, x, 2) = 0.5f;
      image.at(y, x, 3) = g.foreground.at(y, x);
    }
  }
  return image;
}

// The bilinear blend of the 2×2 taps around continuous pixel (px, py), all taps valid (the
// header's formula with alpha 1 everywhere).
Eigen::Vector3f bilinear(const Image& image, double px, double py) {
  const double fx = px - 0.5;
  const double fy = py - 0.5;
  const int x0 = static_cast<int>(std::floor(fx));
  const int y0 = static_cast<int>(std::floor(fy));
  const double ax = fx - x0;
  const double ay = fy - y0;
  Eigen::Vector3f out = Eigen::Vector3f::Zero();
  for (int dy = 0; dy < 2; ++dy) {
    for (int dx = 0; dx < 2; ++dx) {
      const double b = (dx != 0 ? ax : 1.0 - ax) * (dy != 0 ? ay : 1.0 - ay);
      for (int k = 0; k < 3; ++k) {
        out[k] += static_cast<float>(b * image.at(y0 + dy, x0 + dx, k));
      }
    }
  }
  return out;
}

TEST(ProjectionCubic, QuadraticImagesComeBackExactlyInsideTheSurface) {
  // Catmull-Rom (Keys' a = −½ cubic) reproduces quadratics exactly; bilinear misses a quadratic
  // a·u² by a·t(1 − t) at fraction t, here up to 0.25/28² = 3.2e−4. Points whose 4×4 footprint
  // lies well inside the quad must come back at the quadratic's value to float rounding.
  const Mesh quad = make_quad(0.5f);
  const MeshRenderer renderer(quad);
  const Camera cam = make_camera(kFaceOn, 0, 64, 0.6);
  const GBuffer g = renderer.render(cam);
  ASSERT_EQ(g.foreground.at(30, 5), 1.0f);
  ASSERT_EQ(g.foreground.at(30, 58), 1.0f);
  ASSERT_EQ(g.foreground.at(30, 4), 0.0f);
  const Image image = quadratic_image(g);
  ProjectionTexture tex;
  tex.add_view({cam, image, g.depth, true});
  const Eigen::Vector3f n(0.0f, 0.0f, 1.0f);
  int checked = 0;
  for (const double px : {8.8, 12.3, 20.5, 27.65, 33.15, 40.9, 47.42, 55.71}) {
    for (const double py : {8.25, 17.6, 30.62, 38.05, 49.9, 55.35}) {
      SCOPED_TRACE(::testing::Message() << "px " << px << " py " << py);
      const Eigen::Vector3f p = pixel_to_world(cam, {px, py}, 1.5).cast<float>();
      ASSERT_NEAR(p.z(), 0.0f, 1e-6f);
      const Eigen::Vector4f got = tex.color_at(p, n);
      // Pixel index u at continuous coordinate px: u = px − ½ (pixel centres at u + ½).
      const Eigen::Vector4f want(quad_red(px - 0.5), quad_green(py - 0.5), 0.5f, 1.0f);
      expect_rgba(got, want, 2e-6f);
      EXPECT_EQ(got[2], 0.5f);  // the constant channel stays exactly constant
      // The tolerance is far below what bilinear gives at this point (counted below).
      const Eigen::Vector3f lin = bilinear(image, px, py);
      const float lin_err = std::max(std::abs(lin[0] - want[0]), std::abs(lin[1] - want[1]));
      if (lin_err > 5e-5f) ++checked;
    }
  }
  // Every sampled point is one where bilinear is off by > 25× the tolerance: the fractions are
  // chosen with t(1 − t) ≥ 0.07 in some axis, a bilinear error ≥ 9e−5.
  EXPECT_EQ(checked, 48);
}

TEST(ProjectionCubic, UniformRegionStaysExactlyItsColour) {
  // Catmull-Rom weights sum to 1 only up to rounding; the colour must still be exactly the
  // region's (not within an ulp) at arbitrary fractional positions.
  const Mesh quad = make_quad(0.5f);
  const MeshRenderer renderer(quad);
  const Camera cam = make_camera(kFaceOn, 0, 64, 0.6);
  const Eigen::Vector3f rgb(0.3f, 0.7f, 0.123f);
  ProjectionTexture tex;
  tex.add_view(view_of(renderer, cam, rgb, true));
  const Eigen::Vector3f n(0.0f, 0.0f, 1.0f);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(8.0, 56.0);  // 4×4 footprints inside the quad
  for (int i = 0; i < 300; ++i) {
    const double px = u(rng);
    const double py = u(rng);
    const Eigen::Vector3f p = pixel_to_world(cam, {px, py}, 1.5).cast<float>();
    ASSERT_EQ(tex.color_at(p, n), Eigen::Vector4f(0.3f, 0.7f, 0.123f, 1.0f))
        << "px " << px << " py " << py;
  }
}

TEST(ProjectionCubic, FootprintTouchingTheSilhouetteFallsBackToBilinear) {
  // Points whose 2×2 bilinear taps are all on the quad but whose 4×4 footprint reaches a
  // background pixel (alpha 0, depth +inf): the colour is the bilinear formula, which differs
  // from the quadratic (what Catmull-Rom would give on the quadratic image) by ≥ 1e−4 here.
  const Mesh quad = make_quad(0.5f);
  const MeshRenderer renderer(quad);
  const Camera cam = make_camera(kFaceOn, 0, 64, 0.6);
  const GBuffer g = renderer.render(cam);
  const Image image = quadratic_image(g);
  ProjectionTexture tex;
  tex.add_view({cam, image, g.depth, true});
  const Eigen::Vector3f n(0.0f, 0.0f, 1.0f);
  // Right edge: fx = px − ½ ∈ [57, 58) puts the bilinear taps on columns 57, 58 (on the quad)
  // and the cubic's on 56 … 59 (59 is background). Left edge: fx ∈ [5, 6): bilinear 5, 6, cubic
  // 4 … 7 (4 is background). Top and bottom edges likewise in py.
  struct Case {
    double px, py;
  };
  for (const Case c : {Case{57.8, 30.3}, Case{58.2, 20.7}, Case{5.8, 33.3}, Case{6.35, 44.6},
                       Case{30.3, 57.8}, Case{41.7, 5.75}, Case{57.75, 57.75}}) {
    SCOPED_TRACE(::testing::Message() << "px " << c.px << " py " << c.py);
    const int x0 = static_cast<int>(std::floor(c.px - 0.5));
    const int y0 = static_cast<int>(std::floor(c.py - 0.5));
    // The premise: the 2×2 taps are on the quad, the 4×4 footprint is not.
    bool inner = true;
    bool outer = true;
    for (int dy = -1; dy <= 2; ++dy) {
      for (int dx = -1; dx <= 2; ++dx) {
        const bool fg = g.foreground.at(y0 + dy, x0 + dx) == 1.0f;
        outer = outer && fg;
        if (dx >= 0 && dx <= 1 && dy >= 0 && dy <= 1) inner = inner && fg;
      }
    }
    ASSERT_TRUE(inner);
    ASSERT_FALSE(outer);
    const Eigen::Vector3f p = pixel_to_world(cam, {c.px, c.py}, 1.5).cast<float>();
    const Eigen::Vector4f got = tex.color_at(p, n);
    const Eigen::Vector3f lin = bilinear(image, c.px, c.py);
    expect_rgba(got, {lin[0], lin[1], lin[2], 1.0f}, 2e-6f);
    const float cubic_gap = std::max(std::abs(lin[0] - quad_red(c.px - 0.5)),
                                     std::abs(lin[1] - quad_green(c.py - 0.5)));
    EXPECT_GT(cubic_gap, 1e-4f);
  }
  // Control: one pixel further in on each side the footprint is all on the quad and the cubic
  // takes over (the quadratic's value, not bilinear's).
  for (const Case c : {Case{56.8, 30.3}, Case{6.8, 33.3}, Case{30.3, 56.8}, Case{41.7, 6.75}}) {
    SCOPED_TRACE(::testing::Message() << "px " << c.px << " py " << c.py);
    const Eigen::Vector3f p = pixel_to_world(cam, {c.px, c.py}, 1.5).cast<float>();
    expect_rgba(tex.color_at(p, n), {quad_red(c.px - 0.5), quad_green(c.py - 0.5), 0.5f, 1.0f},
                2e-6f);
  }
}

TEST(Projection, TwoViewsBlendBySmoothstepWeights) {
  const Mesh quad = make_quad(0.5f);
  const MeshRenderer renderer(quad);
  // Face-on (n · d = 1, weight 1) and from 45° above (n · d = cos 45°).
  const Camera a = make_camera(kFaceOn, 0, 64, 0.6);
  const Camera b = make_camera(kFaceOn, 45, 64, 0.6);
  // Hand-computed: t = (cos 45° − 0.3)/0.7 = 0.58158112, t²(3 − 2t) = 0.62128575.
  const float wb = 0.62128575f;
  const Eigen::Vector3f n(0.0f, 0.0f, 1.0f);
  const std::vector<Eigen::Vector3f> points = {
      {0.0f, 0.0f, 0.0f}, {0.3f, -0.2f, 0.0f}, {-0.35f, 0.4f, 0.0f}};

  {
    ProjectionTexture tex;
    tex.add_view(view_of(renderer, a, kRed, true));
    tex.add_view(view_of(renderer, b, kGreen, true));
    for (const auto& p : points) {
      expect_rgba(tex.color_at(p, n), {1.0f / (1.0f + wb), wb / (1.0f + wb), 0.0f, 1.0f}, 1e-5f);
    }
    // A view at a grazing angle (n · d = cos 80° < 0.3) adds nothing.
    tex.add_view(view_of(renderer, make_camera(kFaceOn, 80, 64, 0.6), kBlue, true));
    expect_rgba(tex.color_at(points[1], n), {1.0f / (1.0f + wb), wb / (1.0f + wb), 0.0f, 1.0f},
                1e-5f);
  }
  {
    // Both unrefined: the common factor cancels, the same blend.
    ProjectionTexture tex;
    tex.add_view(view_of(renderer, a, kRed, false));
    tex.add_view(view_of(renderer, b, kGreen, false));
    expect_rgba(tex.color_at(points[0], n), {1.0f / (1.0f + wb), wb / (1.0f + wb), 0.0f, 1.0f},
                1e-5f);
    // Refining one of them makes it all but the only one (factor 1e−8 against 1).
    tex.set_image(1, flat_image(renderer.render(b), kGreen), true);
    expect_rgba(tex.color_at(points[0], n), {0.0f, 1.0f, 0.0f, 1.0f}, 1e-6f);
    EXPECT_GT(tex.color_at(points[0], n)[0], 0.0f);  // ... but the unrefined one still counts
    EXPECT_TRUE(tex.views()[1].refined);
    EXPECT_FALSE(tex.views()[0].refined);
  }
  {
    // An unrefined view alone still colours: unrefined views count when no refined one does.
    ProjectionTexture tex;
    tex.add_view(view_of(renderer, b, kGreen, false));
    expect_rgba(tex.color_at(points[2], n), {0.0f, 1.0f, 0.0f, 1.0f}, 1e-6f);
  }
}

TEST(Projection, SilhouetteTexelsTakeTheObjectColourNotTheBackground) {
  // The quad's edge x = 0.5 lands at px = 32 + 0.5/s = 58.667 (s = 1.2/64): pixel 58's centre is
  // on the quad, pixel 59's is not; 2×2 supersampled, pixel 58 has coverage 1/2 in x. A point
  // just inside the edge has a bilinear footprint half on the background (plain bilinear alpha
  // < 1): it must still take the quad's colour, neither white-washed nor dropped.
  Mesh quad = make_quad(0.5f);
  quad.materials[0].base_color_factor = {0.2f, 0.4f, 0.6f, 1.0f};
  const MeshRenderer renderer(quad);
  const Camera cam = make_camera(kFaceOn, 0, 64, 0.6);
  const Eigen::Vector3f n(0.0f, 0.0f, 1.0f);
  for (const bool supersample : {false, true}) {
    const GBuffer g = renderer.render(cam, {.supersample = supersample});
    ASSERT_EQ(g.foreground.at(30, 58), 1.0f);
    ASSERT_EQ(g.foreground.at(30, 59), 0.0f);
    ASSERT_NEAR(g.color.at(30, 58, 3), supersample ? 0.5f : 1.0f, 1e-6f);
    ProjectionTexture tex;
    tex.add_view({cam, g.color, g.depth, true});
    for (const float x : {0.499f, 0.495f, 0.49f, 0.0f}) {
      for (const float y : {0.0f, 0.3f, -0.499f}) {
        SCOPED_TRACE(::testing::Message() << "ss " << supersample << " x " << x << " y " << y);
        expect_rgba(tex.color_at({x, y, 0.0f}, n), {0.2f, 0.4f, 0.6f, 1.0f}, 1e-6f);
      }
    }
  }
}

TEST(Projection, PointsOutsideTheImageOrOnTheBackgroundGetNothing) {
  const Mesh quad = make_quad(0.3f);
  const MeshRenderer renderer(quad);
  const Camera cam = make_camera(kFaceOn, 0, 32, 0.5);
  ProjectionTexture tex;
  tex.add_view(view_of(renderer, cam, kRed, true));
  const Eigen::Vector3f n(0.0f, 0.0f, 1.0f);
  EXPECT_EQ(tex.color_at({0.1f, 0.1f, 0.0f}, n), Eigen::Vector4f(1.0f, 0.0f, 0.0f, 1.0f));
  EXPECT_EQ(tex.color_at({0.4f, 0.0f, 0.0f}, n), kTransparent);  // background, inside the image
  EXPECT_EQ(tex.color_at({0.7f, 0.0f, 0.0f}, n), kTransparent);  // outside the image
  // In front of or behind the plane by more than the tolerance (2 px = 2/32): not this surface.
  EXPECT_EQ(tex.color_at({0.1f, 0.1f, 0.1f}, n), kTransparent);
  EXPECT_EQ(tex.color_at({0.1f, 0.1f, -0.1f}, n), kTransparent);
  EXPECT_EQ(tex.color_at({0.1f, 0.1f, 0.02f}, n), Eigen::Vector4f(1.0f, 0.0f, 0.0f, 1.0f));
  // No view at all.
  const ProjectionTexture empty;
  EXPECT_EQ(empty.color_at({0.0f, 0.0f, 0.0f}, n), kTransparent);
}

TEST(Projection, TiltedPlaneIsNotSelfOccludedAtSteepAngles) {
  // A plane seen at 70° (n · d = 0.34, depth changes by 2.7 px per pixel) must not fail its own
  // depth test: the taps are compared with the tangent plane, not with the point's depth.
  const Mesh quad = make_quad(0.5f, 8);
  const MeshRenderer renderer(quad);
  const Camera cam = make_camera(kFaceOn, 70, 128, 0.6);
  ProjectionTexture tex;
  tex.add_view(view_of(renderer, cam, kRed, true));
  const Eigen::Vector3f n(0.0f, 0.0f, 1.0f);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-0.45f, 0.45f);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3f p(u(rng), u(rng), 0.0f);
    ASSERT_EQ(tex.color_at(p, n), Eigen::Vector4f(1.0f, 0.0f, 0.0f, 1.0f)) << p.transpose();
  }
}

// ---------------------------------------------------------------------------------------------
// Occlusion: a small cube in front of a large one.
// ---------------------------------------------------------------------------------------------

Mesh merged(const Mesh& a, Mesh b, const Eigen::Vector3f& offset_b) {
  Mesh m = a;
  const int np = static_cast<int>(m.positions.size());
  const int nt = static_cast<int>(m.uvs.size());
  const int nn = static_cast<int>(m.normals.size());
  for (auto& p : b.positions) m.positions.push_back(p + offset_b);
  for (auto& t : b.uvs) m.uvs.push_back(t);
  for (auto& n : b.normals) m.normals.push_back(n);
  for (std::size_t f = 0; f < b.faces.size(); ++f) {
    m.faces.push_back(b.faces[f] + Eigen::Vector3i::Constant(np));
    m.uv_faces.push_back(b.uv_faces[f] + Eigen::Vector3i::Constant(nt));
    m.normal_faces.push_back(b.normal_faces[f] + Eigen::Vector3i::Constant(nn));
  }
  return m;
}

struct CubeScene {
  // The large cube [−0.5, 0.5]³; the small one of edge 0.2 centred at c, in front of the large
  // cube's face z = −0.5 as the yaw-0 camera (at z = −1.5, looking +Z) sees it. Its shadow on that
  // face, seen from the yaw-0 view, is the square [0, 0.2] × [−0.05, 0.15].
  Eigen::Vector3f c{0.1f, 0.05f, -0.8f};
  float h = 0.1f;
  Mesh mesh = merged(make_cube(1.0f), make_cube(0.2f), c);
  MeshRenderer renderer{mesh};
  Camera front = make_camera(0, 0, 128, 0.6);
  Camera side = make_camera(-50, 0, 128, 0.8);  // at +X, front face at n · d = cos 50°

  [[nodiscard]] bool in_shadow(const Eigen::Vector3f& p, float margin) const {
    return std::abs(p.x() - c.x()) < h - margin && std::abs(p.y() - c.y()) < h - margin;
  }
  [[nodiscard]] bool out_of_shadow(const Eigen::Vector3f& p, float margin) const {
    return std::abs(p.x() - c.x()) > h + margin || std::abs(p.y() - c.y()) > h + margin;
  }
};

TEST(ProjectionOcclusion, HiddenPointsTakeNoColourFromTheOccludedView) {
  const CubeScene scene;
  const Eigen::Vector3f n(0.0f, 0.0f, -1.0f);  // the large cube's face z = −0.5
  const Eigen::Vector3f hidden(0.1f, 0.05f, -0.5f);
  const Eigen::Vector3f visible(-0.3f, -0.3f, -0.5f);
  const Eigen::Vector3f small_front(0.1f, 0.05f, -0.9f);
  ProjectionTexture tex;
  tex.add_view(view_of(scene.renderer, scene.front, kRed, true));
  EXPECT_EQ(tex.color_at(hidden, n), kTransparent);
  EXPECT_EQ(tex.color_at(visible, n), Eigen::Vector4f(1.0f, 0.0f, 0.0f, 1.0f));
  EXPECT_EQ(tex.color_at(small_front, n), Eigen::Vector4f(1.0f, 0.0f, 0.0f, 1.0f));

  // A second view from +X sees the hidden point past the small cube: it alone colours it, and it
  // blends with the front view where both see the face. Hand-computed weight of the side view:
  // t = (cos 50° − 0.3)/0.7 = 0.48969659, t²(3 − 2t) = 0.48454707.
  tex.add_view(view_of(scene.renderer, scene.side, kGreen, true));
  const float ws = 0.48454707f;
  expect_rgba(tex.color_at(hidden, n), {0.0f, 1.0f, 0.0f, 1.0f}, 1e-6f);
  expect_rgba(tex.color_at(visible, n), {1.0f / (1.0f + ws), ws / (1.0f + ws), 0.0f, 1.0f}, 1e-5f);
}

TEST(ProjectionOcclusion, RenderedWithTheHookTheShadowIsExactlyTheOccludedSquare) {
  // Cross-check against geometry: render the scene (without UVs) through the renderer hook from a
  // third view, coloured only by the front view (red). On the large cube's front face, pixels
  // inside the small cube's shadow square must be transparent, outside it red (a margin of 2
  // front-view pixels around the square's edges is left out).
  const CubeScene scene;
  Mesh bare = scene.mesh;
  bare.uvs.clear();
  bare.uv_faces.clear();
  const MeshRenderer renderer(bare);
  ProjectionTexture tex;
  tex.add_view(view_of(scene.renderer, scene.front, kRed, true));
  const Camera third = make_camera(-30, 25, 160, 0.8);
  const GBuffer g = renderer.render(third, {.surface_color = &tex});
  const float margin = 2.0f * static_cast<float>(pixel_size(scene.front));
  int hidden = 0, shown = 0, side = 0, wrong = 0;
  for (int y = 0; y < g.camera.height; ++y) {
    for (int x = 0; x < g.camera.width; ++x) {
      if (g.foreground.at(y, x) == 0.0f) continue;
      const Eigen::Vector3f p(g.position.pixel(y, x));
      const float* c = g.color.pixel(y, x);
      const bool transparent = c[3] == 0.0f;
      const bool red = c[0] == 1.0f && c[1] == 0.0f && c[2] == 0.0f && c[3] == 1.0f;
      if (std::abs(p.z() + 0.5f) < 1e-4f && std::abs(p.x()) < 0.5f - margin &&
          std::abs(p.y()) < 0.5f - margin) {  // the large cube's front face
        if (scene.in_shadow(p, margin)) {
          ++hidden;
          wrong += transparent ? 0 : 1;
        } else if (scene.out_of_shadow(p, margin)) {
          ++shown;
          wrong += red ? 0 : 1;
        }
      } else if (std::abs(p.x() - 0.5f) < 1e-4f) {  // the large cube's +X side: n · d = 0
        ++side;
        wrong += transparent ? 0 : 1;
      }
    }
  }
  EXPECT_EQ(wrong, 0);
  EXPECT_GT(hidden, 120);  // the test saw both regions (173 hidden pixels)
  EXPECT_GT(shown, 2000);
  EXPECT_GT(side, 500);
}

// ---------------------------------------------------------------------------------------------
// Round trip on the real asset: spot projected from the 12 main views, re-rendered from 8 others.
// ---------------------------------------------------------------------------------------------

// views/presets.hpp main_schedule(), written out: this test binary does not link elevate3d_views.
std::vector<std::pair<double, double>> main_views() {
  std::vector<std::pair<double, double>> v;
  for (const double pitch : {0.0, 45.0, -45.0}) {
    for (const double yaw : {0.0, 90.0, 180.0, 270.0}) v.emplace_back(yaw, pitch);
  }
  return v;
}

struct RoundTrip {
  double psnr = 0.0;
  double unseen = 0.0;  // fraction of foreground pixels the projection left transparent
};

RoundTrip spot_round_trip(int size, bool supersample) {
  Mesh spot = read_mesh(std::filesystem::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
  normalize_mesh(spot);
  const MeshRenderer textured(spot);
  ProjectionTexture tex;
  for (const auto& [yaw, pitch] : main_views()) {
    const Camera cam = fit_camera(spot, yaw, pitch, size, size);
    const GBuffer g = textured.render(cam, {.supersample = supersample});
    tex.add_view({cam, g.color, g.depth, true});
  }
  Mesh bare = spot;
  bare.uvs.clear();
  bare.uv_faces.clear();
  const MeshRenderer projected(bare);
  double se = 0.0;
  std::size_t samples = 0, unseen = 0, fg = 0;
  for (int k = 0; k < 8; ++k) {
    const Camera cam = fit_camera(spot, 22.5 + 45.0 * k, 20.0, size, size);
    const GBuffer ref = textured.render(cam, {.supersample = supersample});
    const GBuffer got = projected.render(cam, {.supersample = supersample, .surface_color = &tex});
    for (int y = 0; y < size; ++y) {
      for (int x = 0; x < size; ++x) {
        if (ref.foreground.at(y, x) == 0.0f) continue;
        ++fg;
        unseen += got.color.at(y, x, 3) == 0.0f ? 1 : 0;
        for (int c = 0; c < 3; ++c) {
          const double d = static_cast<double>(got.color.at(y, x, c)) - ref.color.at(y, x, c);
          se += d * d;
          ++samples;
        }
      }
    }
  }
  return {10.0 * std::log10(static_cast<double>(samples) / se),
          static_cast<double>(unseen) / static_cast<double>(fg)};
}

TEST(ProjectionRoundTrip, SpotFromTheMainViewsMatchesTheTexturedRenders) {
  const RoundTrip r = spot_round_trip(256, false);
  std::printf("spot round trip 256^2: PSNR %.2f dB on the foreground, %.3f%% unseen\n", r.psnr,
              100.0 * r.unseen);
  // Measured 32.39 dB and 0.04 % unseen (ears and belly folds no main view sees at > 0.3). The
  // loss is resampling: texture → view image → bilinear re-projection, blended across views.
  EXPECT_GT(r.psnr, 31.5);
  EXPECT_LT(r.unseen, 0.005);
}

// ---------------------------------------------------------------------------------------------
// Many points, threads, bad input.
// ---------------------------------------------------------------------------------------------

TEST(Projection, ColorsMatchesColorAtPointByPointOnAnyThreadCount) {
  const Mesh sphere = make_icosphere(4, 0.5f);
  const MeshRenderer renderer(sphere);
  ProjectionTexture all;
  ProjectionTexture one({.threads = 1});
  int k = 0;
  for (const auto& [yaw, pitch] : main_views()) {
    const Camera cam = fit_camera(sphere, yaw, pitch, 64, 64);
    const Eigen::Vector3f rgb(static_cast<float>(k % 3) / 2.0f, static_cast<float>(k % 4) / 3.0f,
                              static_cast<float>(k) / 11.0f);
    all.add_view(view_of(renderer, cam, rgb, k % 2 == 0));
    one.add_view(view_of(renderer, cam, rgb, k % 2 == 0));
    ++k;
  }
  std::mt19937 rng(3);
  std::normal_distribution<float> g;
  std::vector<Eigen::Vector3f> points(5000), normals(5000);
  for (std::size_t i = 0; i < points.size(); ++i) {
    normals[i] = Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized();
    points[i] = 0.5f * normals[i];
  }
  points[17] = Eigen::Vector3f(kNaN, 0.0f, 0.0f);
  normals[18] = Eigen::Vector3f::Zero();
  std::vector<Eigen::Vector4f> a(points.size()), b(points.size());
  all.colors(points, normals, a);
  one.colors(points, normals, b);
  int coloured = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    ASSERT_EQ(a[i], b[i]) << i;
    ASSERT_EQ(a[i], all.color_at(points[i], normals[i])) << i;
    coloured += a[i][3] == 1.0f ? 1 : 0;
  }
  EXPECT_EQ(a[17], kTransparent);
  EXPECT_EQ(a[18], kTransparent);
  // The main views see all of a sphere but thin bands near the poles (seen at ≤ 45° elevation).
  EXPECT_GT(coloured, 4900);
  std::vector<Eigen::Vector4f> short_out(3);
  EXPECT_THROW(all.colors(points, normals, short_out), InputError);
}

TEST(Projection, NaNPointsAndNormalsAreTransparent) {
  const Mesh quad = make_quad(0.5f);
  const MeshRenderer renderer(quad);
  ProjectionTexture tex;
  tex.add_view(view_of(renderer, make_camera(kFaceOn, 0, 32, 0.6), kRed, true));
  const Eigen::Vector3f n(0.0f, 0.0f, 1.0f);
  EXPECT_EQ(tex.color_at({kNaN, 0.0f, 0.0f}, n), kTransparent);
  EXPECT_EQ(tex.color_at({0.0f, 0.0f, kNaN}, n), kTransparent);
  EXPECT_EQ(tex.color_at({0.0f, 0.0f, 0.0f}, {kNaN, 0.0f, 1.0f}), kTransparent);
  EXPECT_EQ(tex.color_at({0.0f, 0.0f, 0.0f}, Eigen::Vector3f::Zero()), kTransparent);
  const float inf = std::numeric_limits<float>::infinity();
  EXPECT_EQ(tex.color_at({inf, 0.0f, 0.0f}, n), kTransparent);
  EXPECT_EQ(tex.color_at({1e30f, 0.0f, 0.0f}, n), kTransparent);
  EXPECT_EQ(tex.color_at({0.0f, 0.0f, 0.0f}, {0.0f, 0.0f, inf}), kTransparent);
}

TEST(Projection, RejectsMismatchedViews) {
  const Camera cam = make_camera(0, 0, 16, 0.5);
  const Image rgba(16, 16, 4, 1.0f);
  const Image depth(16, 16, 1, 1.0f);
  ProjectionTexture tex;
  EXPECT_THROW(tex.add_view({cam, Image(16, 15, 4), depth, true}), InputError);
  EXPECT_THROW(tex.add_view({cam, Image(16, 16, 3), depth, true}), InputError);
  EXPECT_THROW(tex.add_view({cam, Image(), depth, true}), InputError);
  EXPECT_THROW(tex.add_view({cam, rgba, Image(8, 8, 1), true}), InputError);
  EXPECT_THROW(tex.add_view({cam, rgba, Image(16, 16, 3), true}), InputError);
  Image nan_image = rgba;
  nan_image.at(3, 4, 1) = kNaN;
  EXPECT_THROW(tex.add_view({cam, nan_image, depth, true}), InputError);
  Image nan_depth = depth;
  nan_depth.at(5, 5) = kNaN;
  EXPECT_THROW(tex.add_view({cam, rgba, nan_depth, true}), InputError);
  Camera bad = cam;
  bad.half_extent = 0.0;
  EXPECT_THROW(tex.add_view({bad, rgba, depth, true}), InputError);
  bad = cam;
  bad.yaw_deg = std::nan("");
  EXPECT_THROW(tex.add_view({bad, rgba, depth, true}), InputError);
  EXPECT_TRUE(tex.views().empty());

  Image background_depth = depth;
  background_depth.at(0, 0) = std::numeric_limits<float>::infinity();  // +inf is the background
  EXPECT_EQ(tex.add_view({cam, rgba, background_depth, false}), 0);
  EXPECT_THROW(tex.set_image(0, Image(16, 16, 3), true), InputError);
  EXPECT_THROW(tex.set_image(1, rgba, true), InputError);
  EXPECT_THROW(tex.set_image(-1, rgba, true), InputError);
  EXPECT_THROW(tex.set_depth(0, Image(16, 17, 1)), InputError);
  EXPECT_THROW(tex.set_depth(2, depth), InputError);
  EXPECT_FALSE(tex.views()[0].refined);  // failed calls change nothing
  EXPECT_EQ(tex.views()[0].depth, background_depth);
  tex.set_depth(0, depth);
  EXPECT_EQ(tex.views()[0].depth, depth);

  EXPECT_THROW(ProjectionTexture({.cos_low = 0.9, .cos_high = 0.5}), InputError);
  EXPECT_THROW(ProjectionTexture({.unrefined_weight = -1.0}), InputError);
  EXPECT_THROW(ProjectionTexture({.depth_tolerance_pixels = std::nan("")}), InputError);
  EXPECT_THROW(ProjectionTexture({.threads = -2}), InputError);
}

TEST(Projection, SetDepthMovesTheOcclusionTest) {
  // The same view with the depth map of a plane 0.3 nearer (an occluder): nothing visible.
  const Mesh quad = make_quad(0.5f);
  const MeshRenderer renderer(quad);
  const Camera cam = make_camera(kFaceOn, 0, 32, 0.6);
  ProjectionTexture tex;
  const ProjectionView v = view_of(renderer, cam, kRed, true);
  tex.add_view(v);
  const Eigen::Vector3f p(0.1f, 0.1f, 0.0f);
  const Eigen::Vector3f n(0.0f, 0.0f, 1.0f);
  EXPECT_EQ(tex.color_at(p, n)[3], 1.0f);
  Image nearer = v.depth;
  for (float& d : nearer.data()) d -= 0.3f;
  tex.set_depth(0, nearer);
  EXPECT_EQ(tex.color_at(p, n), kTransparent);
  tex.set_depth(0, v.depth);
  EXPECT_EQ(tex.color_at(p, n)[3], 1.0f);
}

// ---------------------------------------------------------------------------------------------
// The residual blend: views change the mesh's own colour by (image − base).
// ---------------------------------------------------------------------------------------------

// spot with its texture, and a projection of its 12 main views whose bases are their supersampled
// renders and whose images are what a model sees and returns, the render over white, with the
// straight colour `change` brighter on every channel of the covered pixels (0: a model that says
// "no change").
// `render` over white as the loop's models see it, cut out with its coverage α, with the straight
// colour `change` brighter: α·change brighter where α > 0.
Image model_output(const Image& render, float change) {
  Image out = render;
  const Image composite = over_white(render);
  for (std::size_t p = 0; p < out.pixel_count(); ++p) {
    const float alpha = render.data()[4 * p + 3];
    for (std::size_t c = 0; c < 3; ++c) {
      out.data()[4 * p + c] = composite.data()[3 * p + c] + (alpha > 0.0f ? alpha * change : 0.0f);
    }
  }
  return out;
}

struct ResidualFixture {
  Mesh spot;
  ProjectionTexture tex;
  explicit ResidualFixture(float change, int size = 128) {
    spot = read_mesh(std::filesystem::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
    normalize_mesh(spot);
    const MeshRenderer textured(spot);
    for (const auto& [yaw, pitch] : main_views()) {
      const Camera cam = fit_camera(spot, yaw, pitch, size, size);
      const GBuffer g = textured.render(cam, {.supersample = true});
      tex.add_view({cam, model_output(g.color, change), g.depth, true}, g.color);
    }
  }
};

TEST(ResidualProjection, NoChangeRendersAndBakesTheOwnColourBitForBit) {
  ResidualFixture f(0.0f);
  const ResidualProjection residual(f.tex);
  EXPECT_TRUE(residual.residual());
  const MeshRenderer renderer(f.spot);
  for (const double yaw : {22.5, 200.0}) {
    const Camera cam = fit_camera(f.spot, yaw, 20.0, 96, 96);
    const GBuffer plain = renderer.render(cam, {.supersample = true});
    const GBuffer over = renderer.render(
        cam, {.supersample = true, .surface_color = &residual, .surface_color_over_texture = true});
    EXPECT_TRUE(std::ranges::equal(plain.color.data(), over.color.data())) << "yaw " << yaw;
  }
  // The bake into spot's own UVs returns its texture's colour channels unchanged.
  const Mesh baked = bake_into_input_uvs(f.spot, residual, {.padding_passes = 4});
  const Image& before = *f.spot.materials.at(0).base_color_texture;
  const Image& after = *baked.materials.at(0).base_color_texture;
  ASSERT_EQ(after.height(), before.height());
  ASSERT_EQ(after.width(), before.width());
  std::int64_t differ = 0;
  for (int y = 0; y < before.height(); ++y) {
    for (int x = 0; x < before.width(); ++x) {
      for (int c = 0; c < 3; ++c) {
        differ += after.at(y, x, c) != before.at(y, x, std::min(c, before.channels() - 1)) ? 1 : 0;
      }
    }
  }
  EXPECT_EQ(differ, 0);
  // The absolute blend of the same views resamples the texture: not the same bytes.
  const Mesh absolute = bake_into_input_uvs(f.spot, f.tex, {.padding_passes = 4});
  EXPECT_FALSE(
      std::ranges::equal(absolute.materials.at(0).base_color_texture->data(), after.data()));
}

TEST(ResidualProjection, AChangeIsAddedToTheOwnColour) {
  constexpr float kChange = 0.1f;
  ResidualFixture f(kChange);
  const ResidualProjection residual(f.tex);
  // image − base is the change at every covered pixel, and the blend of a constant is that
  // constant: a render shows own + change wherever a view sees the surface.
  const MeshRenderer renderer(f.spot);
  const Camera cam = fit_camera(f.spot, 22.5, 20.0, 96, 96);
  const GBuffer plain = renderer.render(cam);
  const GBuffer over =
      renderer.render(cam, {.surface_color = &residual, .surface_color_over_texture = true});
  std::int64_t fg = 0, changed = 0, kept = 0;
  for (int y = 0; y < 96; ++y) {
    for (int x = 0; x < 96; ++x) {
      if (plain.foreground.at(y, x) == 0.0f) continue;
      ++fg;
      bool is_changed = true, is_kept = true;
      for (int c = 0; c < 3; ++c) {
        const float own = plain.color.at(y, x, c);
        const float got = over.color.at(y, x, c);
        is_changed = is_changed && std::abs(got - std::min(own + kChange, 1.0f)) <= 2e-5f;
        is_kept = is_kept && got == own;
      }
      changed += is_changed ? 1 : 0;
      kept += is_kept && !is_changed ? 1 : 0;
    }
  }
  // Every foreground pixel either shows own + change (a main view sees it at a cosine above 0.3)
  // or its own colour exactly (none does: folds of the ears and belly).
  EXPECT_EQ(changed + kept, fg);
  EXPECT_GE(static_cast<double>(changed), 0.97 * static_cast<double>(fg));
  // Baked: the texels the views see gain the change.
  const Mesh baked = bake_into_input_uvs(f.spot, residual, {.padding_passes = 0});
  const Image& before = *f.spot.materials.at(0).base_color_texture;
  const Image& after = *baked.materials.at(0).base_color_texture;
  std::int64_t texels = 0, gained = 0;
  for (int y = 0; y < before.height(); y += 3) {
    for (int x = 0; x < before.width(); x += 3) {
      const float was = before.at(y, x, 0);
      const float now = after.at(y, x, 0);
      if (now == was) continue;  // not seen, or not covered by a chart
      ++texels;
      gained += std::abs(now - std::min(was + kChange, 1.0f)) <= 2e-5f ? 1 : 0;
    }
  }
  EXPECT_GT(texels, 1000);
  EXPECT_EQ(gained, texels);
}

TEST(ResidualProjection, PartlyCoveredPixelsChangeTheirStraightColour) {
  // A face-on quad, 2×2 supersampled: its edge pixels are partly covered, and the model's output
  // there is the composite over white. The output shows a colour 0.2 brighter everywhere; Δ takes
  // the composite apart, so a point at the edge gets 0.2 too, not a blend with the background.
  const Mesh quad = make_quad(0.5f);
  const MeshRenderer renderer(quad);
  const Camera cam = make_camera(kFaceOn, 0, 64, 0.6);
  const GBuffer g = renderer.render(cam, {.supersample = true});
  Image base = flat_image(g, {0.5f, 0.5f, 0.5f});
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) base.at(y, x, 3) = g.color.at(y, x, 3);
  }
  const Image image = model_output(base, 0.2f);
  int partly = 0;
  for (int x = 0; x < 64; ++x) partly += base.at(32, x, 3) > 0.0f && base.at(32, x, 3) < 1.0f;
  ASSERT_GT(partly, 0);
  ProjectionTexture tex;
  tex.add_view({cam, image, g.depth, true}, base);
  const Eigen::Vector3f n(0.0f, 0.0f, 1.0f);
  const std::vector<Eigen::Vector4f> want = {{0.2f, 0.2f, 0.2f, 1.0f}};
  for (const Eigen::Vector3f& p :
       {Eigen::Vector3f(0.0f, 0.0f, 0.0f), Eigen::Vector3f(0.495f, 0.1f, 0.0f),
        Eigen::Vector3f(-0.3f, -0.495f, 0.0f)}) {
    std::vector<Eigen::Vector4f> out(1);
    tex.colors(std::span(&p, 1), std::span(&n, 1), out, ProjectionTexture::Blend::kResidual);
    expect_rgba(out[0], want[0], 1e-5f);
  }
  // Without a base the view changes nothing (it has no null to measure a change against).
  EXPECT_TRUE(tex.has_base(0));
  tex.set_base(0, Image());
  EXPECT_FALSE(tex.has_base(0));
  std::vector<Eigen::Vector4f> out(1);
  const Eigen::Vector3f p(0.0f, 0.0f, 0.0f);
  tex.colors(std::span(&p, 1), std::span(&n, 1), out, ProjectionTexture::Blend::kResidual);
  EXPECT_EQ(out[0], kTransparent);
  // A base of the wrong size is refused.
  EXPECT_THROW(tex.set_base(0, Image(32, 32, 4)), InputError);
}

}  // namespace
}  // namespace e3d
