// The backend registry and the four backends (backends/): names, refusals, the built-in
// backend's models, and the identity and reference backends' exact targets.
#include "backends/registry.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>

#include "../camera_fixture.hpp"
#include "core/error.hpp"
#include "core/image_ops.hpp"
#include "core/primitives.hpp"
#include "diffusion/schedule.hpp"
#include "models/builtin_prior.hpp"
#include "models/luminance_relief.hpp"
#include "models/pixel_codec.hpp"
#include "render/gbuffer.hpp"

namespace e3d {
namespace {

Image test_image(int h, int w, double phase = 0.0) {
  Image im(h, w, 3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        im.at(y, x, c) = static_cast<float>(0.5 + 0.4 * std::sin(0.7 * x + 0.3 * y + 2.0 * c + phase));
      }
    }
  }
  return im;
}

ViewContext view_of(const Image& im) {
  ViewContext v;
  v.image = im;
  return v;
}

double max_abs_diff(const Image& a, const Image& b) {
  double m = 0.0;
  for (std::size_t i = 0; i < a.data().size(); ++i) {
    m = std::max(m, static_cast<double>(std::abs(a.data()[i] - b.data()[i])));
  }
  return m;
}

TEST(Registry, UnknownNameListsValidNames) {
  try {
    (void)make_backend("flux-dev", {});
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("builtin"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("flux-dev"), std::string::npos) << e.what();
  }
  EXPECT_EQ(backend_names(),
            (std::vector<std::string>{"builtin", "remote", "identity", "reference"}));
  EXPECT_EQ(backend_choices(), "builtin|remote|identity|reference");
  for (const char* n : {"builtin", "identity"}) {
    EXPECT_EQ(make_backend(n, {})->name(), n);
  }
}

TEST(Registry, BuiltinNeedsExemplars) {
  BackendConfig none;
  none.self_exemplars = false;
  EXPECT_THROW((void)make_backend("builtin", none), InputError);
  BackendConfig tiny;
  tiny.self_exemplars = false;
  tiny.exemplars = {Image(4, 4, 3, 0.5f)};  // smaller than a 7×7 patch
  const std::unique_ptr<Backend> b = make_backend("builtin", tiny);
  EXPECT_THROW((void)b->velocity_for(view_of(test_image(32, 32))), InputError);
}

TEST(Registry, ReferenceNeedsItsModel) {
  try {
    (void)make_backend("reference", {});
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("--reference"), std::string::npos) << e.what();
  }
  BackendConfig c;
  c.reference_mesh = std::make_shared<const Mesh>(make_icosphere(2));
  const std::unique_ptr<Backend> b = make_backend("reference", c);
  // A 2D image has no camera: nothing to render the reference from.
  EXPECT_THROW((void)b->velocity_for(view_of(test_image(32, 32))), InputError);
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
  EXPECT_EQ(swap_until_for_share(o.steps, o.strength), o.swap_until);
  const FluxSchedule schedule(512, 512, {o.steps, o.time_shift});
  EXPECT_DOUBLE_EQ(schedule.sigma(start), 0.5);
}

// The colour fix is the built-in prior's (registry.hpp): identity and reference, which share the
// built-in schedule, must deliver their exact velocity's result unchanged.
TEST(Registry, OnlyTheBuiltinPriorFixesColour) {
  BackendConfig config;
  config.exemplars = {test_image(20, 24)};
  EXPECT_GT(make_backend("builtin", config)->sampler_defaults().color_fix_sigma, 0.0);
  EXPECT_EQ(builtin_prior_sampler_defaults().color_fix_sigma,
            make_backend("builtin", config)->sampler_defaults().color_fix_sigma);
  EXPECT_EQ(make_backend("identity", config)->sampler_defaults().color_fix_sigma, 0.0);
  EXPECT_EQ(builtin_sampler_defaults().color_fix_sigma, 0.0);
}

