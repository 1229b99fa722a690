#include "eval/degrade.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <random>
#include <vector>

#include "core/error.hpp"
#include "core/primitives.hpp"

namespace e3d {
namespace {

Image random_image(int h, int w, int c, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Image img(h, w, c);
  for (float& v : img.data()) v = u(rng);
  return img;
}

float max_abs_diff(const Image& a, const Image& b) {
  float m = 0.0f;
  for (std::size_t i = 0; i < a.data().size(); ++i) {
    m = std::max(m, std::abs(a.data()[i] - b.data()[i]));
  }
  return m;
}

// Reference: direct separable convolution with the kernel of the header (sampled Gaussian,
// radius ceil(4σ), normalised) and each axis extended by its wrap mode as glTF samples it.
int wrap_index(int i, int n, WrapMode mode) {
  switch (mode) {
    case WrapMode::kRepeat:
      return ((i % n) + n) % n;
    case WrapMode::kClamp:
      return std::clamp(i, 0, n - 1);
    case WrapMode::kMirror: {
      const int m = ((i % (2 * n)) + 2 * n) % (2 * n);
      return m < n ? m : 2 * n - 1 - m;
    }
  }
  return 0;
}

Image reference_blur(const Image& in, double sigma, WrapMode wu, WrapMode wv) {
  const int r = static_cast<int>(std::ceil(4.0 * sigma));
  std::vector<double> k(static_cast<std::size_t>(2 * r + 1));
  double sum = 0.0;
  for (int i = -r; i <= r; ++i) {
    sum += k[static_cast<std::size_t>(i + r)] = std::exp(-0.5 * i * i / (sigma * sigma));
  }
  for (double& v : k) v /= sum;
  const int h = in.height(), w = in.width(), c = in.channels();
  Image tmp(h, w, c), out(h, w, c);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int ch = 0; ch < c; ++ch) {
        double acc = 0.0;
        for (int i = -r; i <= r; ++i) {
          acc += k[static_cast<std::size_t>(i + r)] * in.at(y, wrap_index(x + i, w, wu), ch);
        }
        tmp.at(y, x, ch) = static_cast<float>(acc);
      }
    }
  }
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int ch = 0; ch < c; ++ch) {
        double acc = 0.0;
        for (int i = -r; i <= r; ++i) {
          acc += k[static_cast<std::size_t>(i + r)] * tmp.at(wrap_index(y + i, h, wv), x, ch);
        }
        out.at(y, x, ch) = static_cast<float>(acc);
      }
    }
  }
  return out;
}

constexpr WrapMode kModes[] = {WrapMode::kRepeat, WrapMode::kClamp, WrapMode::kMirror};

TEST(BlurTexture, ConstantImageStaysConstant) {
  for (const WrapMode wu : kModes) {
    for (const WrapMode wv : kModes) {
      Image img(37, 53, 4);
      for (int y = 0; y < img.height(); ++y) {
        for (int x = 0; x < img.width(); ++x) {
          img.at(y, x, 0) = 0.25f;
          img.at(y, x, 1) = 0.5f;
          img.at(y, x, 2) = 0.75f;
          img.at(y, x, 3) = 1.0f;
        }
      }
      const Image out = blur_texture(img, 8.0, wu, wv);
      ASSERT_EQ(out.height(), 37);
      ASSERT_EQ(out.width(), 53);
      ASSERT_EQ(out.channels(), 4);
      EXPECT_LT(max_abs_diff(out, img), 1e-5f) << to_string(wu) << " " << to_string(wv);
    }
  }
}

