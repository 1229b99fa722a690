#include "geometry/bini.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "core/camera.hpp"
#include "core/error.hpp"
#include "core/primitives.hpp"
#include "render/gbuffer.hpp"

namespace e3d {
namespace {

constexpr double kPi = std::numbers::pi;

Camera make_camera(int size, double half_extent = 0.5) {
  Camera c;
  c.width = size;
  c.height = size;
  c.half_extent = half_extent;
  return c;
}

// Meshes are written in view coordinates (x right, y up, z toward the camera, depth = −z) and
// placed in the world with the camera, so that the expected depth is easy to state.
struct ViewMeshBuilder {
  const Camera& camera;
  Mesh mesh;
  int vertex(double x, double y, double depth) {
    const Eigen::Vector3d w = view_to_world(camera, {x, y, -depth});
    mesh.positions.push_back(w.cast<float>());
    return static_cast<int>(mesh.positions.size()) - 1;
  }
  int normal(const Eigen::Vector3d& view_normal) {
    const Eigen::Vector3d w = view_rotation(camera).transpose() * view_normal.normalized();
    mesh.normals.push_back(w.cast<float>());
    return static_cast<int>(mesh.normals.size()) - 1;
  }
};

// A planar quad over [x0, x1] × [y0, y1] (view), depth = d0 + a·x + b·y.
void add_plane(ViewMeshBuilder& m, double x0, double x1, double y0, double y1, double d0, double a,
               double b) {
  const auto depth = [&](double x, double y) { return d0 + a * x + b * y; };
  const int v0 = m.vertex(x0, y0, depth(x0, y0));
  const int v1 = m.vertex(x1, y0, depth(x1, y0));
  const int v2 = m.vertex(x1, y1, depth(x1, y1));
  const int v3 = m.vertex(x0, y1, depth(x0, y1));
  m.mesh.faces.emplace_back(v0, v1, v2);
  m.mesh.faces.emplace_back(v0, v2, v3);
}

// Pixels of `mask` at least `margin` pixels (Chebyshev) away from any pixel outside it.
std::vector<std::uint8_t> erode(const std::vector<std::uint8_t>& mask, int h, int w, int margin) {
  std::vector<std::uint8_t> out(mask.size(), 0);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      bool ok = true;
      for (int dy = -margin; dy <= margin && ok; ++dy) {
        for (int dx = -margin; dx <= margin && ok; ++dx) {
          const int yy = y + dy;
          const int xx = x + dx;
          ok = yy >= 0 && yy < h && xx >= 0 && xx < w &&
               mask[static_cast<std::size_t>(yy * w + xx)] != 0;
        }
      }
      out[static_cast<std::size_t>(y * w + x)] = ok ? 1 : 0;
    }
  }
  return out;
}

std::vector<std::uint8_t> to_mask(const Image& image) {
  std::vector<std::uint8_t> m(image.pixel_count());
  for (std::size_t i = 0; i < m.size(); ++i) m[i] = image.data()[i] > 0.5f ? 1 : 0;
  return m;
}

Image from_mask(const std::vector<std::uint8_t>& m, int h, int w) {
  Image out(h, w, 1, 0.0f);
  for (std::size_t i = 0; i < m.size(); ++i) out.data()[i] = m[i] ? 1.0f : 0.0f;
  return out;
}

struct Comparison {
  double max_error = 0.0;  // world units, after removing the mean difference
  double extent = 0.0;     // depth range of the expected depth over the region
  int pixels = 0;
};

// Compares `got` with `expected` over `region`, up to a constant unless `absolute`.
Comparison compare(const Image& got, const Image& expected, const std::vector<std::uint8_t>& region,
                   bool absolute = false) {
  double offset = 0.0;
  int count = 0;
  double lo = std::numeric_limits<double>::infinity();
  double hi = -lo;
  for (std::size_t i = 0; i < region.size(); ++i) {
    if (!region[i]) continue;
    offset += double(got.data()[i]) - double(expected.data()[i]);
    ++count;
    lo = std::min(lo, double(expected.data()[i]));
    hi = std::max(hi, double(expected.data()[i]));
  }
  Comparison c;
  c.pixels = count;
  if (count == 0) return c;
  offset = absolute ? 0.0 : offset / count;
  for (std::size_t i = 0; i < region.size(); ++i) {
    if (!region[i]) continue;
    c.max_error = std::max(c.max_error,
                           std::abs(double(got.data()[i]) - double(expected.data()[i]) - offset));
  }
  c.extent = hi - lo;
  return c;
}

