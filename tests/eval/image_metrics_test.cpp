#include "eval/image_metrics.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>

#include "core/error.hpp"

namespace e3d {
namespace {

Image white_noise(int h, int w, int c, double mean, double sd, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> dist(static_cast<float>(mean), static_cast<float>(sd));
  Image im(h, w, c);
  for (float& v : im.data()) {
    v = dist(rng);
  }
  return im;
}

// Natural-like test image: Gaussian noise shaped to a 1/f² power spectrum (amplitude 1/f, as
// photographs roughly have), scaled to mean 0.5 and standard deviation 0.15, clamped to [0, 1].
// Three channels share the structure with small per-channel differences.
Image pink_noise(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> dist(0.0, 1.0);
  cv::Mat base(n, n, CV_64F);
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      base.at<double>(y, x) = dist(rng);
    }
  }
  cv::Mat f;
  cv::dft(base, f, cv::DFT_COMPLEX_OUTPUT);
  for (int v = 0; v < n; ++v) {
    for (int u = 0; u < n; ++u) {
      const double fy = (v <= n / 2 ? v : v - n);
      const double fx = (u <= n / 2 ? u : u - n);
      const double r = std::sqrt(fx * fx + fy * fy);
      f.at<cv::Vec2d>(v, u) *= r > 0 ? 1.0 / r : 0.0;
    }
  }
  cv::Mat field;
  cv::dft(f, field, cv::DFT_INVERSE | cv::DFT_REAL_OUTPUT | cv::DFT_SCALE);
  cv::Scalar mean;
  cv::Scalar sd;
  cv::meanStdDev(field, mean, sd);
  Image im(n, n, 3);
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      const double v = (field.at<double>(y, x) - mean[0]) / sd[0];
      for (int c = 0; c < 3; ++c) {
        const double t = 0.5 + 0.15 * v * (1.0 - 0.1 * c) + 0.02 * (c - 1);
        im.at(y, x, c) = static_cast<float>(std::clamp(t, 0.0, 1.0));
      }
    }
  }
  return im;
}

Image blur(const Image& im, double sigma) {
  cv::Mat out;
  cv::GaussianBlur(to_mat(im), out, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT_101);
  return from_mat(out);
}

Image add(const Image& a, const Image& b) {
  Image out = a;
  for (std::size_t i = 0; i < out.data().size(); ++i) {
    out.data()[i] += b.data()[i];
  }
  return out;
}

Image read_rgb(const std::string& path) {
  const cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
  if (bgr.empty()) {
    ADD_FAILURE() << "cannot read " << path;
    return Image(16, 16, 3);
  }
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return from_mat(rgb);
}

// ---------------------------------------------------------------- PSNR

TEST(Psnr, ConstantOffsetGivesClosedForm) {
  const Image a(8, 10, 3, 0.25f);
  // 0.125 is exact in float: MSE = 1/64, PSNR = 10·log10(64).
  EXPECT_NEAR(psnr(a, Image(8, 10, 3, 0.375f)), 10.0 * std::log10(64.0), 1e-12);
  // 0.1 offset: 20 dB up to float rounding of 0.35 − 0.25.
  EXPECT_NEAR(psnr(a, Image(8, 10, 3, 0.35f)), 20.0, 1e-5);
  // Peak scales: an offset of 25.5 on a 255 scale is again 20 dB.
  EXPECT_NEAR(psnr(Image(4, 4, 1, 100.0f), Image(4, 4, 1, 125.5f), nullptr, 255.0), 20.0, 1e-9);
}

TEST(Psnr, IdenticalIsInfinite) {
  const Image a = white_noise(9, 7, 3, 0.5, 0.2, 1);
  EXPECT_EQ(psnr(a, a), std::numeric_limits<double>::infinity());
}

