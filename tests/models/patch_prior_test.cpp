#include "models/patch_prior.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

#include "../diffusion/exemplar_prior.hpp"
#include "core/error.hpp"

namespace e3d {
namespace {

// Smoothed uniform noise in [−1, 1]: distinct patches everywhere, like a fine texture.
Latent random_texture(int h, int w, int c, unsigned seed, int blur = 1) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Latent raw(h, w, c);
  for (float& v : raw.data()) v = u(rng);
  Latent out(h, w, c);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int k = 0; k < c; ++k) {
        double s = 0.0;
        int n = 0;
        for (int dy = -blur; dy <= blur; ++dy) {
          for (int dx = -blur; dx <= blur; ++dx) {
            const int yy = y + dy;
            const int xx = x + dx;
            if (yy < 0 || yy >= h || xx < 0 || xx >= w) continue;
            s += raw.at(yy, xx, k);
            ++n;
          }
        }
        out.at(y, x, k) = static_cast<float>(1.5 * s / n);
      }
    }
  }
  return out;
}

// A 64×64 procedural "photo": oriented stripes, a blob and fine noise, in [−1, 1].
Latent procedural_texture(int size) {
  Latent noise = random_texture(size, size, 3, 7u, 1);
  Latent z(size, size, 3);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const double r = std::hypot(x - size * 0.4, y - size * 0.6) / size;
      for (int k = 0; k < 3; ++k) {
        const double v = 0.5 * std::sin(0.45 * x + 0.2 * y + k) + 0.4 * std::exp(-20 * r * r) +
                         0.15 * noise.at(y, x, k);
        z.at(y, x, k) = static_cast<float>(std::clamp(v, -1.0, 1.0));
      }
    }
  }
  return z;
}

Latent gaussian(int h, int w, int c, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> n(0.0f, 1.0f);
  Latent z(h, w, c);
  for (float& v : z.data()) v = n(rng);
  return z;
}

double norm(const Latent& a) {
  double s = 0.0;
  for (float v : a.data()) s += static_cast<double>(v) * v;
  return std::sqrt(s);
}

TEST(PatchPrior, GlobalCaseEqualsGlobalExemplarPosterior) {
  std::vector<Latent> ex = {random_texture(9, 9, 3, 1u), random_texture(9, 9, 3, 2u),
                            random_texture(9, 9, 3, 3u)};
  const testing::GlobalExemplarPrior global(ex);
  for (PatchAggregation agg : {PatchAggregation::centre, PatchAggregation::average}) {
    for (PatchSearch search : {PatchSearch::exact, PatchSearch::fast}) {
      PatchPriorOptions o;
      o.patch_size = 9;
      o.flips = false;
      o.aggregation = agg;
      o.search = search;
      const PatchPriorVelocity prior(ex, o);
      ASSERT_EQ(prior.patch_count(), 3);
      for (double sigma : {0.05, 0.3, 0.7, 1.0}) {
        const Latent xt = noised(ex[1], gaussian(9, 9, 3, 11u), sigma);
        const Latent want = global.x0_estimate(xt, sigma);
        const Latent got = prior.x0_estimate(xt, sigma);
        EXPECT_LT(rmse(got, want), 1e-6) << "σ = " << sigma;
        const Latent v = prior.velocity(xt, sigma, {});
        EXPECT_LT(rmse(v, global.velocity(xt, sigma, {})), 1e-5);
      }
    }
  }
}