BiniInput input_from(const GBuffer& gb) {
  BiniInput in;
  in.normals = gb.normal;
  in.mask = gb.foreground;
  return in;
}

BiniOptions options_for(const Camera& c) {
  BiniOptions o;
  o.pixel_size = pixel_size(c);
  return o;
}

// ---------------------------------------------------------------------------------------------
// Tilted plane: the discrete problem is exact (constant gradient), so BiNI recovers it to the
// CG tolerance. Tilted in x and y by different amounts, so a swapped pairing (n_x with rows) or
// a sign error in either direction shows as an error of the order of the extent.
TEST(Bini, TiltedPlaneRecoversRenderedDepth) {
  const Camera cam = make_camera(64);
  ViewMeshBuilder b{cam, {}};
  add_plane(b, -0.4, 0.4, -0.35, 0.3, 1.5, 0.35, -0.2);
  const GBuffer gb = render_gbuffer(b.mesh, cam);
  for (const bool scaled : {true, false}) {
    SCOPED_TRACE(scaled ? "scaled by n_z" : "unscaled");
    BiniOptions o = options_for(cam);
    o.scale_by_normal_z = scaled;
    const BiniResult r = integrate_bini(input_from(gb), o);
    EXPECT_TRUE(r.converged);
    const auto fg = to_mask(gb.foreground);
    const Comparison c = compare(r.depth, gb.depth, erode(fg, 64, 64, 1));
    std::printf("plane (%s): max error %.3g of extent %.3g (%.3g), %d outer, %lld CG\n",
                scaled ? "scaled" : "unscaled", c.max_error, c.extent, c.max_error / c.extent,
                r.outer_iterations, static_cast<long long>(r.cg_iterations));
    ASSERT_GT(c.pixels, 1000);
    EXPECT_LT(c.max_error, 1e-3 * c.extent);
    // Without a prior, the depth has mean 0 on the (single) foreground component.
    double mean = 0.0;
    int n = 0;
    for (std::size_t i = 0; i < fg.size(); ++i) {
      if (fg[i]) {
        mean += r.depth.data()[i];
        ++n;
      } else {
        EXPECT_TRUE(std::isinf(r.depth.data()[i]));
      }
    }
    EXPECT_NEAR(mean / n, 0.0, 1e-5);
    // A plane is smooth everywhere: the weights stay at 0.5 inside. (On the silhouette a missing
    // difference counts as 0, so the weights there lean toward the present neighbour.)
    const auto inner = erode(fg, 64, 64, 1);
    for (std::size_t i = 0; i < fg.size(); ++i) {
      if (!inner[i]) continue;
      EXPECT_NEAR(r.w_u.data()[i], 0.5f, 0.02f);
      EXPECT_NEAR(r.w_v.data()[i], 0.5f, 0.02f);
    }
  }
}

// The units round trip: the same plane at two resolutions (pixel sizes differ by 2) gives the
// same world-unit depth.
TEST(Bini, PixelSizeRoundTrip) {
  for (const int size : {48, 96}) {
    const Camera cam = make_camera(size);
    ViewMeshBuilder b{cam, {}};
    add_plane(b, -0.4, 0.4, -0.4, 0.4, 1.5, -0.25, 0.4);
    const GBuffer gb = render_gbuffer(b.mesh, cam);
    const BiniResult r = integrate_bini(input_from(gb), options_for(cam));
    const Comparison c = compare(r.depth, gb.depth, to_mask(gb.foreground));
    EXPECT_LT(c.max_error, 1e-3 * c.extent) << "size " << size;
    EXPECT_GT(c.extent, 0.5);
  }
}

// Sphere cap: icosphere r = 0.5 seen from the front, integrated over the cap where n_z ≥ 0.5
// (the silhouette, where slopes go to infinity, is outside the mask).
TEST(Bini, SphereCapRecoversRenderedDepth) {
  const int size = 128;
  const Camera cam = make_camera(size, 0.55);
  const GBuffer gb = render_gbuffer(make_icosphere(6, 0.5f), cam);
  auto mask = to_mask(gb.foreground);
  for (std::size_t i = 0; i < mask.size(); ++i) {
    if (mask[i] && gb.normal.data()[3 * i + 2] < 0.5f) mask[i] = 0;
  }
  BiniInput in = input_from(gb);
  in.mask = from_mask(mask, size, size);
  for (const bool scaled : {true, false}) {
    SCOPED_TRACE(scaled ? "scaled by n_z" : "unscaled");
    BiniOptions o = options_for(cam);
    o.scale_by_normal_z = scaled;
    const BiniResult r = integrate_bini(in, o);
    const Comparison c = compare(r.depth, gb.depth, erode(mask, size, size, 2));
    std::printf("sphere cap (%s): max error %.3g of extent %.3g (%.3g), %d outer, %lld CG\n",
                scaled ? "scaled" : "unscaled", c.max_error, c.extent, c.max_error / c.extent,
                r.outer_iterations, static_cast<long long>(r.cg_iterations));
    EXPECT_TRUE(r.converged);
    EXPECT_LT(c.max_error, 1e-3 * c.extent);
    // The sphere bulges toward the camera: the centre is nearer than the cap's rim.
    const double centre = r.depth.at(size / 2, size / 2);
    EXPECT_LT(centre, r.depth.at(size / 2, size / 2 + 25));
    EXPECT_LT(centre, r.depth.at(size / 2 - 25, size / 2));
  }
}