TEST(BlurTexture, ImpulseSumsToOneWithVarianceSigmaSquared) {
  for (const double sigma : {2.5, 8.0}) {
    for (const WrapMode mode : kModes) {
      Image img(129, 131, 1, 0.0f);
      const int cy = 64, cx = 65;
      img.at(cy, cx) = 1.0f;
      const Image out = blur_texture(img, sigma, mode, mode);
      double sum = 0.0, mx = 0.0, my = 0.0;
      for (int y = 0; y < out.height(); ++y) {
        for (int x = 0; x < out.width(); ++x) {
          sum += out.at(y, x);
          mx += out.at(y, x) * x;
          my += out.at(y, x) * y;
        }
      }
      mx /= sum;
      my /= sum;
      double vx = 0.0, vy = 0.0, cxy = 0.0;
      for (int y = 0; y < out.height(); ++y) {
        for (int x = 0; x < out.width(); ++x) {
          vx += out.at(y, x) * (x - mx) * (x - mx);
          vy += out.at(y, x) * (y - my) * (y - my);
          cxy += out.at(y, x) * (x - mx) * (y - my);
        }
      }
      vx /= sum;
      vy /= sum;
      cxy /= sum;
      EXPECT_NEAR(sum, 1.0, 1e-4) << sigma;
      EXPECT_NEAR(mx, cx, 1e-3);
      EXPECT_NEAR(my, cy, 1e-3);
      EXPECT_NEAR(vx, sigma * sigma, 0.01 * sigma * sigma) << sigma << " " << to_string(mode);
      EXPECT_NEAR(vy, sigma * sigma, 0.01 * sigma * sigma) << sigma << " " << to_string(mode);
      EXPECT_NEAR(cxy, 0.0, 1e-3);
    }
  }
}

TEST(BlurTexture, MatchesDirectConvolutionForEveryWrapPair) {
  // σ = 7 on a 23×17 image: the kernel (radius 28) is wider than the image on both axes, so
  // the padding has to wrap or reflect more than once.
  const Image img = random_image(17, 23, 3, 7);
  for (const WrapMode wu : kModes) {
    for (const WrapMode wv : kModes) {
      const Image out = blur_texture(img, 7.0, wu, wv);
      EXPECT_LT(max_abs_diff(out, reference_blur(img, 7.0, wu, wv)), 1e-5f)
          << to_string(wu) << " " << to_string(wv);
    }
  }
  const Image big = random_image(40, 60, 4, 3);
  EXPECT_LT(max_abs_diff(blur_texture(big, 1.3, WrapMode::kMirror, WrapMode::kRepeat),
                         reference_blur(big, 1.3, WrapMode::kMirror, WrapMode::kRepeat)),
            1e-5f);
}

TEST(BlurTexture, RepeatKeepsAPeriodicTexturePeriodic) {
  const int w = 64, h = 48;
  const double sigma = 8.0;
  // One period of a sine across the width: circular convolution with a Gaussian scales it by
  // exp(−2π²σ²/W²) (0.7346 here) and moves nothing.
  Image img(h, w, 1);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      img.at(y, x) = 0.5f + 0.4f * static_cast<float>(std::sin(2.0 * std::numbers::pi * x / w));
    }
  }
  const Image out = blur_texture(img, sigma, WrapMode::kRepeat, WrapMode::kRepeat);
  const double gain =
      std::exp(-2.0 * std::numbers::pi * std::numbers::pi * sigma * sigma / (w * w));
  for (int y = 0; y < h; y += 7) {
    for (int x = 0; x < w; ++x) {
      const double expected = 0.5 + 0.4 * gain * std::sin(2.0 * std::numbers::pi * x / w);
      EXPECT_NEAR(out.at(y, x), expected, 2e-3) << x;
    }
  }
  // Shifting a periodic texture commutes with the blur, and the seam between the last and the
  // first column is no larger a step than any other column pair.
  const Image rnd = random_image(h, w, 3, 11);
  Image shifted(h, w, 3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) shifted.at((y + 5) % h, (x + 17) % w, c) = rnd.at(y, x, c);
    }
  }
  const Image a = blur_texture(rnd, 3.0, WrapMode::kRepeat, WrapMode::kRepeat);
  const Image b = blur_texture(shifted, 3.0, WrapMode::kRepeat, WrapMode::kRepeat);
  float worst = 0.0f, seam = 0.0f, interior = 0.0f;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        worst = std::max(worst, std::abs(b.at((y + 5) % h, (x + 17) % w, c) - a.at(y, x, c)));
        const float step = std::abs(a.at(y, (x + 1) % w, c) - a.at(y, x, c));
        (x == w - 1 ? seam : interior) = std::max(x == w - 1 ? seam : interior, step);
      }
    }
  }
  EXPECT_LT(worst, 1e-5f);
  EXPECT_LE(seam, interior);
}

