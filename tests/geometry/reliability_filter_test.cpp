#include "geometry/reliability_filter.hpp"

#include <gtest/gtest.h>

#include <limits>

#include "core/error.hpp"

namespace e3d {
namespace {

int count(const Image& m) {
  int n = 0;
  for (const float v : m.data()) n += v > 0.5f ? 1 : 0;
  return n;
}

TEST(ReliabilityFilter, RangeIsInclusive) {
  // 1×5 row, erosion 1 (none): weights 0.39, 0.4, 0.5, 0.6, 0.61 in w_u; w_v = 0.5.
  Image wu(1, 5, 1);
  const float vals[5] = {0.39f, 0.4f, 0.5f, 0.6f, 0.61f};
  for (int x = 0; x < 5; ++x) wu.at(0, x) = vals[x];
  const Image wv(1, 5, 1, 0.5f);
  const Image fg(1, 5, 1, 1.0f);
  ReliabilityOptions o;
  o.erosion = 1;
  const Image m = reliability_mask(wu, wv, fg, o);
  EXPECT_EQ(m.at(0, 0), 0.0f);
  EXPECT_EQ(m.at(0, 1), 1.0f);
  EXPECT_EQ(m.at(0, 2), 1.0f);
  EXPECT_EQ(m.at(0, 3), 1.0f);
  EXPECT_EQ(m.at(0, 4), 0.0f);
  // Either weight out of range rejects the pixel; swapping roles gives the same.
  EXPECT_EQ(reliability_mask(wv, wu, fg, o), m);
}

TEST(ReliabilityFilter, DiscontinuityLineErodedToThreeWide) {
  // 20×20 all foreground, w = 0.5 except a vertical line x = 10 where w_u = 0.9 (a step edge).
  Image wu(20, 20, 1, 0.5f);
  const Image wv(20, 20, 1, 0.5f);
  const Image fg(20, 20, 1, 1.0f);
  for (int y = 0; y < 20; ++y) wu.at(y, 10) = 0.9f;
  ReliabilityOptions o;
  o.erode_silhouette = false;  // no image-border ring, to isolate the line
  const Image m = reliability_mask(wu, wv, fg, o);
  for (int y = 0; y < 20; ++y) {
    for (int x = 0; x < 20; ++x) {
      const bool expect = x < 9 || x > 11;
      EXPECT_EQ(m.at(y, x) > 0.5f, expect) << x << "," << y;
    }
  }
  EXPECT_EQ(count(m), 20 * 17);
  // Default: the image border (and any silhouette) also loses one ring.
  const Image md = reliability_mask(wu, wv, fg);
  EXPECT_EQ(count(md), 18 * 15);
  EXPECT_EQ(md.at(0, 5), 0.0f);
  EXPECT_EQ(md.at(1, 5), 1.0f);
}

TEST(ReliabilityFilter, IsolatedBadPixelRemovesItsNeighbourhood) {
  Image wu(9, 9, 1, 0.5f);
  Image wv(9, 9, 1, 0.45f);
  const Image fg(9, 9, 1, 1.0f);
  wv.at(4, 4) = 0.1f;
  ReliabilityOptions o;
  o.erode_silhouette = false;
  const Image m = reliability_mask(wu, wv, fg, o);
  EXPECT_EQ(count(m), 81 - 9);
  for (int y = 3; y <= 5; ++y) {
    for (int x = 3; x <= 5; ++x) EXPECT_EQ(m.at(y, x), 0.0f);
  }
  // A 5×5 element removes 25.
  o.erosion = 5;
  EXPECT_EQ(count(reliability_mask(wu, wv, fg, o)), 81 - 25);
}

TEST(ReliabilityFilter, ForegroundAndSilhouette) {
  // A 10×10 foreground square inside 16×16, weights all 0.5 (background weights too).
  const Image w(16, 16, 1, 0.5f);
  Image fg(16, 16, 1, 0.0f);
  for (int y = 3; y < 13; ++y) {
    for (int x = 3; x < 13; ++x) fg.at(y, x) = 1.0f;
  }
  const Image m = reliability_mask(w, w, fg);
  EXPECT_EQ(count(m), 8 * 8);  // silhouette ring removed
  EXPECT_EQ(m.at(3, 3), 0.0f);
  EXPECT_EQ(m.at(4, 4), 1.0f);
  ReliabilityOptions o;
  o.erode_silhouette = false;
  const Image m2 = reliability_mask(w, w, fg, o);
  EXPECT_EQ(count(m2), 10 * 10);  // AND foreground still holds
  EXPECT_EQ(m2.at(2, 2), 0.0f);
  // Non-finite weights are unreliable; an all-background mask keeps nothing.
  Image wn = w;
  wn.at(8, 8) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(reliable_weights(wn, w, fg).at(8, 8), 0.0f);
  EXPECT_EQ(count(reliability_mask(w, w, Image(16, 16, 1, 0.0f))), 0);
}

TEST(ReliabilityFilter, BadInput) {
  const Image w(8, 8, 1, 0.5f);
  EXPECT_THROW((void)reliability_mask(w, Image(8, 7, 1, 0.5f), w), InputError);
  EXPECT_THROW((void)reliability_mask(w, w, Image(8, 8, 3)), InputError);
  ReliabilityOptions o;
  o.erosion = 2;
  EXPECT_THROW((void)reliability_mask(w, w, w, o), InputError);
}

}  // namespace
}  // namespace e3d
