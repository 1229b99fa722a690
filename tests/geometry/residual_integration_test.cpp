#include "geometry/residual_integration.hpp"
#include "geometry/change_region.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <cstring>
#include <numbers>

#include "../camera_fixture.hpp"
#include "core/error.hpp"
#include "view_fixture.hpp"

namespace e3d {
namespace {

using testing_fixture::make_camera;

// g of an analytic Δz(x, y) (pixel units) by exact edge differences, so that the discrete
// problem has Δz as its exact solution where Δz vanishes on and outside the region's border.
ResidualGradients gradients_of(int h, int w, const std::function<double(double, double)>& f) {
  ResidualGradients g{Image(h, w, 1, 0.0f), Image(h, w, 1, 0.0f)};
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      // Central differences at the pixel centre: ½(g_i + g_j) is then the centred estimate of
      // the edge difference, second-order accurate.
      g.u.at(y, x) = static_cast<float>(0.5 * (f(x + 1.5, y + 0.5) - f(x - 0.5, y + 0.5)));
      g.v.at(y, x) = static_cast<float>(0.5 * (f(x + 0.5, y + 1.5) - f(x + 0.5, y - 0.5)));
    }
  }
  return g;
}

Image disc(int h, int w, double cx, double cy, double radius) {
  Image m(h, w, 1, 0.0f);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (std::hypot(x + 0.5 - cx, y + 0.5 - cy) < radius) m.at(y, x) = 1.0f;
    }
  }
  return m;
}

// A smooth bump that vanishes well inside a disc region comes back to second order in the pixel
// step; a sign error or a swapped u/v pairing gives errors of the bump's size (it is asymmetric).
TEST(ResidualIntegration, RecoversAnalyticBump) {
  const int n = 96;
  const auto f = [](double x, double y) {
    return 6.0 * std::exp(-((x - 40) * (x - 40) / 98.0 + (y - 52) * (y - 52) / 50.0));
  };
  const Image region = disc(n, n, 48, 48, 44);
  ResidualGradients g = gradients_of(n, n, f);
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      if (region.at(y, x) == 0.0f) g.u.at(y, x) = g.v.at(y, x) = 0.0f;
    }
  }
  const ResidualSolveResult r = integrate_residual(g, region);
  EXPECT_GT(r.cg_iterations, 0);
  EXPECT_LT(r.cg_iterations, 60) << "the multigrid preconditioner should need few iterations";
  EXPECT_LE(r.relative_residual, 1e-4);
  double worst = 0.0;
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      if (region.at(y, x) == 0.0f) {
        EXPECT_EQ(r.delta.at(y, x), 0.0f);
        continue;
      }
      worst = std::max(worst, std::abs(r.delta.at(y, x) - f(x + 0.5, y + 0.5)));
    }
  }
  EXPECT_LT(worst, 0.1) << "of a 6-pixel bump";
  // λ pulls toward 0: the peak is lower.
  ResidualSolveOptions damped;
  damped.lambda = 0.05;
  const ResidualSolveResult d = integrate_residual(g, region, damped);
  EXPECT_LT(d.delta.at(52, 40), 0.9f * r.delta.at(52, 40));
  EXPECT_GT(d.delta.at(52, 40), 0.0f);
}

// A change that does not vanish at the region's border: Δz = 0.05 (x − 70.5) + 0.03 (y − 30.5) +
// the bump above. The fixed boundary cannot give it (it forces 0 around R); the free boundary with
// one anchor at the pixel where Δz is 0 (x 70, y 30: the bump is below 1e-8 there) gives it back,
// to second order. Without λ a free boundary is refused.
TEST(ResidualIntegration, FreeBoundaryWithAnAnchorRecoversAChangeThatIsNotZeroAtTheBorder) {
  const int n = 96;
  const auto f = [](double x, double y) {
    return 0.05 * (x - 70.5) + 0.03 * (y - 30.5) +
           6.0 * std::exp(-((x - 40) * (x - 40) / 98.0 + (y - 52) * (y - 52) / 50.0));
  };
  const Image region = disc(n, n, 48, 48, 44);
  ResidualGradients g = gradients_of(n, n, f);
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      if (region.at(y, x) == 0.0f) g.u.at(y, x) = g.v.at(y, x) = 0.0f;
    }
  }
  Image anchors(n, n, 1, 0.0f);
  anchors.at(30, 70) = 1000.0f;
  ResidualSolveOptions free;
  free.free_boundary = true;
  free.lambda = 1e-7;
  free.cg_tolerance = 1e-8;
  const ResidualSolveResult r = integrate_residual(g, region, free, &anchors);
  const ResidualSolveResult fixed = integrate_residual(g, region);
  double worst = 0.0, worst_fixed = 0.0;
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      if (region.at(y, x) == 0.0f) continue;
      worst = std::max(worst, std::abs(r.delta.at(y, x) - f(x + 0.5, y + 0.5)));
      worst_fixed = std::max(worst_fixed, std::abs(fixed.delta.at(y, x) - f(x + 0.5, y + 0.5)));
    }
  }
  EXPECT_LT(worst, 0.1) << "against a change of " << f(4.5, 48.5) << " px at the border";
  EXPECT_GT(worst_fixed, 1.0) << "the fixed boundary forces 0 where the change is not";
  ResidualSolveOptions no_lambda = free;
  no_lambda.lambda = 0.0;
  EXPECT_THROW((void)integrate_residual(g, region, no_lambda, &anchors), InputError);
}

