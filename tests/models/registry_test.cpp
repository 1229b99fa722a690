#include "models/registry.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "core/error.hpp"
#include "diffusion/schedule.hpp"
#include "models/luminance_relief.hpp"

namespace e3d {
namespace {

Image test_image(int h, int w) {
  Image im(h, w, 3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        im.at(y, x, c) = static_cast<float>(0.5 + 0.4 * std::sin(0.7 * x + 0.3 * y + 2.0 * c));
      }
    }
  }
  return im;
}

TEST(Registry, UnknownNameListsValidNames) {
  try {
    (void)make_backend("flux-dev", {});
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("builtin"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("flux-dev"), std::string::npos) << e.what();
  }
  EXPECT_EQ(backend_names(), (std::vector<std::string>{"builtin", "remote"}));
}

TEST(Registry, BuiltinNeedsExemplars) {
  EXPECT_THROW((void)make_backend("builtin", {}), InputError);
  BackendConfig tiny;
  tiny.exemplars = {Image(4, 4, 3, 0.5f)};  // smaller than a 7×7 patch
  EXPECT_THROW((void)make_backend("builtin", tiny), InputError);
}

// The built-in defaults: start at i = 15 and swap after exactly the first 12 executed steps.
TEST(Registry, BuiltinDefaultsSwapTheFirstTwelveExecutedSteps) {
  const SamplerOptions o = builtin_sampler_defaults();
  EXPECT_FALSE(o.time_shift);
  EXPECT_EQ(o.method, SamplingMethod::hfs);
  const int start = start_index(o.steps, o.strength);
  EXPECT_EQ(start, 15);
  int swaps = 0;
  for (int i = start; i < o.steps; ++i) swaps += (o.steps - i > o.swap_until) ? 1 : 0;
  EXPECT_EQ(swaps, 12);
  const FluxSchedule schedule(512, 512, {o.steps, o.time_shift});
  EXPECT_DOUBLE_EQ(schedule.sigma(start), 0.5);
}

TEST(Registry, BuiltinBackendRunsTheSampler) {
  BackendConfig config;
  const Image input = test_image(32, 32);
  config.self_exemplar_source = input;
  config.exemplars = {test_image(20, 24)};
  const Backend b = make_backend("builtin", config);
  ASSERT_TRUE(b.codec && b.velocity);
  SamplerOptions o = b.defaults;
  o.steps = 6;
  SamplerInput in;
  in.image = input;
  int calls = 0;
  const SampleResult r = sample(*b.codec, *b.velocity, in, o, [&](const StepInfo&) {
    ++calls;
    return true;
  });
  EXPECT_EQ(calls, 3);
  ASSERT_EQ(r.image.height(), 32);
  ASSERT_EQ(r.image.width(), 32);
  double err = 0.0;
  for (std::size_t i = 0; i < r.image.data().size(); ++i) {
    ASSERT_TRUE(std::isfinite(r.image.data()[i]));
    err += std::abs(r.image.data()[i] - input.data()[i]);
  }
  // Strength 0.5 on a clean image: the content is kept (mean abs change well below the range).
  EXPECT_LT(err / static_cast<double>(r.image.data().size()), 0.1);
}

// The builtin backend's normal predictor is the luminance relief one with its default options:
// on the same input it gives exactly what a LuminanceReliefPredictor() gives, and a bright blob
// comes out as a bump (not a flat or empty map).
TEST(Registry, BuiltinNormalsAreLuminanceRelief) {
  BackendConfig config;
  config.self_exemplar_source = test_image(32, 32);
  const Backend b = make_backend("builtin", config);
  ASSERT_NE(b.normals, nullptr);
  const auto* relief = dynamic_cast<const LuminanceReliefPredictor*>(b.normals.get());
  ASSERT_NE(relief, nullptr);
  EXPECT_EQ(relief->options().strength, LuminanceReliefOptions{}.strength);
  Image rgb(40, 40, 3, 0.2f);
  for (int y = 16; y < 24; ++y) {
    for (int x = 16; x < 24; ++x) {
      for (int c = 0; c < 3; ++c) rgb.at(y, x, c) = 0.9f;
    }
  }
  const Image fg(40, 40, 1, 1.0f);
  const Image n = b.normals->predict(rgb, fg);
  EXPECT_EQ(n, LuminanceReliefPredictor().predict(rgb, fg));
  EXPECT_GT(n.at(20, 24, 0), 0.2f);   // right edge of the bright square tilts right
  EXPECT_LT(n.at(20, 15, 0), -0.2f);  // left edge tilts left
}

}  // namespace
}  // namespace e3d
