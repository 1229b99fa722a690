#include "render/texture_sample.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

namespace e3d {
namespace {

// A 4 × 1 grey texture 0, 10, 20, 30 (texel centres at u = 1/8, 3/8, 5/8, 7/8).
Image ramp4() {
  Image t(1, 4, 1);
  for (int x = 0; x < 4; ++x) t.at(0, x) = 10.0f * static_cast<float>(x);
  return t;
}

float grey(const Image& t, float u, WrapMode mode) {
  return sample_bilinear(t, {u, 0.5f}, mode, WrapMode::kClamp)[0];
}

TEST(WrapTexel, RepeatClampMirrorByHand) {
  // size 3: repeat ... 1 2 | 0 1 2 | 0 1 ...
  EXPECT_EQ(wrap_texel(-1, 3, WrapMode::kRepeat), 2);
  EXPECT_EQ(wrap_texel(-3, 3, WrapMode::kRepeat), 0);
  EXPECT_EQ(wrap_texel(-4, 3, WrapMode::kRepeat), 2);
  EXPECT_EQ(wrap_texel(3, 3, WrapMode::kRepeat), 0);
  EXPECT_EQ(wrap_texel(7, 3, WrapMode::kRepeat), 1);
  EXPECT_EQ(wrap_texel(-5, 3, WrapMode::kClamp), 0);
  EXPECT_EQ(wrap_texel(1, 3, WrapMode::kClamp), 1);
  EXPECT_EQ(wrap_texel(9, 3, WrapMode::kClamp), 2);
  // glTF MIRRORED_REPEAT, size 3: ... 2 1 0 | 0 1 2 | 2 1 0 | 0 1 2 ...
  const int expected[] = {0, 1, 2, 2, 1, 0, 0, 1, 2, 2, 1, 0};  // i = −6 .. 5
  for (int i = -6; i <= 5; ++i) {
    EXPECT_EQ(wrap_texel(i, 3, WrapMode::kMirror), expected[i + 6]) << i;
  }
  EXPECT_EQ(wrap_texel(6, 3, WrapMode::kMirror), 0);
  EXPECT_EQ(wrap_texel(0, 1, WrapMode::kMirror), 0);
  EXPECT_EQ(wrap_texel(-1, 1, WrapMode::kMirror), 0);
}

TEST(SampleBilinear, TexelCentresReturnTexels) {
  const Image t = ramp4();
  for (int x = 0; x < 4; ++x) {
    const float u = (static_cast<float>(x) + 0.5f) / 4.0f;
    for (WrapMode m : {WrapMode::kRepeat, WrapMode::kClamp, WrapMode::kMirror}) {
      EXPECT_FLOAT_EQ(grey(t, u, m), 10.0f * static_cast<float>(x)) << to_string(m);
    }
  }
  // Half-way between texel centres 1 and 2.
  EXPECT_FLOAT_EQ(grey(t, 0.5f, WrapMode::kRepeat), 15.0f);
  // A quarter of the way from centre 0 (u = 1/8) to centre 1 (u = 3/8).
  EXPECT_FLOAT_EQ(grey(t, 0.1875f, WrapMode::kClamp), 2.5f);
}

TEST(SampleBilinear, RepeatOutsideUnitRangeByHand) {
  const Image t = ramp4();
  EXPECT_FLOAT_EQ(grey(t, 0.0f, WrapMode::kRepeat), 15.0f);  // between texel 3 and texel 0
  EXPECT_FLOAT_EQ(grey(t, 1.0f, WrapMode::kRepeat), 15.0f);
  EXPECT_FLOAT_EQ(grey(t, -0.125f, WrapMode::kRepeat), 30.0f);  // centre of texel −1 ≡ 3
  EXPECT_FLOAT_EQ(grey(t, 1.125f, WrapMode::kRepeat), 0.0f);    // centre of texel 4 ≡ 0
  EXPECT_FLOAT_EQ(grey(t, 2.375f, WrapMode::kRepeat), 10.0f);   // texel 9 ≡ 1
  EXPECT_FLOAT_EQ(grey(t, -1.5f, WrapMode::kRepeat), 15.0f);    // ≡ 0.5
}

TEST(SampleBilinear, ClampOutsideUnitRangeByHand) {
  const Image t = ramp4();
  EXPECT_FLOAT_EQ(grey(t, 0.0f, WrapMode::kClamp), 0.0f);
  EXPECT_FLOAT_EQ(grey(t, -2.0f, WrapMode::kClamp), 0.0f);
  EXPECT_FLOAT_EQ(grey(t, 1.0f, WrapMode::kClamp), 30.0f);
  EXPECT_FLOAT_EQ(grey(t, 1.5f, WrapMode::kClamp), 30.0f);
  EXPECT_FLOAT_EQ(grey(t, 7.0f, WrapMode::kClamp), 30.0f);
}

TEST(SampleBilinear, MirrorOutsideUnitRangeByHand) {
  const Image t = ramp4();
  EXPECT_FLOAT_EQ(grey(t, 1.125f, WrapMode::kMirror), 30.0f);  // reflects to 0.875: texel 3
  EXPECT_FLOAT_EQ(grey(t, -0.125f, WrapMode::kMirror), 0.0f);  // reflects to 0.125: texel 0
  EXPECT_FLOAT_EQ(grey(t, -0.25f, WrapMode::kMirror), 5.0f);   // reflects to 0.25
  EXPECT_FLOAT_EQ(grey(t, 1.0f, WrapMode::kMirror), 30.0f);    // the edge: texel 3 twice
  EXPECT_FLOAT_EQ(grey(t, 0.0f, WrapMode::kMirror), 0.0f);
  EXPECT_FLOAT_EQ(grey(t, 2.375f, WrapMode::kMirror), 10.0f);   // period 2: ≡ 0.375
  EXPECT_FLOAT_EQ(grey(t, 3.375f, WrapMode::kMirror), 20.0f);   // ≡ 1.375, reflects to 0.625
  EXPECT_FLOAT_EQ(grey(t, -1.625f, WrapMode::kMirror), 10.0f);  // ≡ 0.375
}

TEST(SampleBilinear, WrapModesAreAppliedPerAxis) {
  // 2 × 2 RGBA: distinct texels, sampled at the centre of texel (x, y) = (−1, 2):
  // u repeats (x −1 ≡ 1), v clamps (y 2 → 1).
  Image t(2, 2, 4);
  for (int y = 0; y < 2; ++y) {
    for (int x = 0; x < 2; ++x) {
      for (int c = 0; c < 4; ++c) t.at(y, x, c) = static_cast<float>(10 * y + x) + 0.1f * c;
    }
  }
  const Eigen::Vector4f s =
      sample_bilinear(t, {-0.25f, 1.25f}, WrapMode::kRepeat, WrapMode::kClamp);
  for (int c = 0; c < 4; ++c) EXPECT_FLOAT_EQ(s[c], 11.0f + 0.1f * c);
  // And the other way round: u clamps (x −1 → 0), v mirrors (y 2 ≡ 1).
  const Eigen::Vector4f m =
      sample_bilinear(t, {-0.25f, 1.25f}, WrapMode::kClamp, WrapMode::kMirror);
  for (int c = 0; c < 4; ++c) EXPECT_FLOAT_EQ(m[c], 10.0f + 0.1f * c);
}

TEST(SampleBilinear, ChannelsAndAlpha) {
  Image grey_t(1, 1, 1, 0.25f);
  EXPECT_TRUE(sample_bilinear(grey_t, {0.3f, 0.7f}, WrapMode::kRepeat, WrapMode::kRepeat)
                  .isApprox(Eigen::Vector4f(0.25f, 0.25f, 0.25f, 1.0f)));
  Image rgb(1, 1, 3);
  rgb.at(0, 0, 0) = 0.1f;
  rgb.at(0, 0, 1) = 0.2f;
  rgb.at(0, 0, 2) = 0.3f;
  EXPECT_TRUE(sample_bilinear(rgb, {0.5f, 0.5f}, WrapMode::kClamp, WrapMode::kClamp)
                  .isApprox(Eigen::Vector4f(0.1f, 0.2f, 0.3f, 1.0f)));
  Image rgba(1, 2, 4, 0.0f);
  rgba.at(0, 1, 3) = 1.0f;
  EXPECT_FLOAT_EQ(sample_bilinear(rgba, {0.5f, 0.5f}, WrapMode::kClamp, WrapMode::kClamp)[3], 0.5f);
}

TEST(SampleBilinear, HugeAndNonFiniteCoordinatesStayInRange) {
  const Image t = ramp4();
  for (float u : {1e20f, -1e20f, 3e9f, std::numeric_limits<float>::infinity(),
                  std::numeric_limits<float>::quiet_NaN()}) {
    for (WrapMode m : {WrapMode::kRepeat, WrapMode::kClamp, WrapMode::kMirror}) {
      const float v = grey(t, u, m);
      EXPECT_GE(v, 0.0f) << u << " " << to_string(m);
      EXPECT_LE(v, 30.0f) << u << " " << to_string(m);
    }
  }
  // Non-finite reads as 0.
  EXPECT_FLOAT_EQ(grey(t, std::numeric_limits<float>::quiet_NaN(), WrapMode::kClamp), 0.0f);
}

TEST(SampleBilinear, AgreesWithAReferenceBuiltOnWrapTexel) {
  // Cross-check: the sampler's division-free tap wrapping against the general wrap_texel, with
  // the bilinear weights written out, for random UVs over several periods, 1/3/4 channels and odd
  // sizes.
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> uv_dist(-3.0f, 3.0f);
  std::uniform_real_distribution<float> value(0.0f, 1.0f);
  for (int channels : {1, 3, 4}) {
    Image t(5, 7, channels);
    for (float& v : t.data()) v = value(rng);
    for (WrapMode mu : {WrapMode::kRepeat, WrapMode::kClamp, WrapMode::kMirror}) {
      for (WrapMode mv : {WrapMode::kRepeat, WrapMode::kClamp, WrapMode::kMirror}) {
        for (int i = 0; i < 200; ++i) {
          const Eigen::Vector2f uv(uv_dist(rng), uv_dist(rng));
          const double x = static_cast<double>(uv.x()) * 7 - 0.5;
          const double y = static_cast<double>(uv.y()) * 5 - 0.5;
          const int x0 = static_cast<int>(std::floor(x));
          const int y0 = static_cast<int>(std::floor(y));
          const double ax = x - x0, ay = y - y0;
          Eigen::Vector4d expected = Eigen::Vector4d::Zero();
          for (int dy = 0; dy < 2; ++dy) {
            for (int dx = 0; dx < 2; ++dx) {
              const int tx = wrap_texel(x0 + dx, 7, mu);
              const int ty = wrap_texel(y0 + dy, 5, mv);
              const double wgt = (dx ? ax : 1 - ax) * (dy ? ay : 1 - ay);
              Eigen::Vector4d c(1, 1, 1, 1);
              for (int k = 0; k < 3; ++k) c[k] = t.at(ty, tx, channels == 1 ? 0 : k);
              if (channels == 4) c[3] = t.at(ty, tx, 3);
              expected += wgt * c;
            }
          }
          const Eigen::Vector4f got = sample_bilinear(t, uv, mu, mv);
          ASSERT_LT((got.cast<double>() - expected).cwiseAbs().maxCoeff(), 1e-5)
              << uv.transpose() << " " << to_string(mu) << " " << to_string(mv) << " " << channels;
        }
      }
    }
  }
}

}  // namespace
}  // namespace e3d