TEST(ResidualIntegration, ZeroRightHandSideIsExactlyZero) {
  const Image region = disc(64, 64, 32, 32, 30);
  const ResidualGradients g{Image(64, 64, 1, 0.0f), Image(64, 64, 1, 0.0f)};
  const ResidualSolveResult r = integrate_residual(g, region);
  EXPECT_EQ(r.cg_iterations, 0);
  EXPECT_GT(r.unknowns, 2000);
  for (const float v : r.delta.data()) ASSERT_EQ(std::bit_cast<std::uint32_t>(v), 0u);
}

// 256² region, above the size where loops go parallel: the bytes do not depend on the threads.
TEST(ResidualIntegration, ThreadCountDoesNotChangeBytes) {
  const int n = 256;
  const Image region = disc(n, n, 128, 128, 125);
  const ResidualGradients g = gradients_of(
      n, n, [](double x, double y) { return 3.0 * std::sin(x / 9.0) * std::cos(y / 13.0); });
  ResidualSolveOptions one;
  one.threads = 1;
  ResidualSolveOptions two;
  two.threads = 2;
  const ResidualSolveResult a = integrate_residual(g, region, one);
  const ResidualSolveResult b = integrate_residual(g, region, two);
  EXPECT_GT(a.cg_iterations, 3);
  EXPECT_EQ(a.cg_iterations, b.cg_iterations);
  ASSERT_EQ(a.delta.data().size(), b.delta.data().size());
  EXPECT_EQ(std::memcmp(a.delta.data().data(), b.delta.data().data(),
                        a.delta.data().size() * sizeof(float)),
            0);
}

TEST(ResidualIntegration, GradientsAreExactlyZeroForEqualNormals) {
  const Camera cam = make_camera(0, 0, 48, 0.5);
  Mesh plane = test::view_grid(cam, 0.4, 4, 1.5);
  const GBuffer gb = render_gbuffer(plane, cam);
  const Image target = test::normals_with_depth_change(gb, gb.normal, test::gaussian(20, 20, 3, 5));
  const ResidualGradients same = residual_gradients(target, target, gb.foreground);
  for (const float v : same.u.data()) ASSERT_EQ(v, 0.0f);
  for (const float v : same.v.data()) ASSERT_EQ(v, 0.0f);
  // Against the flat render: the slope of the bump, with the sign of its depth derivative.
  const ResidualGradients g = residual_gradients(target, gb.normal, gb.foreground);
  const auto bump = test::gaussian(20, 20, 3, 5);
  const double du = (bump(26.5 + 1e-3, 20.5) - bump(26.5 - 1e-3, 20.5)) / 2e-3;
  const double dv = (bump(20.5, 14.5 + 1e-3) - bump(20.5, 14.5 - 1e-3)) / 2e-3;
  EXPECT_NEAR(g.u.at(20, 26), du, 1e-3);
  EXPECT_NEAR(g.v.at(14, 20), dv, 1e-3);
  EXPECT_LT(du, -0.1);  // the bump falls off to the right of its centre
  EXPECT_GT(dv, 0.1);   // and rises toward it from above
  EXPECT_THROW((void)residual_gradients(target, Image(48, 48, 3, 0.0f), gb.foreground), InputError);
}

