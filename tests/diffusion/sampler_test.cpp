#include "diffusion/sampler.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "core/error.hpp"
#include "diffusion/frequency_filter.hpp"
#include "diffusion/schedule.hpp"
#include "models/pixel_codec.hpp"

namespace e3d {
namespace {

Image pattern(int h, int w, double phase) {
  Image im(h, w, 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        im.at(y, x, c) =
            static_cast<float>(0.5 + 0.4 * std::sin(0.7 * x + 1.3 * y + 2.1 * c + phase));
  return im;
}

// Records every input; its x̂0 is 0.5 x_t (a shrinking "denoiser").
class SpyModel final : public VelocityModel {
 public:
  struct Call {
    Latent x_t;
    double sigma;
    Conditioning cond;
  };
  mutable std::vector<Call> calls;

  [[nodiscard]] Latent velocity(const Latent& x_t, double sigma,
                                const Conditioning& cond) const override {
    calls.push_back({x_t, sigma, cond});
    return (0.5 / sigma) * x_t;
  }
};

// x̂0 is always the given target: the ODE ends exactly on it.
class TargetModel final : public VelocityModel {
 public:
  explicit TargetModel(Latent target) : target_(std::move(target)) {}
  [[nodiscard]] Latent velocity(const Latent& x_t, double sigma,
                                const Conditioning& /*cond*/) const override {
    return (1.0 / sigma) * (x_t - target_);
  }

 private:
  Latent target_;
};

class WrongShapeModel final : public VelocityModel {
 public:
  [[nodiscard]] Latent velocity(const Latent& x_t, double /*sigma*/,
                                const Conditioning& /*cond*/) const override {
    return Latent(x_t.height(), x_t.width() + 1, x_t.channels());
  }
};

double max_abs_diff(const Image& a, const Image& b, int x0 = 0, int x1 = -1) {
  if (x1 < 0) x1 = a.width();
  double m = 0.0;
  for (int y = 0; y < a.height(); ++y)
    for (int x = x0; x < x1; ++x)
      for (int c = 0; c < a.channels(); ++c)
        m = std::max(m, static_cast<double>(std::abs(a.at(y, x, c) - b.at(y, x, c))));
  return m;
}

TEST(Sampler, AllZeroMaskReturnsTheReference) {
  const PixelCodec codec;
  const Image ref = pattern(16, 24, 0.0);
  const TargetModel model(codec.encode(pattern(16, 24, 2.0)));
  for (SamplingMethod m :
       {SamplingMethod::sdedit, SamplingMethod::hfs, SamplingMethod::nc_sdedit}) {
    SamplerInput in;
    in.image = ref;
    in.mask = Image(16, 24, 1, 0.0f);
    const SampleResult r = sample(codec, model, in, {.method = m, .blend_until_step = 30});
    EXPECT_LE(max_abs_diff(r.image, ref), 1e-5) << method_name(m);
  }
}

TEST(Sampler, PixelsOutsideTheMaskEqualTheReference) {
  const Image ref = pattern(16, 32, 0.0);
  const Image target_image = pattern(16, 32, 2.0);
  Image mask(16, 32, 1, 0.0f);
  for (int y = 0; y < 16; ++y)
    for (int x = 16; x < 32; ++x) mask.at(y, x) = 1.0f;
  for (int f : {1, 2}) {
    const PixelCodec codec({.downsample = f});
    const TargetModel model(codec.encode(target_image));
    SamplerInput in;
    in.image = ref;
    in.mask = mask;
    const SampleResult r =
        sample(codec, model, in, {.method = SamplingMethod::sdedit, .blend_until_step = 30});
    const Image ref_rt = codec.decode(codec.encode(ref));
    const Image target_rt = codec.decode(codec.encode(target_image));
    // Away from the mask edge (the codec's bilinear upsampling spans one latent pixel).
    EXPECT_LE(max_abs_diff(r.image, ref_rt, 0, 16 - 2 * f), 1e-5) << "factor " << f;
    EXPECT_LE(max_abs_diff(r.image, target_rt, 16 + 2 * f, 32), 1e-5) << "factor " << f;
    EXPECT_GT(max_abs_diff(r.image, ref_rt, 16 + 2 * f, 32), 0.3);
  }
}

TEST(Sampler, BlendingStopsAfterTheConfiguredStep) {
  const PixelCodec codec;
  const Image ref = pattern(16, 16, 0.0);
  const TargetModel model(codec.encode(pattern(16, 16, 2.0)));
  SamplerInput in;
  in.image = ref;
  in.mask = Image(16, 16, 1, 0.0f);
  // Blending through step 25 of 29 leaves steps 26…29 free: the result drifts off the reference.
  const SampleResult r = sample(codec, model, in, {.method = SamplingMethod::sdedit});
  EXPECT_GT(max_abs_diff(r.image, ref), 1e-2);
}

TEST(Sampler, GridReferenceHalfIsAlwaysTheNoisedReference) {
  const PixelCodec codec;
  const Image ref = pattern(16, 24, 0.0);
  const Image cur = pattern(16, 24, 1.0);
  const Latent z_ref_left = codec.encode(ref);
  for (bool fresh : {false, true}) {
    SpyModel spy;
    SamplerInput in;
    in.image = cur;
    in.reference = ref;
    in.depth = Image(16, 24, 1, 0.25f);
    in.reference_depth = Image(16, 24, 1, 0.75f);
    const SampleResult r = sample(codec, spy, in, {.fresh_noise = fresh});
    EXPECT_EQ(r.image.height(), 16);
    EXPECT_EQ(r.image.width(), 24);
    ASSERT_EQ(spy.calls.size(), 29u);
    std::vector<Latent> eps;
    for (const auto& call : spy.calls) {
      EXPECT_EQ(call.x_t.width(), 48);
      EXPECT_EQ(call.cond.layout.columns, 2);
      ASSERT_TRUE(call.cond.depth.has_value());
      EXPECT_EQ(call.cond.depth->width(), 48);
      EXPECT_EQ(call.cond.depth->at(3, 5), 0.75f);
      EXPECT_EQ(call.cond.depth->at(3, 30), 0.25f);
      // The noise implied by the left half: ε = (left − (1 − σ) z_ref) / σ.
      const Latent left = crop_columns(call.x_t, 0, 24);
      eps.push_back((1.0 / call.sigma) * (left - (1.0 - call.sigma) * z_ref_left));
    }
    for (std::size_t k = 1; k < eps.size(); ++k) {
      const double d = rmse(eps[k], eps[0]);
      const double spread = rmse(eps[k], Latent(16, 24, 3));
      if (fresh) {
        EXPECT_NEAR(spread, 1.0, 0.1) << k;  // a standard normal draw …
        EXPECT_GT(d, 1.2) << k;              // … independent of the start noise (√2)
      } else {
        EXPECT_LT(d, 1e-4) << k;  // exactly the start noise, reset every step
      }
    }
  }
}

// What a model returns on the grid's reference half is not used: the sampler puts the exact
// velocity toward the encoded reference there (sampler.hpp).
class LeftHalfGarbage final : public VelocityModel {
 public:
  [[nodiscard]] Latent velocity(const Latent& x_t, double sigma,
                                const Conditioning& cond) const override {
    Latent v = (0.5 / sigma) * x_t;
    if (cond.layout.columns == 2) {
      for (int y = 0; y < v.height(); ++y) {
        for (int x = 0; x < v.width() / 2; ++x) v.at(y, x, 1) = 1e6f * static_cast<float>(x + y);
      }
    }
    return v;
  }
};

TEST(Sampler, GridReferenceHalfVelocityIsTheExactOne) {
  const PixelCodec codec;
  SamplerInput in;
  in.image = pattern(16, 24, 1.0);
  in.reference = pattern(16, 24, 0.0);
  in.depth = Image(16, 24, 1, 0.25f);
  in.reference_depth = Image(16, 24, 1, 0.75f);
  SpyModel spy;
  const SampleResult a = sample(codec, spy, in, {});
  const LeftHalfGarbage garbage;
  const SampleResult b = sample(codec, garbage, in, {});
  EXPECT_EQ(max_abs_diff(a.image, b.image), 0.0);
}

TEST(Sampler, SwapFollowsStepsBelowNMinusTStop) {
  // With the start noise reused, the spy's inputs let the test replay each step: the Euler step
  // from call k − 1 (v = 0.5 x/σ), then, iff step i < N − t_stop, z ← G*z + (δ − G)*z̃ with
  // z̃ = (1 − σ_{i+1}) z_ref + σ_{i+1} ε. The model sees the result at call k.
  const PixelCodec codec;
  const Image ref = pattern(32, 32, 0.0);
  const Latent z_ref = codec.encode(ref);
  for (SamplingMethod method : {SamplingMethod::hfs, SamplingMethod::nc_sdedit}) {
    SpyModel spy;
    SamplerInput in;
    in.image = ref;
    const SamplerOptions o{.method = method, .fresh_noise = false};
    (void)sample(codec, spy, in, o);
    const int start = start_index(o.steps, o.strength);
    ASSERT_EQ(start, 1);
    const auto& first = spy.calls.front();
    const Latent eps0 = (1.0 / first.sigma) * (first.x_t - (1.0 - first.sigma) * z_ref);
    const GaussianFilter g(32, 32, 3, scale_sigma_to_latent(4.0, 32));
    int swapped = 0;
    for (std::size_t k = 1; k < spy.calls.size(); ++k) {
      const auto& prev = spy.calls[k - 1];
      const auto& c = spy.calls[k];
      const int step = start + static_cast<int>(k) - 1;
      const Latent euler = prev.x_t + ((c.sigma - prev.sigma) * 0.5 / prev.sigma) * prev.x_t;
      const Latent tilde = noised(z_ref, eps0, c.sigma);
      const Latent swap = method == SamplingMethod::hfs ? g.lowpass(euler) + g.highpass(tilde)
                                                        : g.lowpass(tilde) + g.highpass(euler);
      const bool expect_swap = step < o.steps - o.swap_until;
      EXPECT_LT(rmse(c.x_t, expect_swap ? swap : euler), 1e-5) << "step " << step;
      EXPECT_GT(rmse(c.x_t, expect_swap ? euler : swap), 1e-3) << "step " << step;
      swapped += expect_swap;
    }
    EXPECT_EQ(swapped, 11);  // steps 1 … 11 (t = 29 … 19 > t_stop = 18)
  }
}

TEST(Sampler, SameSeedSameResult) {
  const PixelCodec codec;
  SpyModel spy;
  SamplerInput in;
  in.image = pattern(16, 16, 0.0);
  in.mask = Image(16, 16, 1, 1.0f);
  const SampleResult a = sample(codec, spy, in, {.seed = 42});
  const SampleResult b = sample(codec, spy, in, {.seed = 42});
  const SampleResult c = sample(codec, spy, in, {.seed = 43});
  EXPECT_EQ(a.image, b.image);
  EXPECT_EQ(a.latent, b.latent);
  EXPECT_NE(a.image, c.image);
  EXPECT_GT(max_abs_diff(a.image, c.image), 1e-3);
}

TEST(Sampler, CallbackSeesEveryStepAndCanCancel) {
  const PixelCodec codec;
  SpyModel spy;
  SamplerInput in;
  in.image = pattern(16, 16, 0.0);
  std::vector<StepInfo> seen;
  std::vector<int> steps;
  double last_sigma_next = -1.0;
  const SampleResult r = sample(codec, spy, in, {.strength = 0.4}, [&](const StepInfo& s) {
    steps.push_back(s.step);
    EXPECT_GT(s.sigma, s.sigma_next);
    EXPECT_EQ(s.steps, 30);
    EXPECT_EQ(s.latent.width(), 16);
    EXPECT_EQ(s.x0_estimate.width(), 16);
    last_sigma_next = s.sigma_next;
    return true;
  });
  ASSERT_EQ(steps.size(), 12u);  // start index 18 … 29
  EXPECT_EQ(steps.front(), 18);
  EXPECT_EQ(steps.back(), 29);
  EXPECT_EQ(last_sigma_next, 0.0);
  EXPECT_FALSE(r.cancelled);
  EXPECT_EQ(r.steps_run, 12);

  spy.calls.clear();
  const SampleResult c =
      sample(codec, spy, in, {.strength = 0.4}, [](const StepInfo& s) { return s.step < 20; });
  EXPECT_TRUE(c.cancelled);
  EXPECT_EQ(c.steps_run, 3);  // steps 18, 19, 20
  EXPECT_EQ(spy.calls.size(), 3u);
  EXPECT_EQ(c.image.width(), 16);
}

TEST(Sampler, MethodNames) {
  EXPECT_EQ(parse_method("hfs"), SamplingMethod::hfs);
  EXPECT_EQ(parse_method("nc-sdedit"), SamplingMethod::nc_sdedit);
  EXPECT_EQ(parse_method(method_name(SamplingMethod::sdedit)), SamplingMethod::sdedit);
  EXPECT_THROW((void)parse_method("ddim"), InputError);
}

// The colour fix keeps the reference's low frequencies under the sampled high ones: the run with it
// equals the run without it with its latent's low-pass replaced (a cross-check through the
// filter), and a change of colour alone — a constant, all low frequency — is undone.
TEST(Sampler, ColourFixKeepsTheReferenceBelowItsSigma) {
  const PixelCodec codec;
  SamplerInput in;
  in.image = pattern(32, 32, 0.0);
  Image shifted = pattern(32, 32, 1.0);
  for (float& v : shifted.data()) v = std::clamp(v + 0.05f, 0.0f, 1.0f);
  const TargetModel model(codec.encode(shifted));
  SamplerOptions o{.steps = 10, .strength = 0.6, .method = SamplingMethod::sdedit};
  const SampleResult plain = sample(codec, model, in, o);
  o.color_fix_sigma = 2.0;
  o.filter_reference_height = 32;  // σ = 2 latent pixels at this size
  const SampleResult fixed = sample(codec, model, in, o);
  const GaussianFilter g(32, 32, 3, 2.0);
  const Latent expected = g.lowpass(codec.encode(in.image)) + g.highpass(plain.latent);
  EXPECT_LT(max_abs_diff(fixed.image, codec.decode(expected)), 1e-5);
  EXPECT_GT(max_abs_diff(fixed.image, plain.image), 0.02);

  Image brighter = in.image;
  for (float& v : brighter.data()) v += 0.1f;
  const TargetModel shift(codec.encode(brighter));
  const SampleResult undone = sample(codec, shift, in, o);
  EXPECT_LT(max_abs_diff(undone.image, in.image), 1e-5);
  o.color_fix_sigma = 0.0;
  EXPECT_GT(max_abs_diff(sample(codec, shift, in, o).image, in.image), 0.09);
}

TEST(Sampler, BadInput) {
  const PixelCodec codec;
  SpyModel spy;
  SamplerInput in;
  in.image = pattern(16, 16, 0.0);
  const auto run = [&](const SamplerInput& i, const SamplerOptions& o) {
    return sample(codec, spy, i, o);
  };
  EXPECT_THROW((void)run(in, {.steps = 0}), InputError);
  EXPECT_THROW((void)run(in, {.strength = 0.0}), InputError);
  EXPECT_THROW((void)run(in, {.strength = 1.5}), InputError);
  EXPECT_THROW((void)run(in, {.strength = -0.2}), InputError);
  EXPECT_THROW((void)run(in, {.filter_sigma = 0.0}), InputError);
  EXPECT_THROW((void)run(in, {.filter_sigma = -4.0}), InputError);
  EXPECT_THROW((void)run(in, {.color_fix_sigma = -1.0}), InputError);
  EXPECT_THROW((void)run(in, {.color_fix_sigma = std::nan("")}), InputError);
  SamplerInput bad = in;
  bad.mask = Image(16, 17, 1);
  EXPECT_THROW((void)run(bad, {}), InputError);
  bad.mask = Image(16, 16, 3);
  EXPECT_THROW((void)run(bad, {}), InputError);
  bad = in;
  bad.reference = Image(16, 8, 3);
  EXPECT_THROW((void)run(bad, {}), InputError);
  bad = in;
  bad.reference = in.image;
  bad.depth = Image(16, 16, 1);
  EXPECT_THROW((void)run(bad, {}), InputError);  // depth for one view of the grid only
  bad = in;
  bad.image = Image(16, 16, 1);
  EXPECT_THROW((void)run(bad, {}), InputError);
  const PixelCodec half({.downsample = 2});
  SamplerInput odd;
  odd.image = pattern(15, 16, 0.0);
  EXPECT_THROW((void)sample(half, spy, odd, {}), InputError);
  const WrongShapeModel wrong;
  EXPECT_THROW((void)sample(codec, wrong, in, {}), BackendError);
}

}  // namespace
}  // namespace e3d