// Cone, apex toward the camera: depth grows linearly with the distance from the axis. Normals
// are given per face corner (analytic at each corner's angle), so the interpolated normals
// describe the cone. Compared away from the rim and the apex (a kink).
TEST(Bini, ConeRecoversRenderedDepth) {
  const int size = 128;
  const Camera cam = make_camera(size, 0.5);
  const double radius = 0.45;
  const double height = 0.3;
  const double apex_depth = 1.35;
  ViewMeshBuilder b{cam, {}};
  const int apex = b.vertex(0.0, 0.0, apex_depth);
  const int segments = 256;
  const auto cone_normal = [&](double phi) {
    const double s = height / radius;
    return Eigen::Vector3d(s * std::cos(phi), s * std::sin(phi), 1.0);
  };
  std::vector<int> rim, rim_normal;
  for (int k = 0; k < segments; ++k) {
    const double phi = 2.0 * kPi * k / segments;
    rim.push_back(b.vertex(radius * std::cos(phi), radius * std::sin(phi), apex_depth + height));
    rim_normal.push_back(b.normal(cone_normal(phi)));
  }
  for (int k = 0; k < segments; ++k) {
    const int k1 = (k + 1) % segments;
    const int mid = b.normal(cone_normal(2.0 * kPi * (k + 0.5) / segments));
    b.mesh.faces.emplace_back(apex, rim[static_cast<std::size_t>(k)],
                              rim[static_cast<std::size_t>(k1)]);
    b.mesh.normal_faces.emplace_back(mid, rim_normal[static_cast<std::size_t>(k)],
                                     rim_normal[static_cast<std::size_t>(k1)]);
  }
  const GBuffer gb = render_gbuffer(b.mesh, cam);
  const BiniResult r = integrate_bini(input_from(gb), options_for(cam));
  auto region = erode(to_mask(gb.foreground), size, size, 2);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      if (std::hypot(x + 0.5 - size / 2.0, y + 0.5 - size / 2.0) < 4.0) {
        region[static_cast<std::size_t>(y * size + x)] = 0;
      }
    }
  }
  const Comparison c = compare(r.depth, gb.depth, region);
  std::printf("cone: max error %.3g of extent %.3g (%.3g), %d outer, %lld CG\n", c.max_error,
              c.extent, c.max_error / c.extent, r.outer_iterations,
              static_cast<long long>(r.cg_iterations));
  EXPECT_TRUE(r.converged);
  EXPECT_LT(c.max_error, 1e-3 * c.extent);
}