// σ → 0: every pixel reads the centre (the clamped offset at the border) of the exemplar patch
// nearest to its x_t patch — computed here independently by brute force.
TEST(PatchPrior, SmallSigmaGivesNearestPatchCentre) {
  const Latent ex = random_texture(12, 12, 3, 5u);
  const int p = 5;
  PatchPriorOptions o;
  o.patch_size = p;
  o.flips = false;
  o.aggregation = PatchAggregation::centre;
  o.search = PatchSearch::exact;
  const std::vector<Latent> exemplars = {ex};
  const PatchPriorVelocity prior(exemplars, o);
  ASSERT_EQ(prior.patch_count(), 8 * 8);
  const Latent xt = random_texture(10, 10, 3, 6u);
  const double sigma = 1e-3;
  const Latent x0 = prior.x0_estimate(xt, sigma);
  for (int y = 0; y < 10; ++y) {
    for (int x = 0; x < 10; ++x) {
      const int qy = std::clamp(y - p / 2, 0, 10 - p);
      const int qx = std::clamp(x - p / 2, 0, 10 - p);
      double best = std::numeric_limits<double>::max();
      int by = 0;
      int bx = 0;
      for (int ey = 0; ey + p <= 12; ++ey) {
        for (int ex0 = 0; ex0 + p <= 12; ++ex0) {
          double d2 = 0.0;
          for (int dy = 0; dy < p; ++dy) {
            for (int dx = 0; dx < p; ++dx) {
              for (int k = 0; k < 3; ++k) {
                const double d =
                    xt.at(qy + dy, qx + dx, k) - (1.0 - sigma) * ex.at(ey + dy, ex0 + dx, k);
                d2 += d * d;
              }
            }
          }
          if (d2 < best) {
            best = d2;
            by = ey;
            bx = ex0;
          }
        }
      }
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(x0.at(y, x, k), ex.at(by + (y - qy), bx + (x - qx), k), 1e-5) << y << "," << x;
      }
    }
  }
}

// An image made only of exemplar patches (the exemplar itself), lightly noised: the posterior
// puts its mass on the true patch and x̂0 recovers x0 far better than x_t does.
TEST(PatchPrior, RecoversImageMadeOfExemplarPatches) {
  const Latent x0 = random_texture(24, 24, 3, 8u);
  const std::vector<Latent> exemplars = {x0};
  for (PatchAggregation agg : {PatchAggregation::centre, PatchAggregation::average}) {
    PatchPriorOptions o;
    o.aggregation = agg;
    o.search = PatchSearch::exact;
    const PatchPriorVelocity prior(exemplars, o);
    const double sigma = 0.05;
    const Latent xt = noised(x0, gaussian(24, 24, 3, 9u), sigma);
    const Latent est = prior.x0_estimate(xt, sigma);
    EXPECT_LT(rmse(est, x0), 1e-3);
    EXPECT_GT(rmse(xt, x0), 0.04);
  }
}

// Fast (inverted-file top-k) against exact on the 64×64 case stated in patch_prior.hpp.
TEST(PatchPrior, FastModeMatchesExactOn64) {
  const Latent x0 = procedural_texture(64);
  const std::vector<Latent> exemplars = self_exemplars(x0, std::vector<int>{2, 4}, 7);
  PatchPriorOptions exact_o;
  exact_o.search = PatchSearch::exact;
  PatchPriorOptions fast_o;
  const PatchPriorVelocity exact(exemplars, exact_o);
  const PatchPriorVelocity fast(exemplars, fast_o);
  ASSERT_EQ(exact.patch_count(), fast.patch_count());
  const Latent eps = gaussian(64, 64, 3, 10u);
  for (double sigma : {0.2, 0.5}) {
    const Latent xt = noised(x0, eps, sigma);
    const Latent xe = exact.x0_estimate(xt, sigma);
    const Latent xf = fast.x0_estimate(xt, sigma);
    const double x0_err = norm(xf - xe) / norm(xe);
    // Velocity error = ‖x̂0 difference‖ / ‖x_t − x̂0_exact‖ (same 1/σ on both).
    const double v_err = norm(xf - xe) / norm(xt - xe);
    std::printf("σ = %.2f: N = %d patches, relative error x̂0 %.4f, velocity %.4f\n", sigma,
                exact.patch_count(), x0_err, v_err);
    // Measured (patch_prior.hpp): 0.029 / 0.036 at σ = 0.2, 0.18 / 0.082 at σ = 0.5.
    EXPECT_LT(x0_err, sigma < 0.3 ? 0.045 : 0.27);
    EXPECT_LT(v_err, sigma < 0.3 ? 0.055 : 0.12);
    // The denoiser does something: x̂0 is closer to x0 than x_t is.
    EXPECT_LT(rmse(xe, x0), rmse(xt, x0));
  }
}