TEST(Psnr, MaskSelectsPixels) {
  // Left half off by 0.1, right half off by 0.5.
  const Image a(6, 8, 3, 0.2f);
  Image b(6, 8, 3);
  Image left(6, 8, 1, 0.0f);
  Image right(6, 8, 1, 0.0f);
  for (int y = 0; y < 6; ++y) {
    for (int x = 0; x < 8; ++x) {
      for (int c = 0; c < 3; ++c) {
        b.at(y, x, c) = x < 4 ? 0.3f : 0.7f;
      }
      (x < 4 ? left : right).at(y, x) = x < 4 ? 0.51f : 1.0f;
    }
  }
  EXPECT_NEAR(psnr(a, b, &left), 20.0, 1e-5);
  EXPECT_NEAR(psnr(a, b, &right), 10.0 * std::log10(1.0 / 0.25), 1e-5);
  EXPECT_NEAR(psnr(a, b), 10.0 * std::log10(1.0 / 0.13), 1e-5);
  // Exactly 0.5 is not selected.
  Image half(6, 8, 1, 0.5f);
  EXPECT_THROW((void)psnr(a, b, &half), InputError);
}

TEST(Psnr, AlphaIsIgnored) {
  const Image rgb_a = white_noise(5, 5, 3, 0.5, 0.1, 2);
  const Image rgb_b = white_noise(5, 5, 3, 0.5, 0.1, 3);
  Image rgba_a = convert_channels(rgb_a, 4);
  Image rgba_b = convert_channels(rgb_b, 4);
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 5; ++x) {
      rgba_b.at(y, x, 3) = 0.0f;
    }
  }
  EXPECT_DOUBLE_EQ(psnr(rgba_a, rgba_b), psnr(rgb_a, rgb_b));
}

TEST(Psnr, BadInput) {
  const Image a(8, 8, 3, 0.5f);
  EXPECT_THROW((void)psnr(a, Image(8, 9, 3)), InputError);
  EXPECT_THROW((void)psnr(a, Image(8, 8, 1)), InputError);
  EXPECT_THROW((void)psnr(Image(), Image()), InputError);
  Image nan = a;
  nan.at(3, 4, 1) = std::numeric_limits<float>::quiet_NaN();
  try {
    (void)psnr(a, nan);
    ADD_FAILURE() << "NaN accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("non-finite"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("row 3"), std::string::npos) << e.what();
  }
  const Image mask3(8, 8, 3, 1.0f);
  const Image mask_small(4, 8, 1, 1.0f);
  const Image mask_none(8, 8, 1, 0.0f);
  EXPECT_THROW((void)psnr(a, a, &mask3), InputError);
  EXPECT_THROW((void)psnr(a, a, &mask_small), InputError);
  EXPECT_THROW((void)psnr(a, a, &mask_none), InputError);
  EXPECT_THROW((void)psnr(a, a, nullptr, 0.0), InputError);
}

// ---------------------------------------------------------------- SSIM

// Direct evaluation of Wang et al. 2004 at every interior pixel: explicit 11×11 Gaussian weights
// and two-pass (centred) moments, instead of the library's filtered E[x²] − μ².
double ssim_direct(const Image& a, const Image& b, const Image* mask) {
  double w[11][11];
  double total = 0.0;
  for (int i = 0; i < 11; ++i) {
    for (int j = 0; j < 11; ++j) {
      w[i][j] = std::exp(-((i - 5) * (i - 5) + (j - 5) * (j - 5)) / (2.0 * 1.5 * 1.5));
      total += w[i][j];
    }
  }
  const double c1 = 0.01 * 0.01;
  const double c2 = 0.03 * 0.03;
  double sum = 0.0;
  int count = 0;
  for (int c = 0; c < 3; ++c) {
    for (int y = 5; y < a.height() - 5; ++y) {
      for (int x = 5; x < a.width() - 5; ++x) {
        if (mask != nullptr && mask->at(y, x) <= 0.5f) {
          continue;
        }
        double mx = 0.0;
        double my = 0.0;
        for (int i = 0; i < 11; ++i) {
          for (int j = 0; j < 11; ++j) {
            mx += w[i][j] / total * a.at(y + i - 5, x + j - 5, c);
            my += w[i][j] / total * b.at(y + i - 5, x + j - 5, c);
          }
        }
        double vx = 0.0;
        double vy = 0.0;
        double cxy = 0.0;
        for (int i = 0; i < 11; ++i) {
          for (int j = 0; j < 11; ++j) {
            const double dx = a.at(y + i - 5, x + j - 5, c) - mx;
            const double dy = b.at(y + i - 5, x + j - 5, c) - my;
            vx += w[i][j] / total * dx * dx;
            vy += w[i][j] / total * dy * dy;
            cxy += w[i][j] / total * dx * dy;
          }
        }
        sum += (2 * mx * my + c1) * (2 * cxy + c2) / ((mx * mx + my * my + c1) * (vx + vy + c2));
        ++count;
      }
    }
  }
  return sum / count;
}