// Step: two planes at different depths meeting at x = 0 (view), tilted along y in opposite
// directions, so that the jump between them varies along the edge (J(y) = 0.5 + y world units)
// and the normals are not integrable across it: BiNI has to find the discontinuity. What the
// normals determine is each side up to a constant and the variation of the jump along the edge;
// the jump's offset is not observable (the solver settles on one whose jump crosses 0 somewhere
// along the edge, and there, over a few rows, the two sides stay coupled).
TEST(Bini, StepIsDetectedAndBothSidesRecovered) {
  const int size = 64;
  const Camera cam = make_camera(size, 0.5);
  ViewMeshBuilder b{cam, {}};
  add_plane(b, -0.45, 0.0, -0.45, 0.45, 1.7, 0.0, 0.5);  // left: deeper, tilted along y
  add_plane(b, 0.0, 0.45, -0.45, 0.45, 1.2, 0.1, -0.5);  // right: nearer, tilted along x and y
  const GBuffer gb = render_gbuffer(b.mesh, cam);
  const BiniResult r = integrate_bini(input_from(gb), options_for(cam));
  EXPECT_TRUE(r.converged);
  // Here the plain reweighting circles (E falls to 2.963, rises to 3.47, falls again, for 150
  // outer iterations, when started as predict_start starts it); the backtracking stops it at the
  // bottom: from E_1 on the energy never rises.
  for (std::size_t t = 2; t < r.energy.size(); ++t) EXPECT_LE(r.energy[t], r.energy[t - 1]) << t;
  std::printf("step: %d halvings\n", r.halvings);
  const auto fg = to_mask(gb.foreground);
  const int edge = size / 2;  // first column of the right plane
  // Across the step the horizontal weight leaves [0.4, 0.6]: the left pixel drops its right
  // difference (w_u → 0), the right pixel its left one (w_u → 1).
  std::vector<int> flagged_row(static_cast<std::size_t>(size), 0);
  int rows = 0;
  int flagged = 0;
  for (int y = 0; y < size; ++y) {
    if (!fg[static_cast<std::size_t>(y * size + edge - 1)]) continue;
    ++rows;
    if (r.w_u.at(y, edge - 1) < 0.4f && r.w_u.at(y, edge) > 0.6f) {
      ++flagged;
      flagged_row[static_cast<std::size_t>(y)] = 1;
    }
  }
  ASSERT_GT(rows, 50);
  EXPECT_GE(flagged, rows * 9 / 10) << flagged << " of " << rows << " rows flagged";
  // Smooth parts: 3 columns away from the edge and 4 rows away from any unflagged edge row.
  std::vector<std::uint8_t> left(fg.size(), 0), right(fg.size(), 0);
  for (int y = 0; y < size; ++y) {
    bool near_coupled = false;
    for (int dy = -4; dy <= 4; ++dy) {
      const int yy = y + dy;
      if (yy >= 0 && yy < size && fg[static_cast<std::size_t>(yy * size + edge - 1)] &&
          !flagged_row[static_cast<std::size_t>(yy)]) {
        near_coupled = true;
      }
    }
    for (int x = 0; x < size; ++x) {
      const auto i = static_cast<std::size_t>(y * size + x);
      if (!fg[i] || near_coupled) continue;
      if (x < edge - 3) left[i] = 1;
      if (x >= edge + 3) right[i] = 1;
    }
  }
  left = erode(left, size, size, 1);
  right = erode(right, size, size, 1);
  const Comparison cl = compare(r.depth, gb.depth, left);
  const Comparison cr = compare(r.depth, gb.depth, right);
  const double extent = std::min(cl.extent, cr.extent);  // each side's own depth range
  std::printf(
      "step: %d of %d edge rows flagged; max error left %.3g right %.3g of extent %.3g "
      "(%.3g), %d outer, %lld CG\n",
      flagged, rows, cl.max_error, cr.max_error, extent,
      std::max(cl.max_error, cr.max_error) / extent, r.outer_iterations,
      static_cast<long long>(r.cg_iterations));
  ASSERT_GT(cl.pixels, 500);
  ASSERT_GT(cr.pixels, 500);
  // Not the 1e−3 of the smooth fixtures: the coupled stretch bends each plane slightly, and the
  // halves above and below it come out shifted against each other (measured at 64²: 4.8e−3 of
  // each side's range, 2.0e−3 world units = 0.13 px; 3.3e−3 with scale_by_normal_z off).
  EXPECT_LT(cl.max_error, 1e-2 * extent);
  EXPECT_LT(cr.max_error, 1e-2 * extent);
  // The jump's variation along the edge is recovered on the flagged rows (measured: within 2.3%
  // of its true variation, 0.9 world units over the edge).
  std::vector<double> offsets;
  for (int y = 0; y < size; ++y) {
    if (!flagged_row[static_cast<std::size_t>(y)]) continue;
    const double got = double(r.depth.at(y, edge - 2)) - r.depth.at(y, edge + 1);
    const double want = double(gb.depth.at(y, edge - 2)) - gb.depth.at(y, edge + 1);
    offsets.push_back(got - want);
  }
  const auto [lo, hi] = std::minmax_element(offsets.begin(), offsets.end());
  std::printf("step: jump variation error %.3g\n", *hi - *lo);
  EXPECT_LT(*hi - *lo, 0.05 * 0.9);
  // Away from the step the weights stay near 0.5.
  EXPECT_NEAR(r.w_u.at(size / 2, size / 4), 0.5f, 0.05f);
  EXPECT_NEAR(r.w_v.at(size / 2, 3 * size / 4), 0.5f, 0.05f);
}

