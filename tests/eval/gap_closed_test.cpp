// Gap closed (eval/gap_closed.hpp) on hand-computed numbers, and the benchmark rows' gap columns
// (pipeline/benchmark.hpp's add_gap_closed) derived from them.
#include "eval/gap_closed.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace e3d {
namespace {

TEST(GapClosed, HandComputed) {
  // Lower is better, HQ 0: Chamfer 8e-6 → 2e-6 closes 3/4 of the gap.
  EXPECT_DOUBLE_EQ(gap_closed(8e-6, 2e-6, 0.0), 0.75);
  // Reached HQ exactly, and no better than LQ.
  EXPECT_DOUBLE_EQ(gap_closed(0.02, 0.0, 0.0), 1.0);
  EXPECT_DOUBLE_EQ(gap_closed(0.02, 0.02, 0.0), 0.0);
  // Worse than LQ: negative (normal angle 10° → 12.5°: −0.25).
  EXPECT_DOUBLE_EQ(gap_closed(10.0, 12.5, 0.0), -0.25);
  // Higher is better (PSNR 20 → 26 with HQ 30): the signs cancel, 0.6.
  EXPECT_DOUBLE_EQ(gap_closed(20.0, 26.0, 30.0), 0.6);
  // Beyond HQ: above 1.
  EXPECT_DOUBLE_EQ(gap_closed(4.0, -1.0, 0.0), 1.25);
}

TEST(GapClosed, UndefinedWhenLqIsHqOrAValueIsMissing) {
  EXPECT_TRUE(std::isnan(gap_closed(0.0, 0.0, 0.0)));    // LQ = HQ: no gap, not 0/0 = NaN by luck
  EXPECT_TRUE(std::isnan(gap_closed(0.0, 1.0, 0.0)));    // LQ = HQ, refined worse: still undefined
  EXPECT_TRUE(std::isnan(gap_closed(5.0, 4.0, 5.0)));    // equal nonzero values
  EXPECT_TRUE(std::isnan(gap_closed(1e-20, 0.0, 0.0)));  // below the tolerance
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_TRUE(std::isnan(gap_closed(nan, 1.0, 0.0)));
  EXPECT_TRUE(std::isnan(gap_closed(1.0, inf, 0.0)));
  // A small but real gap is defined.
  EXPECT_DOUBLE_EQ(gap_closed(1e-6, 5e-7, 0.0), 0.5);
}

}  // namespace
}  // namespace e3d
