#include "models/patch_prior.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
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

// The two-view grid's current half alone (velocity_model.hpp): every column from the first one
// asked for is bit for bit the whole latent's, the columns before it are x_t (v = 0), for every
// aggregation, fast and exact search.
TEST(PatchPrior, CurrentHalfAloneIsTheWholeEstimateThere) {
  const Latent x0 = procedural_texture(32);
  const std::vector<Latent> exemplars = self_exemplars(x0, std::vector<int>{2}, 7);
  Latent wide(32, 48, 3);
  for (int y = 0; y < 32; ++y) {
    for (int x = 0; x < 48; ++x) {
      for (int c = 0; c < 3; ++c) wide.at(y, x, c) = x0.at(y, (x * 7) % 32, c);
    }
  }
  const Latent xt = noised(wide, gaussian(32, 48, 3, 5u), 0.4);
  for (PatchAggregation agg :
       {PatchAggregation::centre, PatchAggregation::average, PatchAggregation::tent}) {
    for (PatchSearch search : {PatchSearch::exact, PatchSearch::fast}) {
      PatchPriorOptions o;
      o.search = search;
      o.aggregation = agg;
      o.stride = agg == PatchAggregation::centre ? 1 : 3;
      const PatchPriorVelocity prior(exemplars, o);
      const Latent whole = prior.x0_estimate(xt, 0.4);
      const Latent half = prior.x0_estimate(xt, 0.4, 24);
      std::int64_t differ = 0;
      for (int y = 0; y < 32; ++y) {
        for (int x = 0; x < 48; ++x) {
          for (int c = 0; c < 3; ++c) {
            const float want = x < 24 ? xt.at(y, x, c) : whole.at(y, x, c);
            differ += half.at(y, x, c) != want ? 1 : 0;
          }
        }
      }
      EXPECT_EQ(differ, 0) << "aggregation " << static_cast<int>(agg) << ", search "
                           << static_cast<int>(search);
      // The velocity on the grid layout: the current half's, 0 on the reference half.
      Conditioning grid;
      grid.layout.columns = 2;
      const Latent v = prior.velocity(xt, 0.4, grid);
      EXPECT_EQ(v.at(5, 3, 0), 0.0f);
      EXPECT_FLOAT_EQ(v.at(5, 30, 1), (xt.at(5, 30, 1) - whole.at(5, 30, 1)) / 0.4f);
    }
  }
  const PatchPriorVelocity prior(exemplars, {});
  EXPECT_THROW((void)prior.x0_estimate(xt, 0.4, 48), InputError);
  EXPECT_THROW((void)prior.x0_estimate(xt, 0.4, -1), InputError);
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

// ---------------------------------------------------------------------------------------------
// Average aggregation at stride > 1: trapezoid weights (patch_prior.hpp), no grid in the output.
// ---------------------------------------------------------------------------------------------

// The trapezoid weight of patch offset k ∈ [0, p) at stride s, from the header's definition (the
// box of width p − s + 1 convolved with the box of width s): min(k + 1, s, p − s + 1, p − k).
// 1 everywhere at s = 1 and for s > p (the plain mean).
double trapezoid(int k, int p, int s) {
  if (s <= 1 || s > p) return 1.0;
  return static_cast<double>(std::min({k + 1, s, p - s + 1, p - k}));
}

// Patch positions along an axis of n pixels: 0, s, 2s, … and the last, n − p.
std::vector<int> stride_grid(int n, int p, int s) {
  std::vector<int> q;
  for (int v = 0; v + p <= n; v += s) q.push_back(v);
  if (q.back() != n - p) q.push_back(n - p);
  return q;
}

// The tent weight of patch offset k ∈ [0, p) at stride s, from the header's definition: the
// triangle max(0, s − |k − p/2|), held at s toward the border on an axis's first and last position.
double tent(int k, int p, int s, bool first, bool last) {
  const int c = p / 2;
  if ((first && k <= c) || (last && k >= c)) return s;
  return std::max(0, s - std::abs(k - c));
}

enum class Weights { plain, trapezoid, tent };

// x̂0 of an h×w input whose every grid position has the same posterior mean patch m (p×p×C):
// each pixel is the weighted mean of m at its offsets in the covering patches, computed directly.
Latent mosaic_of(const Latent& m, int h, int w, int s, Weights weights) {
  const int p = m.height();
  const int c = m.channels();
  const std::vector<int> ys = stride_grid(h, p, s);
  const std::vector<int> xs = stride_grid(w, p, s);
  Latent out(h, w, c);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      std::vector<double> sum(static_cast<std::size_t>(c), 0.0);
      double total = 0.0;
      for (const int qy : ys) {
        for (const int qx : xs) {
          const int dy = y - qy;
          const int dx = x - qx;
          if (dy < 0 || dy >= p || dx < 0 || dx >= p) continue;
          double wgt = 1.0;
          if (weights == Weights::trapezoid) wgt = trapezoid(dy, p, s) * trapezoid(dx, p, s);
          if (weights == Weights::tent) {
            wgt = tent(dy, p, s, qy == ys.front(), qy == ys.back()) *
                  tent(dx, p, s, qx == xs.front(), qx == xs.back());
          }
          if (wgt == 0.0) continue;
          for (int k = 0; k < c; ++k) sum[static_cast<std::size_t>(k)] += wgt * m.at(dy, dx, k);
          total += wgt;
        }
      }
      for (int k = 0; k < c; ++k) {
        out.at(y, x, k) = static_cast<float>(sum[static_cast<std::size_t>(k)] / total);
      }
    }
  }
  return out;
}