TEST(Registry, BuiltinBackendRunsTheSampler) {
  BackendConfig config;
  const Image input = test_image(32, 32);
  config.exemplars = {test_image(20, 24)};
  const std::unique_ptr<Backend> b = make_backend("builtin", config);
  SamplerOptions o = b->sampler_defaults();
  o.steps = 6;
  SamplerInput in;
  in.image = input;
  int calls = 0;
  const SampleResult r =
      sample(b->codec(), *b->velocity_for(view_of(input)), in, o, [&](const StepInfo&) {
        ++calls;
        return true;
      });
  // Strength 0.5 of 6 steps: start index int(6 − 3) = 3, so steps 3, 4, 5 run.
  EXPECT_EQ(calls, 3);
  ASSERT_EQ(r.image.height(), 32);
  ASSERT_EQ(r.image.width(), 32);
  // Cross-check, the same run built by hand from what the backend's header says it is: a pixel
  // codec at full resolution and make_builtin_prior over the exemplar and the view image's
  // self-exemplars (½, ¼, ⅛) with builtin_patch_defaults(). Same seed and options: the same bytes.
  const PixelCodec codec(PixelCodecOptions{1});
  PriorImages images;
  images.exemplars = config.exemplars;
  images.self_exemplar_source = input;
  const std::unique_ptr<PatchPriorVelocity> prior =
      make_builtin_prior(codec, images, builtin_patch_defaults());
  const SampleResult by_hand = sample(codec, *prior, in, o);
  EXPECT_EQ(r.image, by_hand.image);
  double err = 0.0;
  for (std::size_t i = 0; i < r.image.data().size(); ++i) {
    ASSERT_TRUE(std::isfinite(r.image.data()[i]));
    err += std::abs(r.image.data()[i] - input.data()[i]);
  }
  // Strength 0.5 on a clean image: the content is kept (mean abs change well below the range)
  // but changed (the prior is not the identity).
  EXPECT_LT(err / static_cast<double>(r.image.data().size()), 0.1);
  EXPECT_GT(err / static_cast<double>(r.image.data().size()), 1e-4);
}

// A prior whose every patch is the constant c (one constant exemplar, no self-exemplars): the
// posterior mean E[x0 | x_t] is c at every σ and every pixel, whatever x_t (a weighted mean of
// equal patches), so each step's x̂0 is the codec's 2c − 1, and the last Euler step, to σ = 0,
// lands on x̂0 (z − σ·(z − x̂0)/σ): the output is c everywhere, whatever the input image.
TEST(Registry, BuiltinWithAConstantExemplarReturnsThatConstant) {
  const float c = 0.3f;
  BackendConfig config;
  config.self_exemplars = false;
  config.exemplars = {Image(20, 24, 3, c)};
  const std::unique_ptr<Backend> b = make_backend("builtin", config);
  const Image input = test_image(32, 32);
  SamplerOptions o = b->sampler_defaults();
  o.steps = 6;
  o.color_fix_sigma = 0.0;  // the prior's own result (the fix would bring back the input's colour)
  SamplerInput in;
  in.image = input;
  double worst_x0 = 0.0;
  int calls = 0;
  const SampleResult r =
      sample(b->codec(), *b->velocity_for(view_of(input)), in, o, [&](const StepInfo& s) {
        ++calls;
        for (const float v : s.x0_estimate.data()) {
          worst_x0 = std::max(worst_x0, static_cast<double>(std::abs(v - (2.0f * c - 1.0f))));
        }
        return true;
      });
  EXPECT_EQ(calls, 3);
  EXPECT_LE(worst_x0, 1e-5);
  EXPECT_LE(max_abs_diff(r.image, Image(32, 32, 3, c)), 1e-5);
}

// The builtin backend's normals are the luminance relief predictor's with the config's options:
// exactly what a LuminanceReliefPredictor with those options gives, and a bright blob comes out
// as a bump (not a flat or empty map).
TEST(Registry, BuiltinNormalsAreLuminanceRelief) {
  BackendConfig config;
  config.relief.strength = 6.0;
  const std::unique_ptr<Backend> b = make_backend("builtin", config);
  Image rgb(40, 40, 3, 0.2f);
  for (int y = 16; y < 24; ++y) {
    for (int x = 16; x < 24; ++x) {
      for (int c = 0; c < 3; ++c) rgb.at(y, x, c) = 0.9f;
    }
  }
  const Image fg(40, 40, 1, 1.0f);
  const Image n = b->predict_normals(rgb, fg, view_of(rgb));
  EXPECT_EQ(n, LuminanceReliefPredictor(config.relief).predict(rgb, fg));
  EXPECT_NE(n, LuminanceReliefPredictor().predict(rgb, fg));  // the option arrived
  EXPECT_GT(n.at(20, 24, 0), 0.2f);   // right edge of the bright square tilts right
  EXPECT_LT(n.at(20, 15, 0), -0.2f);  // left edge tilts left
}

