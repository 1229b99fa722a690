// The paper's central claim in miniature (issue 3): with an exact posterior-mean velocity over a
// few exemplars that share their low frequencies and differ in their mid frequencies, HFS-SDEdit
// started from a degraded exemplar (blurred, with a low-frequency colour cast) returns that
// exemplar, while SDEdit at the same strength and NC-SDEdit land on one at random.

#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "diffusion/frequency_filter.hpp"
#include "diffusion/sampler.hpp"
#include "exemplar_prior.hpp"
#include "models/pixel_codec.hpp"

namespace e3d {
namespace {

constexpr int kSize = 32;
constexpr int kExemplars = 4;

// Each exemplar: a common colour, its own faint one-cycle shading (low frequencies, amplitude
// 0.04, exemplar e oriented at e·90°) and its own mix of cosines of 8–12 cycles per image (mid
// frequencies, above the HFS cutoff of ~5 cycles per image at σ = 4 scaled to 32 px), which
// identify it.
std::vector<Image> make_exemplars() {
  std::mt19937_64 rng(1234);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::vector<Image> out;
  for (int e = 0; e < kExemplars; ++e) {
    struct Wave {
      double fx, fy, phase, amp[3];
    };
    std::vector<Wave> waves;
    for (int k = 0; k < 4; ++k) {
      const double r = 8.0 + 4.0 * uni(rng);
      const double th = 2.0 * std::numbers::pi * uni(rng);
      Wave w{std::round(r * std::cos(th)),
             std::round(r * std::sin(th)),
             2.0 * std::numbers::pi * uni(rng),
             {}};
      for (double& a : w.amp) a = 0.06 + 0.04 * uni(rng);
      waves.push_back(w);
    }
    const double shading = 2.0 * std::numbers::pi * e / kExemplars;  // its orientation
    Image im(kSize, kSize, 3);
    for (int y = 0; y < kSize; ++y)
      for (int x = 0; x < kSize; ++x)
        for (int c = 0; c < 3; ++c) {
          double v = 0.5 + 0.05 * c +
                     0.04 * std::cos(2.0 * std::numbers::pi *
                                     (std::cos(shading) * x + std::sin(shading) * y) / kSize);
          for (const Wave& w : waves)
            v += w.amp[c] *
                 std::cos(2.0 * std::numbers::pi * (w.fx * x + w.fy * y) / kSize + w.phase);
          im.at(y, x, c) = static_cast<float>(v);
        }
    out.push_back(im);
  }
  return out;
}

// The degradation: blur (Gaussian, σ = 0.5 px) and a low-frequency colour cast — an offset and a
// one-cycle horizontal shading of amplitude 0.15, along exemplar 0's own faint shading: the
// degraded image's low band resembles exemplar 0's more than its own, its mid band does not.
Image degrade(const Image& im) {
  const GaussianFilter blur(kSize, kSize, 3, 0.5);
  Image out = image_from_latent(blur.lowpass(latent_from_image(im)));
  const double cast[3] = {0.12, -0.06, 0.09};
  for (int y = 0; y < kSize; ++y)
    for (int x = 0; x < kSize; ++x)
      for (int c = 0; c < 3; ++c) {
        const double v =
            out.at(y, x, c) + cast[c] + 0.15 * std::cos(2.0 * std::numbers::pi * x / kSize);
        out.at(y, x, c) = static_cast<float>(std::clamp(v, 0.0, 1.0));
      }
  return out;
}

struct Fixture {
  PixelCodec codec;
  std::vector<Image> images = make_exemplars();
  testing::GlobalExemplarPrior model{[this] {
    std::vector<Latent> z;
    for (const Image& im : images) z.push_back(codec.encode(im));
    return z;
  }()};