double max_abs_diff(const Latent& a, const Latent& b) {
  double d = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    d = std::max(d, std::abs(static_cast<double>(a.data()[i]) - b.data()[i]));
  }
  return d;
}

// On a flat input every patch position sees the same x_t patch, so every position's posterior
// mean is one patch M — which the global case (input exactly p×p, one position) returns as x̂0
// itself. The average and tent aggregations at any stride are then weighted means of M over the
// covering offsets, computed here independently (borders and the extra last grid position
// included).
TEST(PatchPrior, StrideMeansAreTheWeightedMeansOfThePosteriorPatch) {
  const std::vector<Latent> exemplars = {random_texture(12, 12, 3, 21u)};
  PatchPriorOptions o;
  o.flips = false;  // an asymmetric mean patch: the phases differ most
  o.search = PatchSearch::exact;
  const int p = o.patch_size;
  const double sigma = 0.6;
  const PatchPriorVelocity global(exemplars, o);
  const Latent m = global.x0_estimate(Latent(p, p, 3, 0.1f), sigma);
  // The premise: M is far from constant over its offsets (else any weights would do).
  float lo = m.data()[0];
  float hi = lo;
  for (const float v : m.data()) {
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  ASSERT_GT(hi - lo, 0.1f);
  const int h = 23;
  const int w = 26;
  // x̂0 of the flat h×w input with `aggregation` at stride s, checked against the mosaic of M with
  // `weights`; returns the mosaic.
  const auto check = [&](PatchAggregation aggregation, Weights weights, int s) {
    o.aggregation = aggregation;
    o.stride = s;
    const PatchPriorVelocity prior(exemplars, o);
    const Latent got = prior.x0_estimate(Latent(h, w, 3, 0.1f), sigma);
    const Latent want = mosaic_of(m, h, w, s, weights);
    EXPECT_LT(max_abs_diff(got, want), 1e-5);
    return want;
  };
  for (const int s : {1, 2, 3, 4, 9}) {
    SCOPED_TRACE(::testing::Message() << "average, stride " << s);
    const Latent want = check(PatchAggregation::average, Weights::trapezoid, s);
    if (s == 2 || s == 3 || s == 4) {
      // The plain mean of the same patches is measurably different (what the test tells apart).
      EXPECT_GT(max_abs_diff(mosaic_of(m, h, w, s, Weights::plain), want), 1e-3);
    }
  }
  // The tent: each pixel blends M at the offsets of the nearest grid centres, held at full weight
  // toward the borders.
  for (const int s : {1, 2, 3, 4}) {
    SCOPED_TRACE(::testing::Message() << "tent, stride " << s);
    const Latent want = check(PatchAggregation::tent, Weights::tent, s);
    if (s == 2 || s == 3) {  // at s = 4 (= (p + 1)/2) both are 1 2 3 4 3 2 1
      EXPECT_GT(max_abs_diff(mosaic_of(m, h, w, s, Weights::trapezoid), want), 1e-3);
    }
  }
}

// At stride 1 the tent is 1 on the centre offset only (and toward the borders on the first and
// last positions): exactly the centre aggregation, on any input.
TEST(PatchPrior, TentAtStrideOneIsTheCentreAggregation) {
  const std::vector<Latent> exemplars = {random_texture(20, 20, 3, 5u)};
  PatchPriorOptions o;
  o.search = PatchSearch::exact;
  o.aggregation = PatchAggregation::centre;
  const Latent x = random_texture(19, 22, 3, 9u);
  const Latent centre = PatchPriorVelocity(exemplars, o).x0_estimate(x, 0.3);
  o.aggregation = PatchAggregation::tent;
  o.stride = 1;
  const Latent tent1 = PatchPriorVelocity(exemplars, o).x0_estimate(x, 0.3);
  EXPECT_LT(max_abs_diff(tent1, centre), 1e-6);
  // The premise: the trapezoid mean of the same posteriors is another image.
  o.aggregation = PatchAggregation::average;
  EXPECT_GT(max_abs_diff(PatchPriorVelocity(exemplars, o).x0_estimate(x, 0.3), centre), 1e-2);
}

// Mean |discrete Laplacian| (4-neighbour) per grid phase (y mod s, x mod s) over the interior, a
// patch size away from the borders (where the grid is regular): how rough each phase is.
std::vector<double> phase_roughness(const Latent& z, int s, int p) {
  std::vector<double> sum(static_cast<std::size_t>(s * s), 0.0);
  std::vector<int> count(sum.size(), 0);
  for (int y = p; y < z.height() - p; ++y) {
    for (int x = p; x < z.width() - p; ++x) {
      const auto ph = static_cast<std::size_t>((y % s) * s + x % s);
      for (int k = 0; k < z.channels(); ++k) {
        sum[ph] += std::abs(4.0 * z.at(y, x, k) - z.at(y - 1, x, k) - z.at(y + 1, x, k) -
                            z.at(y, x - 1, k) - z.at(y, x + 1, k));
      }
      count[ph] += z.channels();
    }
  }
  for (std::size_t i = 0; i < sum.size(); ++i) sum[i] /= count[i];
  return sum;
}

double mean_of(const std::vector<double>& v) {
  double s = 0.0;
  for (const double x : v) s += x;
  return s / static_cast<double>(v.size());
}

TEST(PatchPrior, StrideThreeAddsLittleGridRoughnessOnASmoothInput) {
  // A smooth input (two low-frequency waves per channel) and the prior of its own half-scale
  // self-exemplar with flips, exact search, σ = 0.5: the posterior patches of neighbouring
  // positions disagree a little, so which patches cover a pixel shows in the output. Stride 1
  // averages all 49 everywhere (its roughness is the same at every phase); at stride 3 the
  // covering set changes from one phase to the next. The trapezoid weights fade each patch out
  // toward its edges; with the plain mean the 3-px grid roughly doubles the roughness.
  // Measured (mean |Laplacian| over the interior, ×10⁻³): stride 1: 24.9, per phase 24.2 … 25.5;
  // stride 3 trapezoid: 52.5 overall, per phase 31 … 88; stride 3 plain mean (the trapezoid
  // reverted, in a scratch build): 120 overall, per phase 84 … 199. So the trapezoid halves the
  // grid but does not remove it (phases (1, 1) and (2, 2) stay 3.5× rougher than stride 1). The
  // bounds sit between the two.
  auto waves = [](int n) {
    Latent z(n, n, 3);
    for (int y = 0; y < n; ++y) {
      for (int x = 0; x < n; ++x) {
        for (int k = 0; k < 3; ++k) {
          z.at(y, x, k) = static_cast<float>(0.6 * std::sin(0.21 * x + 0.13 * y + k) +
                                             0.3 * std::cos(0.17 * y - 0.09 * x + 2 * k));
        }
      }
    }
    return z;
  };
  const Latent x = waves(48);
  const std::vector<Latent> exemplars = self_exemplars(x, std::vector<int>{2}, 7);
  PatchPriorOptions o;
  o.search = PatchSearch::exact;
  const int p = o.patch_size;
  const double sigma = 0.5;
  const Latent ref = PatchPriorVelocity(exemplars, o).x0_estimate(x, sigma);
  o.stride = 3;
  const Latent est = PatchPriorVelocity(exemplars, o).x0_estimate(x, sigma);
  const std::vector<double> r1 = phase_roughness(ref, 3, p);
  const std::vector<double> r3 = phase_roughness(est, 3, p);
  const double base = mean_of(r1);
  const double lo = *std::min_element(r3.begin(), r3.end());
  const double hi = *std::max_element(r3.begin(), r3.end());
  std::printf("mean |Laplacian|: stride 1 %.4f (phases %.4f … %.4f), stride 3 %.4f (%.4f … %.4f)\n",
              base, *std::min_element(r1.begin(), r1.end()),
              *std::max_element(r1.begin(), r1.end()), mean_of(r3), lo, hi);
  // The reference has no grid: stride 1 is equally rough at every phase.
  for (const double v : r1) EXPECT_NEAR(v, base, 0.05 * base);
  EXPECT_LT(mean_of(r3), 3.0 * base);  // trapezoid 2.1×, plain 4.8×
  EXPECT_LT(hi, 5.0 * base);           // trapezoid 3.5×, plain 8.0×
  // Both estimates denoise to the same degree (the weights do not trade accuracy for looks).
  EXPECT_NEAR(rmse(est, x), rmse(ref, x), 0.3 * rmse(ref, x));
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
  PatchPriorOptions wide_tent;  // the triangle of half-width 5 does not fit a 7×7 patch
  wide_tent.aggregation = PatchAggregation::tent;
  wide_tent.stride = 5;
  EXPECT_THROW(PatchPriorVelocity(ok, wide_tent), InputError);
  wide_tent.stride = 4;
  EXPECT_NO_THROW(PatchPriorVelocity(ok, wide_tent));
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