TEST(Ssim, IdenticalIsOne) {
  const Image a = pink_noise(64, 4);
  EXPECT_NEAR(ssim(a, a), 1.0, 1e-12);
  EXPECT_NEAR(ssim(a, a, nullptr, {.luma = true}), 1.0, 1e-12);
}

TEST(Ssim, ConstantImagesClosedForm) {
  // σ = 0 everywhere: SSIM = (2 c1 c2 + C1) / (c1² + c2² + C1).
  const double expected = (2 * 0.5 * 0.6 + 1e-4) / (0.25 + 0.36 + 1e-4);
  EXPECT_NEAR(ssim(Image(20, 30, 3, 0.5f), Image(20, 30, 3, 0.6f)), expected, 1e-6);
}

TEST(Ssim, MatchesDirectImplementation) {
  const Image a = pink_noise(32, 5);
  const Image b = add(blur(a, 1.0), white_noise(32, 32, 3, 0.0, 0.03, 6));
  Image mask(32, 32, 1, 0.0f);
  for (int y = 0; y < 32; ++y) {
    for (int x = 0; x < 32; ++x) {
      mask.at(y, x) = (x + 2 * y) % 5 < 3 ? 1.0f : 0.0f;
    }
  }
  const double s = ssim(a, b);
  EXPECT_NEAR(s, ssim_direct(a, b, nullptr), 1e-9);
  EXPECT_NEAR(ssim(a, b, &mask), ssim_direct(a, b, &mask), 1e-9);
  EXPECT_GT(s, 0.3);
  EXPECT_LT(s, 0.95);
}

TEST(Ssim, SymmetricAndFallsWithNoise) {
  const Image a = pink_noise(64, 7);
  double previous = 1.0;
  for (const double sd : {0.01, 0.03, 0.1, 0.3}) {
    const Image b = add(a, white_noise(64, 64, 3, 0.0, sd, 8));
    const double s = ssim(a, b);
    EXPECT_NEAR(s, ssim(b, a), 1e-12);
    EXPECT_LT(s, previous) << "noise sd " << sd;
    previous = s;
  }
  // Constant image plus white noise of sd s: the structure term vanishes and
  // SSIM ≈ C2 / (σ_y² + C2) with σ_y² ≈ s²(1 − Σw²) the Gaussian-weighted local variance.
  const Image flat(64, 64, 1, 0.5f);
  const Image noisy = add(flat, white_noise(64, 64, 1, 0.0, 0.05, 9));
  const double sum_w2 = 1.0 / (4.0 * std::numbers::pi * 1.5 * 1.5);  // continuum value, ≈ 0.035
  const double expected = 9e-4 / (0.0025 * (1.0 - sum_w2) + 9e-4);
  EXPECT_NEAR(ssim(flat, noisy), expected, 0.1 * expected);
}

TEST(Ssim, LumaOfGreyEqualsPerChannel) {
  const Image g = pink_noise(40, 11);
  const Image grey_a = convert_channels(convert_channels(g, 1), 3);
  const Image grey_b = convert_channels(convert_channels(blur(g, 1.5), 1), 3);
  EXPECT_NEAR(ssim(grey_a, grey_b), ssim(grey_a, grey_b, nullptr, {.luma = true}), 1e-6);
}