// Sphere data shared by the prior tests.
struct SphereFixture {
  int size = 96;
  Camera cam = make_camera(96, 0.55);
  GBuffer gb = render_gbuffer(make_icosphere(5, 0.5f), cam);
  std::vector<std::uint8_t> cap;  // n_z ≥ 0.3
  SphereFixture() {
    cap = to_mask(gb.foreground);
    for (std::size_t i = 0; i < cap.size(); ++i) {
      if (cap[i] && gb.normal.data()[3 * i + 2] < 0.3f) cap[i] = 0;
    }
  }
  // The cap's normals and mask, with the rendered depth as the prior when asked.
  [[nodiscard]] BiniInput cap_input(bool prior) const {
    BiniInput in = input_from(gb);
    in.mask = from_mask(cap, size, size);
    if (prior) in.prior_depth = gb.depth;
    return in;
  }
};

// With λ1 large the result is the prior, whatever the normals say (here: those of a plane).
TEST(Bini, LargeLambdaFollowsPrior) {
  SphereFixture s;
  BiniInput in;
  in.normals = Image(s.size, s.size, 3, 0.0f);
  for (std::size_t i = 0; i < s.cap.size(); ++i) {
    const Eigen::Vector3d n = Eigen::Vector3d(0.3, -0.2, 1.0).normalized();
    for (int c = 0; c < 3; ++c)
      in.normals.data()[3 * i + static_cast<std::size_t>(c)] = float(n[c]);
  }
  in.mask = from_mask(s.cap, s.size, s.size);
  in.prior_depth = s.gb.depth;
  BiniOptions o = options_for(s.cam);
  o.lambda1 = 1e4;
  const BiniResult r = integrate_bini(in, o);
  const Comparison c = compare(r.depth, s.gb.depth, s.cap, /*absolute=*/true);
  std::printf("prior λ1=1e4: max |z − d| %.3g of extent %.3g\n", c.max_error, c.extent);
  EXPECT_LT(c.max_error, 1e-3 * c.extent);
  // And it gets there by growing λ: at λ1 = 1 the plane's normals still pull it away.
  o.lambda1 = 1.0;
  const Comparison c1 = compare(integrate_bini(in, o).depth, s.gb.depth, s.cap, true);
  std::printf("prior λ1=1: max |z − d| %.3g\n", c1.max_error);
  EXPECT_GT(c1.max_error, 10.0 * c.max_error);
  EXPECT_GT(c1.max_error, 1e-3 * c.extent);
}

// Normals all facing the camera (wrong everywhere but at the cap's centre) over the sphere cap,
// with the sphere's rendered depth as the prior.
BiniInput wrong_normals_with_sphere_prior(const SphereFixture& s) {
  BiniInput in;
  in.normals = Image(s.size, s.size, 3, 0.0f);
  for (std::size_t i = 0; i < s.cap.size(); ++i) in.normals.data()[3 * i + 2] = 1.0f;
  in.mask = from_mask(s.cap, s.size, s.size);
  in.prior_depth = s.gb.depth;
  return in;
}

// Robustness (paper A.6): normals that carry no shape (all facing the camera) with the prior of
// a sphere at the default λ1 = 0.008 give a surface that stays near the sphere (flattened, not
// flat). The solution is the prior screened-Poisson-smoothed over ~1/√λ1 ≈ 11 px, so the bound is
// in pixels, not a fraction: at 96² (cap radius ≈ 42 px) max error < 0.5 (measured 0.43) and
// mean error < 0.2 (measured 0.135) of the cap's depth range; without the prior the same normals
// give a flat disc, off by the whole range.
TEST(Bini, WrongNormalsStayNearSpherePrior) {
  SphereFixture s;
  BiniInput in = wrong_normals_with_sphere_prior(s);
  const BiniResult r = integrate_bini(in, options_for(s.cam));
  const Comparison c = compare(r.depth, s.gb.depth, s.cap, /*absolute=*/true);
  double mean_error = 0.0;
  int count = 0;
  for (std::size_t i = 0; i < s.cap.size(); ++i) {
    if (!s.cap[i]) continue;
    mean_error += std::abs(double(r.depth.data()[i]) - s.gb.depth.data()[i]);
    ++count;
  }
  mean_error /= count;
  std::printf(
      "wrong normals + sphere prior: max |z − d| %.3g, mean %.3g of extent %.3g (%.3g, %.3g)\n",
      c.max_error, mean_error, c.extent, c.max_error / c.extent, mean_error / c.extent);
  EXPECT_LT(c.max_error, 0.5 * c.extent);
  EXPECT_LT(mean_error, 0.2 * c.extent);
  // The prior is what keeps it there: the same normals without it integrate to a flat disc.
  BiniInput flat = in;
  flat.prior_depth = Image();
  const BiniResult f = integrate_bini(flat, options_for(s.cam));
  EXPECT_GT(compare(f.depth, s.gb.depth, s.cap).max_error, 0.4 * c.extent);
}