  // Index of the exemplar nearest to `out` and its RMSE (image units).
  [[nodiscard]] std::pair<int, double> nearest(const Image& out) const {
    int best = -1;
    double best_rmse = 1e9;
    for (int i = 0; i < kExemplars; ++i) {
      const double r =
          rmse(latent_from_image(out), latent_from_image(images[static_cast<std::size_t>(i)]));
      if (r < best_rmse) {
        best_rmse = r;
        best = i;
      }
    }
    return {best, best_rmse};
  }
};

TEST(ExemplarPrior, ExemplarsDifferMostlyAboveTheCutoff) {
  const Fixture f;
  // The exemplars' differences live in the high band of the HFS filter (σ scaled to 32 px: 1).
  const GaussianFilter g(kSize, kSize, 3, scale_sigma_to_latent(4.0, kSize));
  const Latent d = f.codec.encode(f.images[0]) - f.codec.encode(f.images[1]);
  const double total = rmse(d, Latent(kSize, kSize, 3));
  const double low = rmse(g.lowpass(d), Latent(kSize, kSize, 3));
  EXPECT_GT(total, 0.2);
  EXPECT_LT(low, 0.45 * total);
}

TEST(ExemplarPrior, PureNoiseEndsOnAnExemplar) {
  const Fixture f;
  std::vector<int> hits(kExemplars, 0);
  for (std::uint64_t seed = 0; seed < 8; ++seed) {
    SamplerInput in;
    in.image = f.images[0];
    const SampleResult r = sample(
        f.codec, f.model, in, {.strength = 1.0, .method = SamplingMethod::sdedit, .seed = seed});
    const auto [idx, err] = f.nearest(r.image);
    EXPECT_LT(err, 1e-2) << "seed " << seed;
    ++hits[static_cast<std::size_t>(idx)];
  }
  // Pure noise carries nothing of the input: more than one exemplar is reached.
  int reached = 0;
  for (int h : hits) reached += h > 0;
  EXPECT_GE(reached, 2);
}

int successes(const Fixture& f, SamplingMethod method, const SamplerOptions& base, int target) {
  const Image degraded = degrade(f.images[static_cast<std::size_t>(target)]);
  int ok = 0;
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    SamplerOptions o = base;
    o.method = method;
    o.seed = seed;
    SamplerInput in;
    in.image = degraded;
    const SampleResult r = sample(f.codec, f.model, in, o);
    const auto [idx, err] = f.nearest(r.image);
    if (idx == target && err < 2e-2) ++ok;
  }
  return ok;
}

// Why the blur is σ = 0.5 px and not stronger: with fresh noise every step, the exemplar the
// posterior commits to is decided around the last swap (step 11, σ ≈ 0.70 after the shift), where
// the log-weight gap between the true exemplar and another is (1−σ)²/σ² ⟨z_ref,high, ΔE⟩ against
// fresh-noise fluctuations of (1−σ)/σ ‖ΔE‖. That signal-to-noise ratio is (1−σ)/σ times the
// fraction of the exemplar's mid band that survives the blur (× the high-pass gain ≈ 0.85) times
// ‖ΔE‖/2: ≈ 1.25 at blur σ = 0.7 (gain 0.39 at 10 cycles; measured: HFS 15–19 of 20 per target)
// and ≈ 2 at σ = 0.5 (gain 0.62; measured 19–20 of 20). Traced step by step, the failing seeds
// flip exemplar exactly at the last swap step.
TEST(ExemplarPrior, HfsReturnsTheDegradedExemplar) {
  const Fixture f;
  // The paper's defaults: 30 steps, strength 0.95, swap until t_stop = 18, σ = 4 (scaled to 1
  // latent pixel at 32 px), FLUX time shift on (μ ≈ 0.457 for 4 tokens).
  const SamplerOptions paper;
  int hfs_total = 0;
  int sdedit_total = 0;
  int nc_total = 0;
  for (int target = 0; target < kExemplars; ++target) {
    const Image degraded = degrade(f.images[static_cast<std::size_t>(target)]);
    const int hfs = successes(f, SamplingMethod::hfs, paper, target);
    const int sdedit = successes(f, SamplingMethod::sdedit, paper, target);
    const int nc = successes(f, SamplingMethod::nc_sdedit, paper, target);
    std::printf("target %d: HFS %d/20, SDEdit %d/20, NC-SDEdit %d/20 (degraded input RMSE %.3f)\n",
                target, hfs, sdedit, nc, f.nearest(degraded).second);
    EXPECT_GE(hfs, 18) << "target " << target;
    hfs_total += hfs;
    sdedit_total += sdedit;
    nc_total += nc;
  }
  std::printf("total over %d targets × 20 seeds: HFS %d, SDEdit %d, NC-SDEdit %d\n", kExemplars,
              hfs_total, sdedit_total, nc_total);
  EXPECT_GT(hfs_total, sdedit_total);
  EXPECT_GT(hfs_total, nc_total);
}

}  // namespace
}  // namespace e3d
