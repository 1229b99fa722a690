#include "eval/image_metrics.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/quality/qualitybrisque.hpp>
#include <string>
#include <system_error>

#include "core/error.hpp"

namespace e3d {

namespace {

// Colour channels a metric reads: alpha (the 4th channel) never counts.
int colour_channels(const Image& image) { return image.channels() == 4 ? 3 : image.channels(); }

std::string shape_text(const Image& image) {
  return std::to_string(image.height()) + "×" + std::to_string(image.width()) + "×" +
         std::to_string(image.channels());
}

void check_image(const Image& image, const char* metric, const char* name) {
  if (image.empty()) {
    throw InputError(std::string(metric) + ": image '" + name + "' is empty");
  }
  const int cc = colour_channels(image);
  for (int y = 0; y < image.height(); ++y) {
    for (int x = 0; x < image.width(); ++x) {
      const float* p = image.pixel(y, x);
      for (int c = 0; c < cc; ++c) {
        if (!std::isfinite(p[c])) {
          throw InputError(std::string(metric) + ": image '" + name +
                           "' holds a non-finite value (" + std::to_string(p[c]) + ") at row " +
                           std::to_string(y) + ", column " + std::to_string(x) + ", channel " +
                           std::to_string(c));
        }
      }
    }
  }
}

void check_pair(const Image& a, const Image& b, const char* metric) {
  check_image(a, metric, "a");
  check_image(b, metric, "b");
  if (a.height() != b.height() || a.width() != b.width() || a.channels() != b.channels()) {
    throw InputError(std::string(metric) + ": the images differ in shape (" + shape_text(a) +
                     " vs " + shape_text(b) + "); both must be H×W×C alike");
  }
}

void check_mask(const Image* mask, const Image& image, const char* metric) {
  if (mask == nullptr) {
    return;
  }
  if (mask->empty() || mask->channels() != 1 || mask->height() != image.height() ||
      mask->width() != image.width()) {
    throw InputError(std::string(metric) + ": the mask is " + shape_text(*mask) + " but must be " +
                     std::to_string(image.height()) + "×" + std::to_string(image.width()) +
                     "×1 like the images");
  }
  for (const float v : mask->data()) {
    if (!std::isfinite(v)) {
      throw InputError(std::string(metric) + ": the mask holds a non-finite value");
    }
  }
}

bool selected(const Image* mask, int y, int x) { return mask == nullptr || mask->at(y, x) > 0.5f; }

// PSNR = 10·log10(peak² / MSE) (e.g. Gonzalez & Woods, Digital Image Processing, or
// Wikipedia's "Peak signal-to-noise ratio"); +inf for MSE = 0.
double psnr_from_mse(double mse, double peak) {
  if (mse <= 0.0) {
    return std::numeric_limits<double>::infinity();
  }
  return 10.0 * std::log10(peak * peak / mse);
}

// Wang et al. 2004, eq. (13): SSIM from the local means, variances and covariance.
double ssim_from_statistics(double mx, double my, double vxx, double vyy, double cxy, double c1,
                            double c2) {
  return ((2.0 * mx * my + c1) * (2.0 * cxy + c2)) / ((mx * mx + my * my + c1) * (vxx + vyy + c2));
}

constexpr int kSsimWindow = 11;     // Wang et al. 2004, section III.C
constexpr double kSsimSigma = 1.5;  // Gaussian window σ
constexpr double kSsimK1 = 0.01;
constexpr double kSsimK2 = 0.03;
constexpr double kSsimRange = 1.0;  // L for [0, 1] images
constexpr int kSsimHalf = kSsimWindow / 2;

cv::Mat channel_as_double(const Image& image, int channel) {
  cv::Mat m(image.height(), image.width(), CV_64F);
  for (int y = 0; y < image.height(); ++y) {
    auto* row = m.ptr<double>(y);
    for (int x = 0; x < image.width(); ++x) {
      row[x] = image.at(y, x, channel);
    }
  }
  return m;
}

// Sum and count of the SSIM map of one channel over the selected interior pixels.
void ssim_channel(const Image& a, const Image& b, int channel, const Image* mask, double& sum,
                  std::size_t& count) {
  const cv::Mat x = channel_as_double(a, channel);
  const cv::Mat y = channel_as_double(b, channel);
  const cv::Mat g = cv::getGaussianKernel(kSsimWindow, kSsimSigma, CV_64F);
  // Only the interior (window fully inside) is read, so the border mode does not matter.
  auto filter = [&g](const cv::Mat& in) {
    cv::Mat out;
    cv::sepFilter2D(in, out, CV_64F, g, g, cv::Point(-1, -1), 0.0, cv::BORDER_REFLECT_101);
    return out;
  };
  const cv::Mat mx = filter(x);
  const cv::Mat my = filter(y);
  const cv::Mat exx = filter(x.mul(x));
  const cv::Mat eyy = filter(y.mul(y));
  const cv::Mat exy = filter(x.mul(y));
  const double c1 = (kSsimK1 * kSsimRange) * (kSsimK1 * kSsimRange);
  const double c2 = (kSsimK2 * kSsimRange) * (kSsimK2 * kSsimRange);
  for (int r = kSsimHalf; r < a.height() - kSsimHalf; ++r) {
    for (int c = kSsimHalf; c < a.width() - kSsimHalf; ++c) {
      if (!selected(mask, r, c)) {
        continue;
      }
      const double ux = mx.at<double>(r, c);
      const double uy = my.at<double>(r, c);
      const double vxx = exx.at<double>(r, c) - ux * ux;
      const double vyy = eyy.at<double>(r, c) - uy * uy;
      const double cxy = exy.at<double>(r, c) - ux * uy;
      sum += ssim_from_statistics(ux, uy, vxx, vyy, cxy, c1, c2);
      ++count;
    }
  }
}

// Luma as a single-channel image (a copy for C = 1).
Image luma_of(const Image& image) { return convert_channels(image, 1); }

// Periodic Hann window, w(i) = sin²(π i / n) (Harris 1978, "On the use of windows for harmonic
// analysis with the discrete Fourier transform").
double hann(int i, int n) {
  const double s = std::sin(std::numbers::pi * static_cast<double>(i) / static_cast<double>(n));
  return s * s;
}

constexpr double kPowerFloor = 1e-20;

}  // namespace

double psnr(const Image& a, const Image& b, const Image* mask, double peak) {
  check_pair(a, b, "psnr");
  check_mask(mask, a, "psnr");
  if (!(peak > 0.0) || !std::isfinite(peak)) {
    throw InputError("psnr: the peak value must be positive and finite, got " +
                     std::to_string(peak));
  }
  const int cc = colour_channels(a);
  double sum = 0.0;
  std::size_t count = 0;
  for (int y = 0; y < a.height(); ++y) {
    for (int x = 0; x < a.width(); ++x) {
      if (!selected(mask, y, x)) {
        continue;
      }
      const float* p = a.pixel(y, x);
      const float* q = b.pixel(y, x);
      for (int c = 0; c < cc; ++c) {
        const double d = static_cast<double>(p[c]) - static_cast<double>(q[c]);
        sum += d * d;
      }
      count += static_cast<std::size_t>(cc);
    }
  }
  if (count == 0) {
    throw InputError("psnr: the mask selects no pixel (none is > 0.5)");
  }
  return psnr_from_mse(sum / static_cast<double>(count), peak);
}

double ssim(const Image& a, const Image& b, const Image* mask, const SsimOptions& options) {
  check_pair(a, b, "ssim");
  check_mask(mask, a, "ssim");
  if (a.height() < kSsimWindow || a.width() < kSsimWindow) {
    throw InputError("ssim: the images are " + shape_text(a) + " but must be at least 11×11 (" +
                     "the Gaussian window of Wang et al. 2004)");
  }
  double sum = 0.0;
  std::size_t count = 0;
  if (options.luma) {
    ssim_channel(luma_of(a), luma_of(b), 0, mask, sum, count);
  } else {
    // Equal-weight channel average = mean over all (pixel, channel) values, the same pixel set
    // being used for every channel.
    for (int c = 0; c < colour_channels(a); ++c) {
      ssim_channel(a, b, c, mask, sum, count);
    }
  }
  if (count == 0) {
    throw InputError("ssim: the mask selects no pixel at least 5 pixels away from the border");
  }
  return sum / static_cast<double>(count);
}

double brisque(const Image& image, const std::filesystem::path& model_dir) {
  check_image(image, "brisque", "image");
  if (image.height() < 16 || image.width() < 16) {
    throw InputError("brisque: the image is " + shape_text(image) + " but must be at least 16×16");
  }
  const std::filesystem::path model = model_dir / "brisque_model_live.yml";
  const std::filesystem::path range = model_dir / "brisque_range_live.yml";
  for (const auto& file : {model, range}) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(file, ec)) {
      throw IoError("brisque: model file " + file.string() +
                    " not found; install Debian's opencv-data package (apt-get install "
                    "opencv-data), which ships it in /usr/share/opencv4/quality/");
    }
  }
  // OpenCV's BRISQUE converts BGR(A) or grey to grey and scales by 1/255 whatever the depth, so
  // it must get 8-bit values in 0…255: quantise here, as an image file would be.
  const int cc = colour_channels(image);
  cv::Mat mat(image.height(), image.width(), cc == 1 ? CV_8UC1 : CV_8UC3);
  for (int y = 0; y < image.height(); ++y) {
    auto* row = mat.ptr<unsigned char>(y);
    for (int x = 0; x < image.width(); ++x) {
      const float* p = image.pixel(y, x);
      for (int c = 0; c < cc; ++c) {
        const float v = std::clamp(p[c], 0.0f, 1.0f);
        // RGB → BGR: channel c goes to position cc − 1 − c.
        row[x * cc + (cc - 1 - c)] = static_cast<unsigned char>(std::lround(v * 255.0f));
      }
    }
  }
  try {
    const cv::Scalar score =
        cv::quality::QualityBRISQUE::compute(mat, model.string(), range.string());
    return score[0];
  } catch (const cv::Exception& e) {
    throw Error(std::string("brisque: OpenCV failed: ") + e.what());
  }
}