// The kept mask adds λ2 on its pixels: there the result is pulled closer to the prior.
TEST(Bini, KeptMaskPullsTowardPrior) {
  SphereFixture s;
  BiniInput in = wrong_normals_with_sphere_prior(s);
  const BiniResult without = integrate_bini(in, options_for(s.cam));
  in.kept_mask = in.mask;
  const BiniResult with = integrate_bini(in, options_for(s.cam));
  EXPECT_LT(compare(with.depth, s.gb.depth, s.cap, true).max_error,
            0.5 * compare(without.depth, s.gb.depth, s.cap, true).max_error);
}

// ---------------------------------------------------------------------------------------------
// Bad and edge-case inputs.

BiniInput flat_input(int h, int w) {
  BiniInput in;
  in.normals = Image(h, w, 3, 0.0f);
  for (std::size_t i = 0; i < in.normals.pixel_count(); ++i) in.normals.data()[3 * i + 2] = 1.0f;
  in.mask = Image(h, w, 1, 1.0f);
  return in;
}

TEST(Bini, RejectsNonFiniteAndZeroNormals) {
  BiniInput in = flat_input(8, 8);
  in.normals.at(3, 4, 0) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW((void)integrate_bini(in), InputError);
  in = flat_input(8, 8);
  for (int c = 0; c < 3; ++c) in.normals.at(2, 2, c) = 0.0f;
  EXPECT_THROW((void)integrate_bini(in), InputError);
  // Bad normals on the background are ignored.
  in.mask.at(2, 2) = 0.0f;
  EXPECT_NO_THROW((void)integrate_bini(in));
}

TEST(Bini, RejectsBadShapesAndOptions) {
  BiniInput in = flat_input(8, 8);
  in.mask = Image(8, 8, 1, 0.0f);
  EXPECT_THROW((void)integrate_bini(in), InputError);  // all background
  in = flat_input(8, 8);
  in.prior_depth = Image(8, 9, 1, 1.0f);
  EXPECT_THROW((void)integrate_bini(in), InputError);  // prior of another size
  in = flat_input(8, 8);
  in.mask = Image(8, 8, 3, 1.0f);
  EXPECT_THROW((void)integrate_bini(in), InputError);
  in = flat_input(8, 8);
  in.kept_mask = Image(8, 8, 1, 1.0f);
  EXPECT_THROW((void)integrate_bini(in), InputError);  // kept mask without prior
  in = flat_input(8, 8);
  BiniOptions o;
  o.pixel_size = 0.0;
  EXPECT_THROW((void)integrate_bini(in, o), InputError);
  o = {};
  o.lambda1 = -1.0;
  EXPECT_THROW((void)integrate_bini(in, o), InputError);
  EXPECT_THROW((void)integrate_bini(BiniInput{}), InputError);
}

TEST(Bini, OnePixelImage) {
  BiniInput in = flat_input(1, 1);
  BiniResult r = integrate_bini(in);
  EXPECT_EQ(r.depth.at(0, 0), 0.0f);  // no prior: mean zero
  in.prior_depth = Image(1, 1, 1, 2.5f);
  r = integrate_bini(in);
  EXPECT_NEAR(r.depth.at(0, 0), 2.5f, 1e-6f);  // with a prior: the prior
}

TEST(Bini, BackFacingNormalsAreClamped) {
  BiniInput in = flat_input(16, 16);
  for (std::size_t i = 0; i < in.normals.pixel_count(); ++i) {
    in.normals.data()[3 * i + 0] = 0.6f;
    in.normals.data()[3 * i + 2] = -0.8f;
  }
  const BiniResult r = integrate_bini(in);
  BiniOptions o;
  // Slope n_x / min_normal_z per pixel along x, no flip.
  EXPECT_NEAR(r.depth.at(5, 8) - r.depth.at(5, 7), 0.6 / o.min_normal_z, 1e-2);
  for (const float v : r.depth.data()) EXPECT_TRUE(std::isfinite(v));
}

// Scaled form without a clamp (min_normal_z = −1, Cao et al.'s code): a back-facing normal asks
// for the slope n_x / n_z as it is, sign included; the literal form refuses a clamp ≤ 0.
TEST(Bini, UnclampedScaledFormKeepsTheSignOfNz) {
  BiniInput in = flat_input(16, 16);
  for (std::size_t i = 0; i < in.normals.pixel_count(); ++i) {
    in.normals.data()[3 * i + 0] = 0.6f;
    in.normals.data()[3 * i + 2] = -0.8f;
  }
  BiniOptions o;
  o.min_normal_z = -1.0;
  const BiniResult r = integrate_bini(in, o);
  EXPECT_NEAR(r.depth.at(5, 8) - r.depth.at(5, 7), 0.6 / -0.8, 1e-3);
  o.scale_by_normal_z = false;
  EXPECT_THROW((void)integrate_bini(in, o), InputError);
  o = {};
  o.min_normal_z = -1.5;
  EXPECT_THROW((void)integrate_bini(in, o), InputError);
}

