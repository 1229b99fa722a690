#include "core/image_ops.hpp"

#include <algorithm>

#include "core/error.hpp"

namespace e3d {

Image over_white(const Image& rgba) {
  if (rgba.channels() != 4) throw InputError("over_white takes an RGBA image");
  Image out(rgba.height(), rgba.width(), 3);
  const std::span<const float> in = rgba.data();
  const std::span<float> o = out.data();
  for (std::size_t p = 0; p < rgba.pixel_count(); ++p) {
    const float a = std::clamp(in[4 * p + 3], 0.0f, 1.0f);
    for (std::size_t c = 0; c < 3; ++c) o[3 * p + c] = a * in[4 * p + c] + (1.0f - a);
  }
  return out;
}

Image hconcat(const Image& left, const Image& right) {
  if (left.height() != right.height() || left.channels() != right.channels()) {
    throw InputError("hconcat: the two images differ in height or channels");
  }
  Image out(left.height(), left.width() + right.width(), left.channels());
  const auto c = static_cast<std::size_t>(left.channels());
  for (int y = 0; y < left.height(); ++y) {
    std::copy_n(left.pixel(y, 0), c * static_cast<std::size_t>(left.width()), out.pixel(y, 0));
    std::copy_n(right.pixel(y, 0), c * static_cast<std::size_t>(right.width()),
                out.pixel(y, left.width()));
  }
  return out;
}

Image crop_columns(const Image& image, int x0, int width) {
  if (x0 < 0 || width < 1 || x0 + width > image.width()) {
    throw InputError("crop_columns: columns outside the image");
  }
  Image out(image.height(), width, image.channels());
  const auto c = static_cast<std::size_t>(image.channels());
  for (int y = 0; y < image.height(); ++y) {
    std::copy_n(image.pixel(y, x0), c * static_cast<std::size_t>(width), out.pixel(y, 0));
  }
  return out;
}

}  // namespace e3d
