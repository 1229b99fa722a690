#include "geometry/l0_smoothing.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "core/error.hpp"

namespace e3d {
namespace {

void check_same_shape(const Image& a, const Image& b, const char* what) {
  if (a.height() != b.height() || a.width() != b.width() || a.channels() != b.channels()) {
    throw InputError(std::string("l0 smoothing: ") + what + " have different shapes (" +
                     std::to_string(a.height()) + "x" + std::to_string(a.width()) + "x" +
                     std::to_string(a.channels()) + " vs " + std::to_string(b.height()) + "x" +
                     std::to_string(b.width()) + "x" + std::to_string(b.channels()) + ")");
  }
}

void check_options(const L0Options& o) {
  if (!(o.lambda > 0.0) || !std::isfinite(o.lambda)) {
    throw InputError("l0 smoothing: lambda must be positive and finite, got " +
                     std::to_string(o.lambda));
  }
  if (!(o.kappa > 1.0) || !std::isfinite(o.kappa)) {
    throw InputError("l0 smoothing: kappa must be > 1, got " + std::to_string(o.kappa));
  }
  if (!(o.beta_max >= 2.0 * o.lambda) || !std::isfinite(o.beta_max)) {
    throw InputError("l0 smoothing: beta_max must be finite and >= 2*lambda, got " +
                     std::to_string(o.beta_max));
  }
}

using Planes = std::vector<cv::Mat>;  // one H×W CV_64F plane per channel

Planes to_planes(const Image& image) {
  Planes planes(static_cast<std::size_t>(image.channels()));
  for (int c = 0; c < image.channels(); ++c) {
    cv::Mat m(image.height(), image.width(), CV_64F);
    for (int y = 0; y < image.height(); ++y) {
      auto* row = m.ptr<double>(y);
      const float* src = image.pixel(y, 0);
      for (int x = 0; x < image.width(); ++x) row[x] = src[x * image.channels() + c];
    }
    planes[static_cast<std::size_t>(c)] = m;
  }
  return planes;
}

Image from_planes(const Planes& planes) {
  const int C = static_cast<int>(planes.size());
  Image out(planes[0].rows, planes[0].cols, C);
  for (int c = 0; c < C; ++c) {
    for (int y = 0; y < out.height(); ++y) {
      const auto* row = planes[static_cast<std::size_t>(c)].ptr<double>(y);
      float* dst = out.pixel(y, 0);
      for (int x = 0; x < out.width(); ++x) dst[x * C + c] = static_cast<float>(row[x]);
    }
  }
  return out;
}

// |F(∂x)|² + |F(∂y)|² of the periodic forward differences: 2 − 2 cos(2πk/N) per axis.
cv::Mat difference_spectrum(int height, int width) {
  cv::Mat d(height, width, CV_64F);
  for (int y = 0; y < height; ++y) {
    const double wy = 2.0 - 2.0 * std::cos(2.0 * std::numbers::pi * y / height);
    auto* row = d.ptr<double>(y);
    for (int x = 0; x < width; ++x) {
      row[x] = wy + 2.0 - 2.0 * std::cos(2.0 * std::numbers::pi * x / width);
    }
  }
  return d;
}

// Periodic forward differences of one plane.
void forward_differences(const cv::Mat& s, cv::Mat& gx, cv::Mat& gy) {
  const int H = s.rows;
  const int W = s.cols;
  gx.create(H, W, CV_64F);
  gy.create(H, W, CV_64F);
  for (int y = 0; y < H; ++y) {
    const auto* row = s.ptr<double>(y);
    const auto* below = s.ptr<double>((y + 1) % H);
    auto* hx = gx.ptr<double>(y);
    auto* vy = gy.ptr<double>(y);
    for (int x = 0; x + 1 < W; ++x) hx[x] = row[x + 1] - row[x];
    hx[W - 1] = row[0] - row[W - 1];
    for (int x = 0; x < W; ++x) vy[x] = below[x] - row[x];
  }
}

// Eq. 12 on planes: zero (h, v) of every pixel whose Σ_c h² + v² ≤ threshold.
void threshold_planes(Planes& h, Planes& v, double threshold) {
  const int H = h[0].rows;
  const int W = h[0].cols;
  std::vector<double> sum(static_cast<std::size_t>(W));
  for (int y = 0; y < H; ++y) {
    std::fill(sum.begin(), sum.end(), 0.0);
    for (std::size_t c = 0; c < h.size(); ++c) {
      const auto* hr = h[c].ptr<double>(y);
      const auto* vr = v[c].ptr<double>(y);
      for (int x = 0; x < W; ++x) sum[static_cast<std::size_t>(x)] += hr[x] * hr[x] + vr[x] * vr[x];
    }
    for (std::size_t c = 0; c < h.size(); ++c) {
      auto* hr = h[c].ptr<double>(y);
      auto* vr = v[c].ptr<double>(y);
      for (int x = 0; x < W; ++x) {
        if (sum[static_cast<std::size_t>(x)] <= threshold) {
          hr[x] = 0.0;
          vr[x] = 0.0;
        }
      }
    }
  }
}

// Eq. 8 for one plane, given the input's spectrum: S = F⁻¹[(F(I) + β F(∂xᵀh + ∂yᵀv)) / (1 + β D)].
// ∂xᵀ h (x) = h(x − 1) − h(x) for the periodic forward difference.
void solve_plane(const cv::Mat& input_spectrum, const cv::Mat& h, const cv::Mat& v,
                 const cv::Mat& dspec, double beta, cv::Mat& div, cv::Mat& spectrum, cv::Mat& out) {
  const int H = h.rows;
  const int W = h.cols;
  div.create(H, W, CV_64F);
  for (int y = 0; y < H; ++y) {
    const auto* hr = h.ptr<double>(y);
    const auto* vr = v.ptr<double>(y);
    const auto* above = v.ptr<double>((y + H - 1) % H);
    auto* d = div.ptr<double>(y);
    d[0] = hr[W - 1] - hr[0];
    for (int x = 1; x < W; ++x) d[x] = hr[x - 1] - hr[x];
    for (int x = 0; x < W; ++x) d[x] += above[x] - vr[x];
  }
  cv::dft(div, spectrum, cv::DFT_COMPLEX_OUTPUT);
  for (int y = 0; y < H; ++y) {
    auto* sp = spectrum.ptr<cv::Vec2d>(y);
    const auto* in = input_spectrum.ptr<cv::Vec2d>(y);
    const auto* dr = dspec.ptr<double>(y);
    for (int x = 0; x < W; ++x) {
      const double scale = 1.0 / (1.0 + beta * dr[x]);
      sp[x][0] = (in[x][0] + beta * sp[x][0]) * scale;
      sp[x][1] = (in[x][1] + beta * sp[x][1]) * scale;
    }
  }
  cv::idft(spectrum, out, cv::DFT_SCALE | cv::DFT_REAL_OUTPUT);
}

}  // namespace

void l0_threshold_gradients(Image& gx, Image& gy, double lambda, double beta) {
  check_same_shape(gx, gy, "the x and y gradients");
  Planes h = to_planes(gx);
  Planes v = to_planes(gy);
  threshold_planes(h, v, lambda / beta);
  gx = from_planes(h);
  gy = from_planes(v);
}

Image l0_solve_image(const Image& input, const Image& h, const Image& v, double beta) {
  check_same_shape(input, h, "the input and h");
  check_same_shape(input, v, "the input and v");
  const cv::Mat dspec = difference_spectrum(input.height(), input.width());
  const Planes in = to_planes(input);
  const Planes hp = to_planes(h);
  const Planes vp = to_planes(v);
  Planes out(in.size());
  cv::Mat div;
  cv::Mat spectrum;
  for (std::size_t c = 0; c < in.size(); ++c) {
    cv::Mat input_spectrum;
    cv::dft(in[c], input_spectrum, cv::DFT_COMPLEX_OUTPUT);
    solve_plane(input_spectrum, hp[c], vp[c], dspec, beta, div, spectrum, out[c]);
  }
  return from_planes(out);
}

double l0_energy(const Image& smoothed, const Image& input, double lambda, double zero_tolerance) {
  check_same_shape(smoothed, input, "the smoothed image and the input");
  const int H = input.height();
  const int W = input.width();
  const int C = input.channels();
  double data = 0.0;
  std::size_t count = 0;
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      double grad = 0.0;
      for (int c = 0; c < C; ++c) {
        const double d = static_cast<double>(smoothed.at(y, x, c)) - input.at(y, x, c);
        data += d * d;
        grad +=
            std::abs(static_cast<double>(smoothed.at(y, (x + 1) % W, c)) - smoothed.at(y, x, c)) +
            std::abs(static_cast<double>(smoothed.at((y + 1) % H, x, c)) - smoothed.at(y, x, c));
      }
      if (grad > zero_tolerance) ++count;
    }
  }
  return data + lambda * static_cast<double>(count);
}