// normalize_normals off: each pixel's terms weigh |n|², as in Cao et al.'s code. Doubling every
// normal of a non-integrable field then multiplies the energy by about 4 (not exactly: the
// weights' sigmoids see the n_z-scaled differences, 2× larger) and barely moves the depth; with
// normalization nothing changes.
TEST(Bini, UnnormalizedNormalsWeighTheirLengthSquared) {
  BiniInput in = flat_input(24, 24);
  for (int y = 0; y < 24; ++y) {
    for (int x = 0; x < 24; ++x) {
      const Eigen::Vector3d n = Eigen::Vector3d(0.3 * std::sin(y / 3.0), 0.2, 1.0).normalized();
      for (int c = 0; c < 3; ++c) in.normals.at(y, x, c) = static_cast<float>(n[c]);
    }
  }
  BiniInput twice = in;
  for (float& v : twice.normals.data()) v *= 2.0f;
  for (const bool normalize : {true, false}) {
    BiniOptions o;
    o.normalize_normals = normalize;
    const BiniResult a = integrate_bini(in, o);
    const BiniResult b = integrate_bini(twice, o);
    ASSERT_GT(a.energy.back(), 1e-3);
    EXPECT_NEAR(b.energy.back() / a.energy.back(), normalize ? 1.0 : 4.0, normalize ? 1e-6 : 1e-2);
    EXPECT_NEAR(b.depth.at(12, 12) - b.depth.at(12, 0), a.depth.at(12, 12) - a.depth.at(12, 0),
                1e-3);
  }
}

TEST(Bini, NonConvergenceIsASolverError) {
  SphereFixture s;
  BiniInput in = input_from(s.gb);
  in.mask = from_mask(s.cap, s.size, s.size);
  BiniOptions o = options_for(s.cam);
  o.max_outer_iterations = 1;
  try {
    (void)integrate_bini(in, o);
    FAIL() << "expected SolverError";
  } catch (const SolverError& e) {
    EXPECT_NE(std::string(e.what()).find("after 1 outer"), std::string::npos) << e.what();
  }
  o.throw_on_max_iterations = false;
  int calls = 0;
  o.progress = [&](int, double, int) { ++calls; };
  const BiniResult r = integrate_bini(in, o);
  EXPECT_FALSE(r.converged);
  EXPECT_EQ(r.outer_iterations, 1);
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(r.energy.size(), 2u);
}

// Two disconnected blobs without a prior: each gets mean zero.
TEST(Bini, DisconnectedComponentsEachHaveMeanZero) {
  BiniInput in = flat_input(8, 16);
  for (std::size_t i = 0; i < in.normals.pixel_count(); ++i) {
    const Eigen::Vector3d n = Eigen::Vector3d(0.4, 0.1, 1.0).normalized();
    for (int c = 0; c < 3; ++c)
      in.normals.data()[3 * i + static_cast<std::size_t>(c)] = float(n[c]);
  }
  for (int y = 0; y < 8; ++y) in.mask.at(y, 8) = 0.0f;
  const BiniResult r = integrate_bini(in);
  double left = 0.0;
  double right = 0.0;
  for (int y = 0; y < 8; ++y) {
    for (int x = 0; x < 8; ++x) left += r.depth.at(y, x);
    for (int x = 9; x < 16; ++x) right += r.depth.at(y, x);
  }
  EXPECT_NEAR(left, 0.0, 1e-3);
  EXPECT_NEAR(right, 0.0, 1e-3);
  EXPECT_TRUE(std::isinf(r.depth.at(3, 8)));
}

}  // namespace
}  // namespace e3d