TEST(Ssim, BadInput) {
  const Image a(12, 12, 3, 0.5f);
  EXPECT_THROW((void)ssim(Image(10, 40, 3), Image(10, 40, 3)), InputError);
  EXPECT_THROW((void)ssim(a, Image(12, 12, 4)), InputError);
  Image border_only(12, 12, 1, 0.0f);
  border_only.at(0, 0) = 1.0f;  // selects a pixel, but no interior one
  EXPECT_THROW((void)ssim(a, a, &border_only), InputError);
  Image nan = a;
  nan.at(0, 0, 2) = std::numeric_limits<float>::infinity();
  EXPECT_THROW((void)ssim(nan, a), InputError);
}

// ---------------------------------------------------------------- BRISQUE

bool brisque_models_present() {
  return std::filesystem::exists(std::filesystem::path(kBrisqueModelDir) /
                                 "brisque_model_live.yml");
}

TEST(Brisque, PhotographMatchesMeasuredValues) {
  // scripts/install-deps installs opencv-data: a missing model is a broken set-up, not a skip.
  ASSERT_TRUE(brisque_models_present()) << "opencv-data is not installed (scripts/install-deps)";
  // DESIGN.md section 10, measured on these machines with OpenCV 4.6 on 8-bit BGR input:
  // 2.1 on skimage's chelsea, 70.2 after a σ = 3 blur. Passing [0, 1] floats (OpenCV divides by
  // 255 again) or skipping the quantisation would not land here.
  const Image sharp = read_rgb(std::string(E3D_TEST_DATA_DIR) + "/skimage/chelsea.png");
  const double s0 = brisque(sharp);
  const double s3 = brisque(blur(sharp, 3.0));
  std::printf("BRISQUE chelsea: sharp %.2f, blur σ=3 %.2f\n", s0, s3);
  EXPECT_NEAR(s0, 2.1, 1.0);
  EXPECT_NEAR(s3, 70.2, 2.0);
}

TEST(Brisque, BlurRaisesScoreOnRepoTexture) {
  // scripts/install-deps installs opencv-data: a missing model is a broken set-up, not a skip.
  ASSERT_TRUE(brisque_models_present()) << "opencv-data is not installed (scripts/install-deps)";
  // fuze_uv.jpg is a photographic texture. (examples/spot/spot_texture.png, a painted texture with
  // flat areas, already scores ~90 sharp and saturates at 100 blurred: not a useful fixture.)
  const Image sharp = read_rgb(std::string(E3D_TEST_DATA_DIR) + "/fuze/fuze_uv.jpg");
  const double s0 = brisque(sharp);
  const double s3 = brisque(blur(sharp, 3.0));
  std::printf("BRISQUE fuze_uv.jpg: sharp %.2f, blur σ=3 %.2f\n", s0, s3);
  EXPECT_LT(s0 + 30.0, s3);
}

TEST(Brisque, BlurRaisesScoreOnNaturalLikeNoise) {
  // scripts/install-deps installs opencv-data: a missing model is a broken set-up, not a skip.
  ASSERT_TRUE(brisque_models_present()) << "opencv-data is not installed (scripts/install-deps)";
  const Image sharp = pink_noise(256, 12);
  const double s0 = brisque(sharp);
  const double s3 = brisque(blur(sharp, 3.0));
  std::printf("BRISQUE 1/f noise: sharp %.2f, blur σ=3 %.2f\n", s0, s3);
  EXPECT_LT(s0 + 10.0, s3);
  // Grey, RGB and RGBA inputs of the same picture agree (luma vs OpenCV's grey: within rounding).
  const Image grey = convert_channels(sharp, 1);
  EXPECT_NEAR(brisque(convert_channels(grey, 3)), brisque(grey), 0.5);
  EXPECT_DOUBLE_EQ(brisque(convert_channels(sharp, 4)), s0);
}

