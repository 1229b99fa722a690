#include "diffusion/frequency_filter.hpp"

#include <cmath>
#include <numbers>
#include <random>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "core/error.hpp"

namespace e3d {
namespace {

// cos(2π (a x / W + b y / H) + phase) in channel c, zero elsewhere.
Latent cosine(int h, int w, int channels, int c, int a, int b, double phase = 0.3) {
  Latent z(h, w, channels);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      z.at(y, x, c) = static_cast<float>(
          std::cos(2.0 * std::numbers::pi *
                       (static_cast<double>(a) * x / w + static_cast<double>(b) * y / h) +
                   phase));
  return z;
}

TEST(FrequencyFilter, CutoffIsTheAuthorsMask) {
  EXPECT_NEAR(cutoff_frequency(4.0), 0.0398, 1e-4);  // the authors' 0.04
  EXPECT_DOUBLE_EQ(gaussian_transfer(0.0, 0.0, 3.0), 1.0);
  const double fc = cutoff_frequency(2.0);
  EXPECT_NEAR(gaussian_transfer(fc, 0.0, 2.0), std::exp(-0.5), 1e-12);
  EXPECT_THROW((void)cutoff_frequency(0.0), InputError);
}

TEST(FrequencyFilter, TransferOfPureCosinesIsTheClosedForm) {
  const int h = 32;
  const int w = 48;
  const int channels = 3;
  const double sigma = 2.0;
  const GaussianFilter filter(h, w, channels, sigma);
  const int freqs[][2] = {{0, 0}, {1, 0}, {0, 1}, {3, 2}, {5, -4}, {7, 3}, {12, 0}, {24, 16}};
  for (const auto& f : freqs) {
    for (int c = 0; c < channels; ++c) {
      const Latent z = cosine(h, w, channels, c, f[0], f[1]);
      const Latent low = filter.lowpass(z);
      const double gain =
          gaussian_transfer(static_cast<double>(f[0]) / w, static_cast<double>(f[1]) / h, sigma);
      double err = 0.0;
      for (std::size_t i = 0; i < z.size(); ++i)
        err = std::max(err, std::abs(low.data()[i] - gain * z.data()[i]));
      EXPECT_LE(err, 1e-4) << "a=" << f[0] << " b=" << f[1] << " c=" << c << " gain=" << gain;
    }
  }
  // Sanity of the numbers tested: 5 cycles across 48 px at σ = 2 keep exp(−2π²σ²f²) ≈ 0.42.
  EXPECT_NEAR(gaussian_transfer(5.0 / 48, 0.0, 2.0),
              std::exp(-2.0 * std::numbers::pi * std::numbers::pi * 4.0 * (5.0 / 48) * (5.0 / 48)),
              1e-12);
}

TEST(FrequencyFilter, LowPlusHighIsIdentity) {
  const GaussianFilter filter(20, 30, 16, 1.5);
  std::mt19937_64 rng(7);
  std::normal_distribution<float> normal;
  Latent z(20, 30, 16);
  for (float& v : z.data()) v = normal(rng);
  const Latent sum = filter.lowpass(z) + filter.highpass(z);
  EXPECT_LT(rmse(sum, z), 1e-6);
  // And the split is not trivial.
  EXPECT_GT(rmse(filter.lowpass(z), z), 0.5);
  EXPECT_THROW((void)filter.lowpass(Latent(20, 30, 3)), InputError);
}

TEST(FrequencyFilter, ConcurrentUseAndPlanning) {
  std::vector<std::thread> threads;
  std::vector<double> errors(4, 1.0);
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([t, &errors] {
      const GaussianFilter filter(16 + 2 * t, 24, 2, 1.0);
      const Latent z = cosine(16 + 2 * t, 24, 2, 1, 3, 1);
      const Latent low = filter.lowpass(z);
      const double gain = gaussian_transfer(3.0 / 24, 1.0 / (16 + 2 * t), 1.0);
      double err = 0.0;
      for (std::size_t i = 0; i < z.size(); ++i)
        err = std::max(err, std::abs(low.data()[i] - gain * z.data()[i]));
      errors[static_cast<std::size_t>(t)] = err;
    });
  }
  for (auto& th : threads) th.join();
  for (double e : errors) EXPECT_LE(e, 1e-4);
}

TEST(FrequencyFilter, CutoffIsTheSameFractionOfTheImage) {
  // An 8× codec at 1024 px and a 4× codec at 512 px both give a 128-pixel latent: σ stays 4.
  EXPECT_DOUBLE_EQ(scale_sigma_to_latent(4.0, 1024 / 8), 4.0);
  EXPECT_DOUBLE_EQ(scale_sigma_to_latent(4.0, 512 / 4), 4.0);
  // The pixel codec at 256 px: a 256-pixel latent, σ = 8; the cutoff in cycles per image height
  // f_c · H is the same as the reference's.
  const double s = scale_sigma_to_latent(4.0, 256);
  EXPECT_DOUBLE_EQ(s, 8.0);
  EXPECT_NEAR(cutoff_frequency(s) * 256, cutoff_frequency(4.0) * 128, 1e-12);
  // Measured: a cosine of 6 cycles per image is attenuated equally at 64 and 128 latent pixels.
  double gains[2];
  for (int r = 0; r < 2; ++r) {
    const int n = 64 << r;
    const GaussianFilter filter(n, n, 1, scale_sigma_to_latent(4.0, n));
    const Latent z = cosine(n, n, 1, 0, 6, 0, 0.0);
    gains[r] = filter.lowpass(z).at(0, 0) / z.at(0, 0);
  }
  EXPECT_NEAR(gains[0], gains[1], 1e-5);
  EXPECT_NEAR(gains[0], std::exp(-0.5 * std::pow(6.0 / 128.0 / cutoff_frequency(4.0), 2)), 1e-5);
  EXPECT_THROW((void)scale_sigma_to_latent(-1.0, 64), InputError);
}

}  // namespace
}  // namespace e3d