namespace e3d {
namespace {

// The three preconditioners solve the same problem: same depth (within 1e−3 of the extent) and
// final energy within 1% on the sphere cap, without and with a prior.
TEST(Bini, PreconditionersAgree) {
  SphereFixture s;
  for (const bool prior : {false, true}) {
    SCOPED_TRACE(prior ? "prior" : "no prior");
    const BiniInput in = s.cap_input(prior);
    std::vector<BiniResult> results;
    for (const auto pc : {BiniPreconditioner::kJacobi, BiniPreconditioner::kIncompleteCholesky,
                          BiniPreconditioner::kMultigrid}) {
      BiniOptions o = options_for(s.cam);
      o.preconditioner = pc;
      results.push_back(integrate_bini(in, o));
      EXPECT_TRUE(results.back().converged);
    }
    for (std::size_t k = 1; k < results.size(); ++k) {
      const Comparison c = compare(results[k].depth, results[0].depth, s.cap, prior);
      EXPECT_LT(c.max_error, 1e-3 * c.extent) << "preconditioner " << k;
      EXPECT_NEAR(results[k].energy.back(), results[0].energy.back(),
                  0.01 * results[0].energy.back())
          << "preconditioner " << k;
    }
  }
}

// predict_start changes where each CG starts, not what the outer loop converges to: on the sphere
// cap (without and with a prior) both starts give the same depth, an energy within 1%, and the
// predicted one needs no more CG iterations.
TEST(Bini, PredictedStartAgreesWithTheWarmStart) {
  SphereFixture s;
  for (const bool prior : {false, true}) {
    SCOPED_TRACE(prior ? "prior" : "no prior");
    const BiniInput in = s.cap_input(prior);
    BiniOptions o = options_for(s.cam);
    o.predict_start = false;
    const BiniResult plain = integrate_bini(in, o);
    o.predict_start = true;
    const BiniResult predicted = integrate_bini(in, o);
    std::printf("sphere cap (%s): plain %d outer / %lld CG, E %.6g; predicted %d / %lld, E %.6g\n",
                prior ? "prior" : "no prior", plain.outer_iterations,
                static_cast<long long>(plain.cg_iterations), plain.energy.back(),
                predicted.outer_iterations, static_cast<long long>(predicted.cg_iterations),
                predicted.energy.back());
    EXPECT_TRUE(plain.converged);
    EXPECT_TRUE(predicted.converged);
    const Comparison c = compare(predicted.depth, plain.depth, s.cap, prior);
    EXPECT_LT(c.max_error, 1e-3 * c.extent);
    EXPECT_NEAR(predicted.energy.back(), plain.energy.back(), 0.01 * plain.energy.back());
    EXPECT_LE(predicted.cg_iterations, plain.cg_iterations);
  }
}

// Fixed-block reductions: the bytes do not depend on the thread count. The map (200×200 = 40,000
// pixels, 10,000 level-1 cells) is above the sizes from which the fine loops and the multigrid's
// level 1 use threads; wavy normals with a crease so that
// the weights move, with and without a prior.
TEST(Bini, ThreadCountDoesNotChangeBytes) {
  const int size = 200;
  BiniInput in = flat_input(size, size);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const double sx = x < size / 2 ? 0.3 * std::sin(x / 7.0) : -0.5;
      const Eigen::Vector3d n = Eigen::Vector3d(sx, 0.2 * std::cos(y / 11.0), 1.0).normalized();
      for (int c = 0; c < 3; ++c) in.normals.at(y, x, c) = static_cast<float>(n[c]);
    }
  }
  for (const bool prior : {false, true}) {
    if (prior) {
      in.prior_depth = Image(size, size, 1);
      for (int y = 0; y < size; ++y) {
        for (int x = 0; x < size; ++x) in.prior_depth.at(y, x) = static_cast<float>(0.01 * x);
      }
    }
    for (const auto pc : {BiniPreconditioner::kJacobi, BiniPreconditioner::kMultigrid}) {
      SCOPED_TRACE(std::string(prior ? "prior, " : "no prior, ") +
                   (pc == BiniPreconditioner::kJacobi ? "Jacobi" : "multigrid"));
      BiniOptions o;
      o.preconditioner = pc;
      o.throw_on_max_iterations = false;
      o.max_outer_iterations = 20;
      o.threads = 1;
      const BiniResult one = integrate_bini(in, o);
      o.threads = 2;
      const BiniResult two = integrate_bini(in, o);
      EXPECT_GT(one.cg_iterations, 0);
      EXPECT_EQ(one.cg_iterations, two.cg_iterations);
      EXPECT_EQ(one.energy, two.energy);
      const auto same_bytes = [](const Image& a, const Image& b) {
        return a.data().size() == b.data().size() &&
               std::memcmp(a.data().data(), b.data().data(), a.data().size() * sizeof(float)) == 0;
      };
      EXPECT_TRUE(same_bytes(one.depth, two.depth));
      EXPECT_TRUE(same_bytes(one.w_u, two.w_u));
      EXPECT_TRUE(same_bytes(one.w_v, two.w_v));
    }
  }
}

}  // namespace
}  // namespace e3d