TEST(BlurTexture, BordersFollowTheWrapMode) {
  // Left half 0, right half 1; σ = 4 is far (16σ) from the step in the middle.
  const int w = 128, h = 8;
  Image img(h, w, 1, 0.0f);
  for (int y = 0; y < h; ++y) {
    for (int x = w / 2; x < w; ++x) img.at(y, x) = 1.0f;
  }
  const double sigma = 4.0;
  const double w0 = 1.0 / (std::sqrt(2.0 * std::numbers::pi) * sigma);  // centre tap
  const double wrapped = 0.5 * (1.0 - w0);  // weight of the taps left of column 0
  const Image rep = blur_texture(img, sigma, WrapMode::kRepeat, WrapMode::kClamp);
  const Image clamp = blur_texture(img, sigma, WrapMode::kClamp, WrapMode::kClamp);
  const Image mirror = blur_texture(img, sigma, WrapMode::kMirror, WrapMode::kClamp);
  for (int y = 0; y < h; ++y) {
    // Repeat: column 0 sees the 1s of the right edge through the wrap.
    EXPECT_NEAR(rep.at(y, 0), wrapped, 1e-3);
    EXPECT_NEAR(rep.at(y, w - 1), 1.0 - wrapped, 1e-3);
    // Clamp and mirror extend the 0s and 1s that are at the edge.
    EXPECT_LT(clamp.at(y, 0), 1e-6f);
    EXPECT_GT(clamp.at(y, w - 1), 1.0f - 1e-6f);
    EXPECT_LT(mirror.at(y, 0), 1e-6f);
    EXPECT_GT(mirror.at(y, w - 1), 1.0f - 1e-6f);
  }
  // Clamp and mirror differ on a ramp: clamp repeats the edge value, mirror reflects the slope.
  Image ramp(4, 32, 1);
  for (int y = 0; y < 4; ++y) {
    for (int x = 0; x < 32; ++x) ramp.at(y, x) = static_cast<float>(x) / 31.0f;
  }
  const Image rc = blur_texture(ramp, 3.0, WrapMode::kClamp, WrapMode::kClamp);
  const Image rm = blur_texture(ramp, 3.0, WrapMode::kMirror, WrapMode::kClamp);
  const Image rr = blur_texture(ramp, 3.0, WrapMode::kRepeat, WrapMode::kClamp);
  EXPECT_GT(rm.at(0, 0), rc.at(0, 0) + 0.01f);  // reflected texels −1, −2 … are 0, 1/31 …
  EXPECT_GT(rr.at(0, 0), 0.3f);                 // wrapped texels come from the bright end
  EXPECT_NEAR(rc.at(0, 16), ramp.at(0, 16), 1e-5f);  // linear inside: unchanged
}

TEST(BlurTexture, AlphaIsBlurredLikeColour) {
  Image img(16, 32, 4, 0.0f);
  for (int y = 0; y < 16; ++y) {
    for (int x = 8; x < 24; ++x) {
      for (int c = 0; c < 4; ++c) img.at(y, x, c) = 1.0f;
    }
  }
  const Image out = blur_texture(img, 2.0, WrapMode::kClamp, WrapMode::kClamp);
  for (int x = 0; x < 32; ++x) {
    EXPECT_FLOAT_EQ(out.at(5, x, 3), out.at(5, x, 0));
  }
  // At the first opaque column the blurred alpha is the kernel's mass from the centre tap on.
  const double w0 = 1.0 / (std::sqrt(2.0 * std::numbers::pi) * 2.0);
  EXPECT_NEAR(out.at(5, 8, 3), 0.5 * (1.0 + w0), 1e-3);
  EXPECT_NEAR(out.at(5, 7, 3), 0.5 * (1.0 - w0), 1e-3);
}