Rapsd rapsd(const Image& image, const RapsdOptions& options) {
  check_image(image, "rapsd", "image");
  const int h = image.height();
  const int w = image.width();
  const int n = std::min(h, w);
  if (n < 4) {
    throw InputError("rapsd: the image is " + shape_text(image) +
                     " but its shorter side must be at least 4 pixels");
  }
  const Image luma = luma_of(image);

  std::vector<double> wy(static_cast<std::size_t>(h), 1.0);
  std::vector<double> wx(static_cast<std::size_t>(w), 1.0);
  if (options.hann_window) {
    for (int y = 0; y < h; ++y) {
      wy[static_cast<std::size_t>(y)] = hann(y, h);
    }
    for (int x = 0; x < w; ++x) {
      wx[static_cast<std::size_t>(x)] = hann(x, w);
    }
  }
  // Subtracting the window-weighted mean makes the windowed signal sum to 0, so no DC leaks into
  // the low bins.
  double sw = 0.0;
  double sw2 = 0.0;
  double swl = 0.0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const double wgt = wy[static_cast<std::size_t>(y)] * wx[static_cast<std::size_t>(x)];
      sw += wgt;
      sw2 += wgt * wgt;
      swl += wgt * luma.at(y, x);
    }
  }
  const double mean = swl / sw;
  cv::Mat signal(h, w, CV_64F);
  for (int y = 0; y < h; ++y) {
    auto* row = signal.ptr<double>(y);
    for (int x = 0; x < w; ++x) {
      row[x] = wy[static_cast<std::size_t>(y)] * wx[static_cast<std::size_t>(x)] *
               (luma.at(y, x) - mean);
    }
  }
  cv::Mat spectrum;
  cv::dft(signal, spectrum, cv::DFT_COMPLEX_OUTPUT);

  const int bins = n / 2;
  std::vector<double> sum(static_cast<std::size_t>(bins), 0.0);
  std::vector<std::size_t> count(static_cast<std::size_t>(bins), 0);
  for (int v = 0; v < h; ++v) {
    const double fy = static_cast<double>(v <= h / 2 ? v : v - h) / static_cast<double>(h);
    const auto* row = spectrum.ptr<cv::Vec2d>(v);
    for (int u = 0; u < w; ++u) {
      const double fx = static_cast<double>(u <= w / 2 ? u : u - w) / static_cast<double>(w);
      const double r = static_cast<double>(n) * std::sqrt(fx * fx + fy * fy);
      const auto k = static_cast<long>(std::floor(r + 0.5));
      if (k < 1 || k > bins) {
        continue;
      }
      const double re = row[u][0];
      const double im = row[u][1];
      sum[static_cast<std::size_t>(k - 1)] += (re * re + im * im) / sw2;
      ++count[static_cast<std::size_t>(k - 1)];
    }
  }
  Rapsd out;
  out.frequency.resize(static_cast<std::size_t>(bins));
  out.power.resize(static_cast<std::size_t>(bins));
  for (int k = 1; k <= bins; ++k) {
    const auto i = static_cast<std::size_t>(k - 1);
    out.frequency[i] = static_cast<double>(k) / static_cast<double>(n);
    out.power[i] = count[i] > 0 ? sum[i] / static_cast<double>(count[i]) : 0.0;
  }
  return out;
}