// The grow-only rule against the difference, on a bump of amplitude a in the null and k·a in the
// target (same shape): grown (k = 2) it is the difference, a·∇bump; smoothed (k = ½, the refined
// image lost half of a painted line) and flipped at equal size (k = −1) it is 0 where the
// difference asks for −½ and −2 times the bump.
TEST(ResidualIntegration, GrowOnlyKeepsAddedReliefAndDropsLostRelief) {
  const Camera cam = make_camera(0, 0, 48, 0.5);
  Mesh plane = test::view_grid(cam, 0.4, 4, 1.5);
  const GBuffer gb = render_gbuffer(plane, cam);
  const auto scaled = [](double k) {
    const auto bump = test::gaussian(20, 20, 3, 5);
    return [bump, k](double x, double y) { return k * bump(x, y); };
  };
  const Image null = test::normals_with_depth_change(gb, gb.normal, scaled(1.0));
  const auto at = [](const ResidualGradients& g) { return g.u.at(20, 26); };
  const double slope = at(residual_gradients(null, gb.normal, gb.foreground));
  ASSERT_LT(slope, -0.1);
  for (const double k : {2.0, 0.5, -1.0}) {
    SCOPED_TRACE(k);
    const Image target = test::normals_with_depth_change(gb, gb.normal, scaled(k));
    const ResidualGradients diff = residual_gradients(target, null, gb.foreground, 0.05);
    const ResidualGradients grow =
        residual_gradients(target, null, gb.foreground, 0.05, ResidualRule::kGrowOnly);
    EXPECT_NEAR(at(diff), (k - 1.0) * slope, 2e-3 * std::abs(slope) + 1e-4);
    if (k > 1.0) {
      for (std::size_t i = 0; i < grow.u.data().size(); ++i) {
        ASSERT_EQ(grow.u.data()[i], diff.u.data()[i]);
        ASSERT_EQ(grow.v.data()[i], diff.v.data()[i]);
      }
    } else {
      double largest = 0.0;
      for (const float v : grow.u.data()) largest = std::max(largest, std::abs(double{v}));
      for (const float v : grow.v.data()) largest = std::max(largest, std::abs(double{v}));
      EXPECT_LT(largest, 1e-6);
    }
  }
  // Equal normals: exactly 0 under both rules.
  const ResidualGradients same =
      residual_gradients(null, null, gb.foreground, 0.05, ResidualRule::kGrowOnly);
  for (const float v : same.u.data()) ASSERT_EQ(v, 0.0f);
  for (const float v : same.v.data()) ASSERT_EQ(v, 0.0f);
}

// R: foreground, frontal enough, in the mask, a margin from the silhouette and from a depth
// step; φ ramps up from R's border.
TEST(ChangeRegion, KeepsAwayFromSilhouettesAndSteps) {
  const Camera cam = make_camera(0, 0, 64, 0.5);
  // Two planes side by side with a 0.2 (12.8 px) depth step between them at view x = 0.
  Mesh m = test::view_rect(cam, -0.4, 0.0, -0.4, 0.4, 2, 1.5);
  test::append(m, test::view_rect(cam, 0.0, 0.4, -0.4, 0.4, 2, 1.7));
  const GBuffer gb = render_gbuffer(m, cam);
  Image mask(64, 64, 1, 1.0f);
  for (int x = 0; x < 64; ++x) mask.at(40, x) = 0.0f;  // one row excluded by the planner
  ChangeRegionOptions o;
  o.margin_pixels = 3;
  o.feather_pixels = 4;
  const ChangeRegion r = change_region(gb, mask, o);
  EXPECT_GT(r.discontinuity_pixels, 40);
  // The step lies between columns 31 and 32, the silhouette at x = 6.4 px (column 6 is the
  // first foreground column): R keeps more than 3 px from both.
  for (int y = 0; y < 64; ++y) {
    for (int x = 28; x <= 35; ++x) EXPECT_EQ(r.mask.at(y, x), 0.0f) << x << "," << y;
    for (int x = 0; x < 9; ++x) EXPECT_EQ(r.mask.at(y, x), 0.0f);
  }
  EXPECT_EQ(r.mask.at(20, 9), 1.0f);
  EXPECT_EQ(r.mask.at(20, 27), 1.0f);
  EXPECT_EQ(r.mask.at(20, 36), 1.0f);
  EXPECT_EQ(r.mask.at(40, 20), 0.0f);
  EXPECT_EQ(r.mask.at(41, 20), 1.0f);
  // φ: 0 off R, smoothstep(1/5) at R's border, 1 from 5 px inside.
  EXPECT_NEAR(r.weight.at(20, 9), 0.104f, 1e-3f);
  EXPECT_EQ(r.weight.at(20, 20), 1.0f);
  EXPECT_EQ(r.weight.at(20, 30), 0.0f);
  EXPECT_LT(r.weight.at(41, 20), 0.2f);
}

}  // namespace
}  // namespace e3d