TEST(BlurTexture, SigmaZeroIsIdentityAndBadInputThrows) {
  const Image img = random_image(9, 11, 3, 1);
  EXPECT_EQ(blur_texture(img, 0.0, WrapMode::kRepeat, WrapMode::kRepeat), img);
  for (const double s :
       {-1.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    EXPECT_THROW(blur_texture(img, s, WrapMode::kRepeat, WrapMode::kRepeat), InputError);
  }
  EXPECT_THROW(blur_texture(Image{}, 1.0, WrapMode::kRepeat, WrapMode::kRepeat), InputError);
  // Grey textures go through the same path.
  const Image grey = random_image(20, 20, 1, 2);
  EXPECT_LT(max_abs_diff(blur_texture(grey, 1.5, WrapMode::kClamp, WrapMode::kMirror),
                         reference_blur(grey, 1.5, WrapMode::kClamp, WrapMode::kMirror)),
            1e-5f);
}

// A 64×64 quad with three materials: 0 and 1 share one texture, 2 has its own.
Mesh textured_quad() {
  Mesh m = make_quad(0.5f, 64);
  auto shared = std::make_shared<const Image>(random_image(32, 32, 3, 5));
  auto own = std::make_shared<const Image>(random_image(16, 16, 4, 6));
  m.materials[0].base_color_texture = shared;
  m.materials.push_back(Material{.name = "b", .base_color_texture = shared});
  m.materials.push_back(Material{.name = "c",
                                 .base_color_texture = own,
                                 .wrap_u = WrapMode::kClamp,
                                 .wrap_v = WrapMode::kMirror});
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    const float x = m.positions[static_cast<std::size_t>(m.faces[f][0])].x();
    m.face_materials.push_back(x < -0.2f ? 0 : (x < 0.2f ? 1 : 2));
  }
  return m;
}

TEST(Degrade, SimplifiesAndBlursEachTextureOnce) {
  const Mesh in = textured_quad();
  DegradeReport r;
  const Mesh out = degrade(in, {.face_fraction = 0.2, .blur_sigma = 2.0}, &r);
  EXPECT_EQ(r.faces_before, in.faces.size());
  EXPECT_EQ(r.faces_after, out.faces.size());
  EXPECT_NEAR(static_cast<double>(r.faces_after), 0.2 * 8192, 0.05 * 0.2 * 8192);
  EXPECT_EQ(r.textures_blurred, 2u);
  ASSERT_EQ(out.materials.size(), 3u);
  EXPECT_EQ(out.materials[0].base_color_texture, out.materials[1].base_color_texture);
  EXPECT_NE(out.materials[0].base_color_texture, in.materials[0].base_color_texture);
  EXPECT_LT(max_abs_diff(*out.materials[0].base_color_texture,
                         reference_blur(*in.materials[0].base_color_texture, 2.0, WrapMode::kRepeat,
                                        WrapMode::kRepeat)),
            1e-5f);
  EXPECT_LT(max_abs_diff(*out.materials[2].base_color_texture,
                         reference_blur(*in.materials[2].base_color_texture, 2.0, WrapMode::kClamp,
                                        WrapMode::kMirror)),
            1e-5f);
  // The input is untouched: its textures are the originals.
  EXPECT_EQ(*in.materials[0].base_color_texture, random_image(32, 32, 3, 5));
}

TEST(Degrade, SharedTextureWithDifferentWrapModesIsBlurredPerMode) {
  Mesh in = textured_quad();
  in.materials[1].wrap_u = WrapMode::kClamp;
  DegradeReport r;
  const Mesh out = degrade(in, {.face_fraction = 0.5, .blur_sigma = 1.0}, &r);
  EXPECT_EQ(r.textures_blurred, 3u);
  EXPECT_NE(out.materials[0].base_color_texture, out.materials[1].base_color_texture);
}

TEST(Degrade, SigmaZeroKeepsTexturesAndBadOptionsThrow) {
  const Mesh in = textured_quad();
  DegradeReport r;
  const Mesh out = degrade(in, {.face_fraction = 1.0, .blur_sigma = 0.0}, &r);
  EXPECT_EQ(r.textures_blurred, 0u);
  EXPECT_EQ(r.faces_after, in.faces.size());
  EXPECT_EQ(out.materials[2].base_color_texture, in.materials[2].base_color_texture);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (const double f : {0.0, -1.0, 1.01, nan, inf}) {
    EXPECT_THROW(degrade(in, {.face_fraction = f}), InputError) << f;
  }
  for (const double s : {-0.5, nan, inf}) {
    EXPECT_THROW(degrade(in, {.blur_sigma = s}), InputError) << s;
  }
}

}  // namespace
}  // namespace e3d
