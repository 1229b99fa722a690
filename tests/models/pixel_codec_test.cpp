#include "models/pixel_codec.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "core/error.hpp"

namespace e3d {
namespace {

Image pattern(int h, int w) {
  Image im(h, w, 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        im.at(y, x, c) = 0.5f + 0.5f * std::sin(0.3f * static_cast<float>(x + 2 * y + 7 * c));
  return im;
}

TEST(PixelCodec, IdentityMapsToMinusOneOne) {
  const PixelCodec codec;
  EXPECT_EQ(codec.downsampling_factor(), 1);
  EXPECT_EQ(codec.channels(), 3);
  Image im(2, 2, 3, 0.0f);
  im.at(0, 1, 2) = 1.0f;
  im.at(1, 1, 0) = 0.25f;
  const Latent z = codec.encode(im);
  EXPECT_FLOAT_EQ(z.at(0, 0, 0), -1.0f);
  EXPECT_FLOAT_EQ(z.at(0, 1, 2), 1.0f);
  EXPECT_FLOAT_EQ(z.at(1, 1, 0), -0.5f);
  const Image p = pattern(16, 24);
  const Image back = codec.decode(codec.encode(p));
  for (std::size_t i = 0; i < p.data().size(); ++i) EXPECT_NEAR(back.data()[i], p.data()[i], 1e-6);
}

TEST(PixelCodec, DecodeClampsToUnitRange) {
  const PixelCodec codec;
  Latent z(1, 2, 3, 3.0f);
  z.at(0, 1, 1) = -5.0f;
  const Image im = codec.decode(z);
  EXPECT_EQ(im.at(0, 0, 0), 1.0f);
  EXPECT_EQ(im.at(0, 1, 1), 0.0f);
}

TEST(PixelCodec, WorkingResolutionAveragesAndRestoresSize) {
  const PixelCodec codec({.downsample = 2});
  EXPECT_EQ(codec.downsampling_factor(), 2);
  const Image p = pattern(8, 12);
  const Latent z = codec.encode(p);
  ASSERT_EQ(z.height(), 4);
  ASSERT_EQ(z.width(), 6);
  const float mean = 0.25f * (p.at(2, 4, 1) + p.at(2, 5, 1) + p.at(3, 4, 1) + p.at(3, 5, 1));
  EXPECT_NEAR(z.at(1, 2, 1), 2.0f * mean - 1.0f, 1e-5);
  const Image back = codec.decode(z);
  EXPECT_EQ(back.height(), 8);
  EXPECT_EQ(back.width(), 12);
  // A constant image survives the round trip exactly.
  const Image flat(8, 12, 3, 0.3f);
  const Image flat_back = codec.decode(codec.encode(flat));
  for (float v : flat_back.data()) EXPECT_NEAR(v, 0.3f, 1e-6);
}

TEST(PixelCodec, BadInput) {
  EXPECT_THROW(PixelCodec({.downsample = 0}), InputError);
  const PixelCodec codec({.downsample = 2});
  EXPECT_THROW((void)codec.encode(Image(8, 12, 1)), InputError);
  EXPECT_THROW((void)codec.encode(Image(7, 12, 3)), InputError);
  EXPECT_THROW((void)codec.decode(Latent(4, 4, 16)), InputError);
}

}  // namespace
}  // namespace e3d