Image l0_smooth(const Image& image, const L0Options& options) {
  check_options(options);
  if (image.empty()) throw InputError("l0 smoothing: the image is empty");
  for (const float value : image.data()) {
    if (!std::isfinite(value)) throw InputError("l0 smoothing: the image has a non-finite value");
  }
  const std::size_t C = static_cast<std::size_t>(image.channels());
  const cv::Mat dspec = difference_spectrum(image.height(), image.width());
  Planes s = to_planes(image);
  Planes spectra(C);
  for (std::size_t c = 0; c < C; ++c) cv::dft(s[c], spectra[c], cv::DFT_COMPLEX_OUTPUT);
  Planes h(C);
  Planes v(C);
  cv::Mat div;
  cv::Mat spectrum;
  for (double beta = 2.0 * options.lambda; beta <= options.beta_max; beta *= options.kappa) {
    for (std::size_t c = 0; c < C; ++c) forward_differences(s[c], h[c], v[c]);
    threshold_planes(h, v, options.lambda / beta);
    for (std::size_t c = 0; c < C; ++c)
      solve_plane(spectra[c], h[c], v[c], dspec, beta, div, spectrum, s[c]);
  }
  return from_planes(s);
}

Image l0_smooth_normals(const Image& normals, const Image& foreground, const L0Options& options) {
  check_options(options);
  if (normals.empty() || normals.channels() != 3) {
    throw InputError("l0 smoothing: normals must be a non-empty HxWx3 image");
  }
  if (foreground.height() != normals.height() || foreground.width() != normals.width() ||
      foreground.channels() != 1) {
    throw InputError("l0 smoothing: the foreground mask must be HxWx1 of the normal map's size");
  }
  const int H = normals.height();
  const int W = normals.width();

  // Background = nonzero for distanceTransform (distances are measured to the nearest zero pixel,
  // i.e. to the nearest foreground pixel); each foreground pixel gets its own label.
  cv::Mat background(H, W, CV_8U);
  std::size_t fg_count = 0;
  for (int y = 0; y < H; ++y) {
    auto* row = background.ptr<std::uint8_t>(y);
    for (int x = 0; x < W; ++x) {
      const bool fg = foreground.at(y, x) > 0.5f;
      row[x] = fg ? 0 : 255;
      if (fg) {
        ++fg_count;
        for (int c = 0; c < 3; ++c) {
          if (!std::isfinite(normals.at(y, x, c))) {
            throw InputError("l0 smoothing: non-finite normal at pixel (" + std::to_string(x) +
                             ", " + std::to_string(y) + ")");
          }
        }
      }
    }
  }
  if (fg_count == 0) return normals;

  Image encoded(H, W, 3);
  if (fg_count == normals.pixel_count()) {
    for (int y = 0; y < H; ++y) {
      for (int x = 0; x < W; ++x) {
        for (int c = 0; c < 3; ++c) encoded.at(y, x, c) = 0.5f * (normals.at(y, x, c) + 1.0f);
      }
    }
  } else {
    cv::Mat distance;
    cv::Mat labels;
    cv::distanceTransform(background, distance, labels, cv::DIST_L2, cv::DIST_MASK_5,
                          cv::DIST_LABEL_PIXEL);
    // Label → source pixel, read back from the foreground pixels themselves rather than relying
    // on the order in which OpenCV numbers them.
    double max_label = 0.0;
    cv::minMaxLoc(labels, nullptr, &max_label);
    std::vector<int> source(static_cast<std::size_t>(max_label) + 1, -1);
    for (int y = 0; y < H; ++y) {
      for (int x = 0; x < W; ++x) {
        if (foreground.at(y, x) > 0.5f) {
          source[static_cast<std::size_t>(labels.at<int>(y, x))] = y * W + x;
        }
      }
    }
    for (int y = 0; y < H; ++y) {
      for (int x = 0; x < W; ++x) {
        int sy = y;
        int sx = x;
        if (!(foreground.at(y, x) > 0.5f)) {
          const int src = source[static_cast<std::size_t>(labels.at<int>(y, x))];
          sy = src / W;
          sx = src % W;
        }
        for (int c = 0; c < 3; ++c) encoded.at(y, x, c) = 0.5f * (normals.at(sy, sx, c) + 1.0f);
      }
    }
  }

  const Image smoothed = l0_smooth(encoded, options);
  Image out = normals;
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      if (!(foreground.at(y, x) > 0.5f)) continue;
      double n[3];
      double len2 = 0.0;
      for (int c = 0; c < 3; ++c) {
        n[c] = 2.0 * smoothed.at(y, x, c) - 1.0;
        len2 += n[c] * n[c];
      }
      const double len = std::sqrt(len2);
      if (len < 1e-8) {
        out.at(y, x, 0) = 0.0f;
        out.at(y, x, 1) = 0.0f;
        out.at(y, x, 2) = 1.0f;
        continue;
      }
      for (int c = 0; c < 3; ++c) out.at(y, x, c) = static_cast<float>(n[c] / len);
    }
  }
  return out;
}

}  // namespace e3d
