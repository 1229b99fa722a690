#include "models/latent.hpp"

#include <gtest/gtest.h>

#include "core/error.hpp"

namespace e3d {
namespace {

Latent ramp(int h, int w, int c, float offset = 0.0f) {
  Latent z(h, w, c);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < c; ++k) z.at(y, x, k) = offset + 100.0f * y + 10.0f * x + k;
  return z;
}

TEST(Latent, SixteenChannelsAndLayout) {
  Latent z(2, 3, 16, 1.5f);
  EXPECT_EQ(z.size(), 2u * 3u * 16u);
  z.at(1, 2, 15) = 7.0f;
  EXPECT_EQ(z.data()[(1 * 3 + 2) * 16 + 15], 7.0f);
  EXPECT_THROW(Latent(0, 3, 16), InputError);
  EXPECT_THROW(Latent(2, 3, 0), InputError);
}

TEST(Latent, Arithmetic) {
  const Latent a = ramp(3, 4, 5);
  const Latent b = ramp(3, 4, 5, 1.0f);
  const Latent d = b - a;
  for (float v : d.data()) EXPECT_FLOAT_EQ(v, 1.0f);
  const Latent s = a + b;
  EXPECT_FLOAT_EQ(s.at(2, 3, 4), 2 * a.at(2, 3, 4) + 1.0f);
  EXPECT_FLOAT_EQ((0.5 * a).at(1, 1, 1), 0.5f * a.at(1, 1, 1));
  const Latent n = noised(a, b, 0.25);
  EXPECT_FLOAT_EQ(n.at(2, 1, 3), 0.75f * a.at(2, 1, 3) + 0.25f * b.at(2, 1, 3));
  EXPECT_NEAR(rmse(a, b), 1.0, 1e-12);
  EXPECT_THROW((void)(a + ramp(3, 4, 4)), InputError);
}

TEST(Latent, MaskedBlendBroadcastsOverChannels) {
  const Latent a(2, 2, 4, 1.0f);
  const Latent b(2, 2, 4, 3.0f);
  Latent m(2, 2, 1, 0.0f);
  m.at(0, 1) = 1.0f;
  m.at(1, 0) = 0.25f;
  const Latent out = masked_blend(m, a, b);
  for (int k = 0; k < 4; ++k) {
    EXPECT_FLOAT_EQ(out.at(0, 0, k), 3.0f);
    EXPECT_FLOAT_EQ(out.at(0, 1, k), 1.0f);
    EXPECT_FLOAT_EQ(out.at(1, 0, k), 0.25f * 1.0f + 0.75f * 3.0f);
  }
  EXPECT_THROW((void)masked_blend(Latent(2, 3, 1), a, b), InputError);
}

TEST(Latent, CropAndPasteColumns) {
  const Latent z = ramp(3, 6, 2);
  const Latent right = crop_columns(z, 3, 3);
  EXPECT_EQ(right.width(), 3);
  EXPECT_EQ(right.at(2, 0, 1), z.at(2, 3, 1));
  Latent target(3, 6, 2, -1.0f);
  paste_columns(right, 3, target);
  EXPECT_EQ(target.at(1, 4, 0), z.at(1, 4, 0));
  EXPECT_EQ(target.at(1, 2, 0), -1.0f);
  EXPECT_THROW((void)crop_columns(z, 4, 3), InputError);
}

TEST(Latent, ImageRoundTrip) {
  Image im(4, 5, 3);
  for (std::size_t i = 0; i < im.data().size(); ++i) im.data()[i] = static_cast<float>(i) / 60.0f;
  EXPECT_EQ(image_from_latent(latent_from_image(im)), im);
  EXPECT_THROW((void)image_from_latent(Latent(2, 2, 16)), InputError);
}

}  // namespace
}  // namespace e3d