// Identity: the sampler returns its input (pixel codec round trip: float rounding), with and
// without the two-view grid, with HFS and a mask; its normals are the render's own.
TEST(Registry, IdentityReturnsTheInputAndTheRenderedNormals) {
  const std::unique_ptr<Backend> b = make_backend("identity", {});
  const Image im = test_image(32, 32, 0.3);
  for (const bool grid : {false, true}) {
    SamplerInput in;
    in.image = im;
    ViewContext v = view_of(im);
    if (grid) {
      in.reference = test_image(32, 32, 2.0);
      v.reference = in.reference;
      Image mask(32, 32, 1, 0.0f);
      for (int y = 4; y < 20; ++y) {
        for (int x = 4; x < 28; ++x) mask.at(y, x) = 1.0f;
      }
      in.mask = mask;
    }
    SamplerOptions o = b->sampler_defaults();
    o.seed = 5;
    const SampleResult r = sample(b->codec(), *b->velocity_for(v), in, o);
    EXPECT_LE(max_abs_diff(r.image, im), 2e-6) << "grid " << grid;
  }
  // Normals: the render's normal layer on the foreground.
  const Mesh sphere = make_icosphere(3);
  const Camera cam = testing_fixture::make_camera(20, 10, 48, 0.6);
  const GBuffer g = render_gbuffer(sphere, cam);
  ViewContext v = view_of(over_white(g.color));
  v.camera = cam;
  v.render = &g;
  const Image n = b->predict_normals(v.image, g.foreground, v);
  for (std::size_t i = 0; i < g.foreground.data().size(); ++i) {
    if (g.foreground.data()[i] <= 0.5f) continue;
    for (int c = 0; c < 3; ++c) ASSERT_EQ(n.data()[3 * i + c], g.normal.data()[3 * i + c]);
  }
}

// Reference: the velocity's target is the reference model's render from the view's camera, and
// its normals are the reference's rendered normals — not the current mesh's (the two differ).
TEST(Registry, ReferenceTargetsTheReferenceRenderFromTheSameCamera) {
  Mesh hq = make_icosphere(4);
  for (std::size_t i = 0; i < hq.positions.size(); ++i) {
    hq.colors.push_back(Eigen::Vector3f(0.5f + 0.4f * hq.positions[i].x(), 0.3f,
                                        0.5f - 0.4f * hq.positions[i].y()));
  }
  Mesh lq = make_icosphere(1);  // a coarse copy: other normals, no colour
  BackendConfig c;
  c.reference_mesh = std::make_shared<const Mesh>(hq);
  const std::unique_ptr<Backend> b = make_backend("reference", c);
  const Camera cam = testing_fixture::make_camera(30, 15, 32, 0.6);
  const GBuffer g = render_gbuffer(lq, cam);
  ViewContext v = view_of(over_white(g.color));
  v.camera = cam;
  v.render = &g;
  SamplerInput in;
  in.image = v.image;
  SamplerOptions o = b->sampler_defaults();
  const SampleResult r = sample(b->codec(), *b->velocity_for(v), in, o);
  RenderOptions ro;
  ro.supersample = true;
  const GBuffer hg = render_gbuffer(hq, cam, ro);
  const Image want = over_white(hg.color);
  EXPECT_LE(max_abs_diff(r.image, want), 2e-6);
  EXPECT_GT(max_abs_diff(r.image, v.image), 0.1);  // it did move away from the LQ render
  // One pixel's shift of the camera: a different target, far from this one.
  Camera shifted = cam;
  shifted.yaw_deg += 360.0 / (2.0 * 3.14159265 * 0.5 * 32 / (2 * 0.6));  // ~1 px at the rim
  const Image other = over_white(render_gbuffer(hq, shifted, ro).color);
  EXPECT_GT(max_abs_diff(r.image, other), 1e-2);
  const Image n = b->predict_normals(r.image, g.foreground, v);
  double worst = 0.0, lq_diff = 0.0;
  for (std::size_t i = 0; i < hg.foreground.data().size(); ++i) {
    if (hg.foreground.data()[i] <= 0.5f) continue;
    for (int ch = 0; ch < 3; ++ch) {
      worst = std::max(worst, static_cast<double>(std::abs(n.data()[3 * i + ch] -
                                                           hg.normal.data()[3 * i + ch])));
      if (g.foreground.data()[i] > 0.5f) {
        lq_diff = std::max(lq_diff, static_cast<double>(std::abs(n.data()[3 * i + ch] -
                                                                 g.normal.data()[3 * i + ch])));
      }
    }
  }
  EXPECT_EQ(worst, 0.0);
  EXPECT_GT(lq_diff, 0.05);  // the coarse mesh's normals are not what it returns
}

}  // namespace
}  // namespace e3d