TEST(PatchPrior, DeterministicAndThreadCountIndependent) {
  const Latent x0 = procedural_texture(32);
  const std::vector<Latent> exemplars = self_exemplars(x0, std::vector<int>{2}, 7);
  for (PatchSearch search : {PatchSearch::exact, PatchSearch::fast}) {
    PatchPriorOptions o;
    o.search = search;
    o.max_patches = 500;  // exercises the seeded subset
    const PatchPriorVelocity a(exemplars, o);
    const PatchPriorVelocity b(exemplars, o);
    EXPECT_EQ(a.patch_count(), 500);
    const Latent xt = noised(x0, gaussian(32, 32, 3, 12u), 0.4);
    const Latent va = a.velocity(xt, 0.4, {});
    EXPECT_EQ(va, b.velocity(xt, 0.4, {}));
    const int threads = omp_get_max_threads();
    omp_set_num_threads(1);
    const Latent single = a.velocity(xt, 0.4, {});
    omp_set_num_threads(threads);
    EXPECT_EQ(va, single);
    o.seed = 1;
    const PatchPriorVelocity other(exemplars, o);
    EXPECT_NE(va, other.velocity(xt, 0.4, {}));
  }
}

TEST(PatchPrior, StrideCoversEveryPixel) {
  const Latent x0 = random_texture(23, 19, 3, 13u);
  const std::vector<Latent> exemplars = {x0};
  PatchPriorOptions o;
  o.search = PatchSearch::exact;
  o.stride = 3;
  const PatchPriorVelocity prior(exemplars, o);
  const Latent est = prior.x0_estimate(noised(x0, gaussian(23, 19, 3, 14u), 0.02), 0.02);
  EXPECT_LT(rmse(est, x0), 1e-3);
}

TEST(PatchPrior, RejectsBadInput) {
  const std::vector<Latent> none;
  EXPECT_THROW(PatchPriorVelocity(none, {}), InputError);
  const std::vector<Latent> tiny = {Latent(4, 4, 3)};
  EXPECT_THROW(PatchPriorVelocity(tiny, {}), InputError);
  const std::vector<Latent> mixed = {Latent(8, 8, 3), Latent(8, 8, 1)};
  EXPECT_THROW(PatchPriorVelocity(mixed, {}), InputError);
  PatchPriorOptions bad;
  bad.patch_size = 0;
  const std::vector<Latent> ok = {random_texture(10, 10, 3, 1u)};
  EXPECT_THROW(PatchPriorVelocity(ok, bad), InputError);
  const PatchPriorVelocity prior(ok, {});
  EXPECT_THROW((void)prior.velocity(Latent(10, 10, 1), 0.5, {}), InputError);
  EXPECT_THROW((void)prior.velocity(Latent(5, 10, 3), 0.5, {}), InputError);
  EXPECT_THROW((void)prior.velocity(Latent(10, 10, 3), 0.0, {}), InputError);
}

TEST(PatchPrior, SelfExemplarsAreBoxMeans) {
  Latent z(8, 12, 2);
  for (int y = 0; y < 8; ++y) {
    for (int x = 0; x < 12; ++x) {
      z.at(y, x, 0) = static_cast<float>(y);
      z.at(y, x, 1) = static_cast<float>(x);
    }
  }
  const std::vector<Latent> s = self_exemplars(z, default_self_exemplar_factors(), 2);
  ASSERT_EQ(s.size(), 2u);  // 8× gives 1×1, below min_size
  EXPECT_EQ(s[0].height(), 4);
  EXPECT_EQ(s[0].width(), 6);
  EXPECT_FLOAT_EQ(s[0].at(1, 2, 0), 2.5f);
  EXPECT_FLOAT_EQ(s[0].at(1, 2, 1), 4.5f);
  EXPECT_EQ(s[1].height(), 2);
  EXPECT_FLOAT_EQ(s[1].at(1, 2, 1), 9.5f);
  EXPECT_THROW((void)self_exemplars(z, std::vector<int>{0}), InputError);
}

}  // namespace
}  // namespace e3d