TEST(Brisque, MissingModelNamesFileAndPackage) {
  try {
    (void)brisque(Image(32, 32, 3, 0.5f), "/nonexistent/quality");
    ADD_FAILURE() << "no error";
  } catch (const IoError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("/nonexistent/quality/brisque_model_live.yml"), std::string::npos) << msg;
    EXPECT_NE(msg.find("opencv-data"), std::string::npos) << msg;
  }
  EXPECT_THROW((void)brisque(Image(8, 8, 3)), InputError);
  EXPECT_THROW((void)brisque(Image()), InputError);
}

// ---------------------------------------------------------------- RAPSD

TEST(Rapsd, BinsAndFrequencies) {
  const Rapsd r = rapsd(white_noise(48, 64, 1, 0.5, 0.1, 13));
  ASSERT_EQ(r.frequency.size(), 24u);
  ASSERT_EQ(r.power.size(), 24u);
  EXPECT_DOUBLE_EQ(r.frequency.front(), 1.0 / 48.0);
  EXPECT_DOUBLE_EQ(r.frequency.back(), 0.5);
}

TEST(Rapsd, WhiteNoiseIsFlatAtItsVariance) {
  const double sd = 0.1;
  for (const bool window : {true, false}) {
    const Rapsd r = rapsd(white_noise(256, 256, 1, 0.5, sd, 14), {.hann_window = window});
    double lo = 0.0;
    double hi = 0.0;
    for (std::size_t k = 8; k < 64; ++k) {
      lo += r.power[k] / 56.0;
    }
    for (std::size_t k = 64; k < 128; ++k) {
      hi += r.power[k] / 64.0;
      EXPECT_NEAR(r.power[k], sd * sd, 0.35 * sd * sd) << "bin " << k + 1;
    }
    EXPECT_NEAR(lo, sd * sd, 0.05 * sd * sd) << "window " << window;
    EXPECT_NEAR(hi, sd * sd, 0.05 * sd * sd) << "window " << window;
  }
}

TEST(Rapsd, BlurFollowsGaussianTransfer) {
  // A Gaussian blur of σ multiplies the power by exp(−4π²σ²f²).
  const Image noise = white_noise(256, 256, 1, 0.5, 0.1, 15);
  const double sigma = 2.0;
  const Rapsd r0 = rapsd(noise);
  const Rapsd r1 = rapsd(blur(noise, sigma));
  for (std::size_t k = 4; k < r0.power.size(); ++k) {
    const double f = r0.frequency[k];
    if (f > 0.15) {
      break;
    }
    const double expected =
        std::exp(-4.0 * std::numbers::pi * std::numbers::pi * sigma * sigma * f * f);
    EXPECT_NEAR(r1.power[k] / r0.power[k], expected, 0.1 * expected + 1e-3) << "f = " << f;
  }
  EXPECT_LT(r1.power.back(), 1e-6 * r0.power.back());
}

TEST(Rapsd, SinusoidLandsInItsBin) {
  // 12 cycles along x and 5 along y on 128²: radius sqrt(144 + 25) = 13.
  Image im(128, 128, 3);
  for (int y = 0; y < 128; ++y) {
    for (int x = 0; x < 128; ++x) {
      const double phase = 2.0 * std::numbers::pi * (12.0 * x + 5.0 * y) / 128.0;
      for (int c = 0; c < 3; ++c) {
        im.at(y, x, c) = static_cast<float>(0.5 + 0.2 * std::sin(phase));
      }
    }
  }
  for (const bool window : {true, false}) {
    const Rapsd r = rapsd(im, {.hann_window = window});
    const auto peak = std::max_element(r.power.begin(), r.power.end()) - r.power.begin();
    EXPECT_EQ(peak, 12) << "bin 13 is index 12";
    double total = 0.0;
    for (const double p : r.power) {
      total += p;
    }
    EXPECT_GT((r.power[11] + r.power[12] + r.power[13]) / total, 0.99);
  }
  // Non-square: 16 cycles across a width of 128 is 0.125 cycles per pixel, bin 12 of N = 96.
  Image wide(96, 128, 1);
  for (int y = 0; y < 96; ++y) {
    for (int x = 0; x < 128; ++x) {
      wide.at(y, x) =
          static_cast<float>(0.5 + 0.2 * std::cos(2.0 * std::numbers::pi * 16.0 * x / 128.0));
    }
  }
  const Rapsd rw = rapsd(wide);
  const auto peak = std::max_element(rw.power.begin(), rw.power.end()) - rw.power.begin();
  EXPECT_DOUBLE_EQ(rw.frequency[static_cast<std::size_t>(peak)], 0.125);
}

