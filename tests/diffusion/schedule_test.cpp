#include "diffusion/schedule.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "core/error.hpp"

namespace e3d {
namespace {

TEST(Schedule, MuForTheTwoViewGrid) {
  // L = 64 · 128 = 8192 tokens; m = 0.65/3840, b = 0.5 − 256 m; μ = 8192 m + b = 1.843333…
  // (beyond 4096 tokens the line extrapolates past 1.15).
  EXPECT_NEAR(flux_mu(1024, 2048), 1.8433, 1e-4);
  EXPECT_NEAR(flux_mu(1024, 2048), 0.5 + (8192.0 - 256.0) * 0.65 / 3840.0, 1e-12);
  EXPECT_NEAR(flux_mu(256, 256), 0.5, 1e-12);     // 256 tokens
  EXPECT_NEAR(flux_mu(1024, 1024), 1.15, 1e-12);  // 4096 tokens
}

TEST(Schedule, StartSigmaForStrength095IsTheClosedForm) {
  const FluxSchedule s(1024, 2048);
  ASSERT_EQ(s.steps(), 30);
  const int start = start_index(30, 0.95);
  EXPECT_EQ(start, 1);  // int(30 − 28.5)
  // σ_1 = 1 − (1 − 1/30)/29 = 29/30 before the shift, so 1/σ − 1 = 1/29.
  const double e = std::exp(s.mu());
  EXPECT_NEAR(s.sigma(start), e / (e + 1.0 / 29.0), 1e-12);
  EXPECT_NEAR(s.sigma(start), 0.994571, 1e-6);
}

TEST(Schedule, StartIndex) {
  EXPECT_EQ(start_index(30, 0.4), 18);
  EXPECT_EQ(start_index(30, 1.0), 0);
  EXPECT_EQ(start_index(30, 0.5), 15);
  EXPECT_EQ(start_index(30, 0.01), 29);
  EXPECT_THROW((void)start_index(30, 0.0), InputError);
  EXPECT_THROW((void)start_index(30, 1.01), InputError);
  EXPECT_THROW((void)start_index(0, 0.5), InputError);
  EXPECT_THROW((void)start_index(30, std::nan("")), InputError);
}

TEST(Schedule, MonotoneEndsAtZero) {
  for (bool shift : {true, false}) {
    const FluxSchedule s(1024, 2048, {.steps = 30, .time_shift = shift});
    ASSERT_EQ(s.sigmas().size(), 31u);
    EXPECT_DOUBLE_EQ(s.sigma(0), 1.0);
    EXPECT_EQ(s.sigma(30), 0.0);
    for (int i = 0; i < 30; ++i) EXPECT_GT(s.sigma(i), s.sigma(i + 1)) << i;
  }
}

TEST(Schedule, NoShiftIsLinspace) {
  const FluxSchedule s(64, 64, {.steps = 30, .time_shift = false});
  EXPECT_EQ(s.mu(), 0.0);
  for (int i = 0; i < 30; ++i) EXPECT_NEAR(s.sigma(i), 1.0 - i * (1.0 - 1.0 / 30.0) / 29.0, 1e-12);
  EXPECT_NEAR(s.sigma(29), 1.0 / 30.0, 1e-12);
  // The shift pushes every σ up when μ > 0.
  const FluxSchedule shifted(1024, 1024);
  for (int i = 1; i < 30; ++i) EXPECT_GT(shifted.sigma(i), s.sigma(i));
  EXPECT_NEAR(shift_sigma(0.5, 0.0), 0.5, 1e-15);
}

TEST(Schedule, BadInput) {
  EXPECT_THROW(FluxSchedule(64, 64, {.steps = 0}), InputError);
  EXPECT_THROW(FluxSchedule(0, 64), InputError);
  const FluxSchedule one(64, 64, {.steps = 1});
  EXPECT_EQ(one.steps(), 1);
  EXPECT_EQ(one.sigma(1), 0.0);
}

}  // namespace
}  // namespace e3d
