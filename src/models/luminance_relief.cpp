#include "models/luminance_relief.hpp"

#include <cmath>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"

namespace e3d {

namespace {

// Gaussian blur of a CV_32F image with zero outside the image (a normalized convolution divides
// two blurs made the same way, so outside the image then counts as background). σ = 0: copy.
cv::Mat blur(const cv::Mat& src, double sigma) {
  if (sigma <= 0.0) return src.clone();
  const int radius = static_cast<int>(std::ceil(3.0 * sigma));
  cv::Mat out;
  cv::GaussianBlur(src, out, cv::Size(2 * radius + 1, 2 * radius + 1), sigma, sigma,
                   cv::BORDER_CONSTANT);
  return out;
}

// B_σ = G_σ * (m·L) / G_σ * m on foreground pixels (header, "Per foreground pixel"). A foreground
// pixel's own weight keeps the denominator positive, so no guard beyond the mask is needed.
cv::Mat normalized_blur(const cv::Mat& masked_luma, const cv::Mat& mask, double sigma) {
  const cv::Mat num = blur(masked_luma, sigma);
  const cv::Mat den = blur(mask, sigma);
  cv::Mat out;
  cv::divide(num, cv::max(den, 1e-12), out);
  return out;
}

void check_options(const LuminanceReliefOptions& o) {
  if (!std::isfinite(o.strength) || o.strength < 0.0) {
    throw InputError("luminance relief: strength must be finite and ≥ 0 (got " +
                     std::to_string(o.strength) + ")");
  }
  if (!std::isfinite(o.sigma_fine) || o.sigma_fine < 0.0) {
    throw InputError("luminance relief: sigma_fine must be finite and ≥ 0 pixels (got " +
                     std::to_string(o.sigma_fine) + ")");
  }
  if (!std::isfinite(o.sigma_coarse) || o.sigma_coarse <= o.sigma_fine || o.sigma_coarse > 256.0) {
    throw InputError("luminance relief: sigma_coarse must be greater than sigma_fine and ≤ 256 " +
                     std::string("pixels (got ") + std::to_string(o.sigma_coarse) + ")");
  }
}

}  // namespace

LuminanceReliefPredictor::LuminanceReliefPredictor(LuminanceReliefOptions options)
    : options_(options) {
  check_options(options_);
}

Image LuminanceReliefPredictor::predict(const Image& rgb, const Image& foreground) const {
  if (rgb.empty() || foreground.empty()) throw InputError("luminance relief: empty image");
  if (rgb.channels() != 3 && rgb.channels() != 4) {
    throw InputError("luminance relief: the image has " + std::to_string(rgb.channels()) +
                     " channels; give RGB or RGBA");
  }
  if (foreground.channels() != 1) {
    throw InputError("luminance relief: the foreground must have 1 channel, not " +
                     std::to_string(foreground.channels()));
  }
  const int h = rgb.height();
  const int w = rgb.width();
  if (foreground.height() != h || foreground.width() != w) {
    throw InputError("luminance relief: the foreground is " + std::to_string(foreground.width()) +
                     "×" + std::to_string(foreground.height()) + " but the image is " +
                     std::to_string(w) + "×" + std::to_string(h));
  }
  for (const float v : rgb.data()) {
    if (!std::isfinite(v)) throw InputError("luminance relief: the image holds NaN or infinity");
  }
  for (const float v : foreground.data()) {
    if (!std::isfinite(v)) {
      throw InputError("luminance relief: the foreground holds NaN or infinity");
    }
  }

  cv::Mat mask(h, w, CV_32F), masked_luma(h, w, CV_32F);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const float* p = rgb.pixel(y, x);
      const float m = foreground.at(y, x) > 0.5f ? 1.0f : 0.0f;
      mask.at<float>(y, x) = m;
      masked_luma.at<float>(y, x) = m * (0.2126f * p[0] + 0.7152f * p[1] + 0.0722f * p[2]);
    }
  }
  const cv::Mat fine = normalized_blur(masked_luma, mask, options_.sigma_fine);
  const cv::Mat coarse = normalized_blur(masked_luma, mask, options_.sigma_coarse);
  const auto strength = static_cast<float>(options_.strength);
  auto fg = [&](int y, int x) { return mask.at<float>(y, x) > 0.5f; };
  auto height = [&](int y, int x) {
    return strength * (fine.at<float>(y, x) - coarse.at<float>(y, x));
  };
  // Central difference between foreground neighbours, one-sided at the silhouette, 0 when the
  // pixel has no foreground neighbour on that axis.
  auto derivative = [&](int y, int x, int dy, int dx) -> float {
    const int y0 = y - dy, x0 = x - dx, y1 = y + dy, x1 = x + dx;
    const bool back = y0 >= 0 && x0 >= 0 && fg(y0, x0);
    const bool fwd = y1 < h && x1 < w && fg(y1, x1);
    if (back && fwd) return 0.5f * (height(y1, x1) - height(y0, x0));
    if (fwd) return height(y1, x1) - height(y, x);
    if (back) return height(y, x) - height(y0, x0);
    return 0.0f;
  };

  Image normals(h, w, 3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      float* n = normals.pixel(y, x);
      if (!fg(y, x)) {
        n[0] = 0.0f;
        n[1] = 0.0f;
        n[2] = 1.0f;
        continue;
      }
      // n ∝ (−∂h/∂c, +∂h/∂r, 1): the row axis points down, view y up (header).
      const float nx = -derivative(y, x, 0, 1);
      const float ny = derivative(y, x, 1, 0);
      const float inv = 1.0f / std::sqrt(nx * nx + ny * ny + 1.0f);
      n[0] = nx * inv;
      n[1] = ny * inv;
      n[2] = inv;
    }
  }
  return normals;
}

}  // namespace e3d