TEST(Rapsd, HighBandGap) {
  const Image sharp = pink_noise(256, 16);
  EXPECT_EQ(rapsd_high_band_gap(sharp, sharp), 0.0);
  double previous = 0.0;
  for (const double sigma : {0.5, 1.0, 2.0, 3.0}) {
    const double gap = rapsd_high_band_gap(blur(sharp, sigma), sharp);
    std::printf("RAPSD high-band gap, 1/f noise blurred σ=%.1f: %.3f\n", sigma, gap);
    EXPECT_GT(gap, previous + 0.3) << "σ = " << sigma;
    previous = gap;
  }
  // The gap is symmetric in the two images.
  EXPECT_NEAR(rapsd_high_band_gap(blur(sharp, 1.0), sharp),
              rapsd_high_band_gap(sharp, blur(sharp, 1.0)), 1e-12);
  // Constant images: finite thanks to the power floor.
  EXPECT_EQ(rapsd_high_band_gap(Image(32, 32, 1, 0.2f), Image(32, 32, 1, 0.7f)), 0.0);
}

TEST(Rapsd, BadInput) {
  EXPECT_THROW((void)rapsd(Image(3, 100, 1)), InputError);
  EXPECT_THROW((void)rapsd(Image()), InputError);
  EXPECT_THROW((void)rapsd_high_band_gap(Image(32, 32, 1), Image(32, 33, 1)), InputError);
  Image nan(32, 32, 3, 0.5f);
  nan.at(1, 1, 0) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW((void)rapsd(nan), InputError);
}

// ---------------------------------------------------------------- low-pass PSNR

TEST(LowpassPsnr, IgnoresHighFrequencyNoise) {
  const Image a = pink_noise(256, 17);
  const Image b = add(a, white_noise(256, 256, 3, 0.0, 0.05, 18));
  const double full = psnr(a, b);
  const double low = lowpass_psnr(a, b);
  std::printf("white noise sd 0.05: PSNR %.2f dB, low-pass PSNR %.2f dB\n", full, low);
  EXPECT_NEAR(full, 20.0 * std::log10(1.0 / 0.05), 0.2);
  EXPECT_GT(low, full + 20.0);
  // A low-frequency change (a constant offset) is fully seen.
  EXPECT_NEAR(lowpass_psnr(a, add(a, Image(256, 256, 3, 0.1f))), 20.0, 1e-3);
}

TEST(LowpassPsnr, SigmaIsOneThirtySecondOfWidth) {
  // Difference A·cos(2π x / 64) on a 256-wide image: σ = 8 attenuates it by exp(−2π²σ²f²);
  // the mask keeps two whole periods away from the borders.
  const int w = 256;
  const int h = 96;
  const double amp = 0.1;
  Image a(h, w, 1, 0.5f);
  Image b(h, w, 1);
  Image mask(h, w, 1, 0.0f);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      b.at(y, x) = static_cast<float>(0.5 + amp * std::cos(2.0 * std::numbers::pi * x / 64.0));
      mask.at(y, x) = (x >= 64 && x < 192 && y >= 40 && y < 56) ? 1.0f : 0.0f;
    }
  }
  const double sigma = w / 32.0;
  const double f = 1.0 / 64.0;
  const double gain = std::exp(-2.0 * std::numbers::pi * std::numbers::pi * sigma * sigma * f * f);
  const double mse = amp * amp * gain * gain / 2.0;
  EXPECT_NEAR(lowpass_psnr(a, b, &mask), 10.0 * std::log10(1.0 / mse), 0.02);
  EXPECT_THROW((void)lowpass_psnr(a, Image(h, w + 1, 1)), InputError);
}

}  // namespace
}  // namespace e3d