double rapsd_high_band_gap(const Image& out, const Image& ref, const RapsdOptions& options) {
  check_image(out, "rapsd_high_band_gap", "out");
  check_image(ref, "rapsd_high_band_gap", "ref");
  if (out.height() != ref.height() || out.width() != ref.width()) {
    throw InputError("rapsd_high_band_gap: the images differ in size (" + shape_text(out) + " vs " +
                     shape_text(ref) + ")");
  }
  const Rapsd po = rapsd(out, options);
  const Rapsd pr = rapsd(ref, options);
  const std::size_t bins = po.power.size();
  double sum = 0.0;
  std::size_t count = 0;
  for (std::size_t k = 1; k <= bins; ++k) {
    if (2 * k <= bins) {
      continue;  // lower half of the radial range
    }
    const double lo = std::log(std::max(po.power[k - 1], kPowerFloor));
    const double lr = std::log(std::max(pr.power[k - 1], kPowerFloor));
    sum += std::abs(lo - lr);
    ++count;
  }
  return sum / static_cast<double>(count);
}

double lowpass_psnr(const Image& a, const Image& b, const Image* mask, double peak) {
  check_pair(a, b, "lowpass_psnr");
  check_mask(mask, a, "lowpass_psnr");
  const double sigma = static_cast<double>(a.width()) / 32.0;
  const int ksize = 2 * static_cast<int>(std::ceil(4.0 * sigma)) + 1;
  auto blur = [&](const Image& image) {
    cv::Mat out;
    cv::GaussianBlur(to_mat(image), out, cv::Size(ksize, ksize), sigma, sigma,
                     cv::BORDER_REFLECT_101);
    return from_mat(out);
  };
  return psnr(blur(a), blur(b), mask, peak);
}

}  // namespace e3d
