#include "models/latent.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.hpp"

namespace e3d {

namespace {

std::string shape_text(const Latent& z) {
  return std::to_string(z.height()) + "x" + std::to_string(z.width()) + "x" +
         std::to_string(z.channels());
}

void require_same_shape(const Latent& a, const Latent& b, const char* what) {
  if (!same_shape(a, b)) {
    throw InputError(std::string(what) + ": latent shapes differ (" + shape_text(a) + " vs " +
                     shape_text(b) + ")");
  }
}

RasterShape checked_latent_shape(int height, int width, int channels) {
  if (height <= 0 || width <= 0 || channels <= 0) {
    throw InputError("Latent: dimensions must be positive, got " + std::to_string(height) + "x" +
                     std::to_string(width) + "x" + std::to_string(channels));
  }
  return {height, width, channels};
}

}  // namespace

Latent::Latent(int height, int width, int channels, float fill)
    : Raster(checked_latent_shape(height, width, channels), fill) {}

bool same_shape(const Latent& a, const Latent& b) {
  return a.height() == b.height() && a.width() == b.width() && a.channels() == b.channels();
}

Latent operator+(const Latent& a, const Latent& b) {
  require_same_shape(a, b, "latent +");
  Latent out = a;
  axpy(1.0, b, out);
  return out;
}

Latent operator-(const Latent& a, const Latent& b) {
  require_same_shape(a, b, "latent -");
  Latent out = a;
  axpy(-1.0, b, out);
  return out;
}

Latent operator*(double s, const Latent& a) {
  Latent out = a;
  const auto f = static_cast<float>(s);
  for (float& v : out.data()) v *= f;
  return out;
}

void axpy(double s, const Latent& x, Latent& y) {
  require_same_shape(x, y, "axpy");
  const auto f = static_cast<float>(s);
  auto xd = x.data();
  auto yd = y.data();
  for (std::size_t i = 0; i < yd.size(); ++i) yd[i] += f * xd[i];
}

Latent noised(const Latent& x0, const Latent& eps, double sigma) {
  require_same_shape(x0, eps, "noised");
  Latent out = x0;
  const auto a = static_cast<float>(1.0 - sigma);
  const auto b = static_cast<float>(sigma);
  auto xd = x0.data();
  auto ed = eps.data();
  auto od = out.data();
  for (std::size_t i = 0; i < od.size(); ++i) od[i] = a * xd[i] + b * ed[i];
  return out;
}

Latent masked_blend(const Latent& mask, const Latent& a, const Latent& b) {
  require_same_shape(a, b, "masked_blend");
  if (mask.height() != a.height() || mask.width() != a.width() || mask.channels() != 1) {
    throw InputError("masked_blend: mask must be " + std::to_string(a.height()) + "x" +
                     std::to_string(a.width()) + "x1, got " + shape_text(mask));
  }
  Latent out = a;
  const int c = a.channels();
  for (int y = 0; y < a.height(); ++y) {
    for (int x = 0; x < a.width(); ++x) {
      const float m = mask.at(y, x);
      for (int k = 0; k < c; ++k) out.at(y, x, k) = m * a.at(y, x, k) + (1.0f - m) * b.at(y, x, k);
    }
  }
  return out;
}

Latent crop_columns(const Latent& z, int x0, int width) {
  if (x0 < 0 || width <= 0 || x0 + width > z.width()) {
    throw InputError("crop_columns: columns [" + std::to_string(x0) + ", " +
                     std::to_string(x0 + width) + ") outside a latent of width " +
                     std::to_string(z.width()));
  }
  Latent out(z.height(), width, z.channels());
  const auto row = static_cast<std::size_t>(width) * static_cast<std::size_t>(z.channels());
  for (int y = 0; y < z.height(); ++y) {
    std::copy_n(z.pixel(y, x0), row, out.pixel(y, 0));
  }
  return out;
}

void paste_columns(const Latent& part, int x0, Latent& z) {
  if (part.height() != z.height() || part.channels() != z.channels() || x0 < 0 ||
      x0 + part.width() > z.width()) {
    throw InputError("paste_columns: a " + shape_text(part) + " part does not fit a " +
                     shape_text(z) + " latent at column " + std::to_string(x0));
  }
  const auto row = static_cast<std::size_t>(part.width()) * static_cast<std::size_t>(z.channels());
  for (int y = 0; y < z.height(); ++y) std::copy_n(part.pixel(y, 0), row, z.pixel(y, x0));
}

double rmse(const Latent& a, const Latent& b) {
  require_same_shape(a, b, "rmse");
  if (a.empty()) return 0.0;
  double sum = 0.0;
  auto ad = a.data();
  auto bd = b.data();
  for (std::size_t i = 0; i < ad.size(); ++i) {
    const double d = static_cast<double>(ad[i]) - static_cast<double>(bd[i]);
    sum += d * d;
  }
  return std::sqrt(sum / static_cast<double>(ad.size()));
}

Latent latent_from_image(const Image& image) {
  if (image.empty()) throw InputError("latent_from_image: empty image");
  Latent out(image.height(), image.width(), image.channels());
  std::copy(image.data().begin(), image.data().end(), out.data().begin());
  return out;
}

Image image_from_latent(const Latent& latent) {
  if (latent.empty()) throw InputError("image_from_latent: empty latent");
  Image out(latent.height(), latent.width(), latent.channels());  // checks C ∈ {1, 3, 4}
  std::copy(latent.data().begin(), latent.data().end(), out.data().begin());
  return out;
}

}  // namespace e3d
