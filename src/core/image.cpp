#include "core/image.hpp"

#include <sys/mman.h>
#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <new>
#include <string>

#include <opencv2/core.hpp>

#include "core/error.hpp"

namespace e3d {

namespace detail {

namespace {

constexpr std::size_t kHugePage = std::size_t{2} << 20;
constexpr std::size_t kHugeThreshold = std::size_t{2} << 20;

}  // namespace

void* allocate_pixels(std::size_t bytes) {
  if (bytes < kHugeThreshold) return ::operator new(bytes);
  const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
  void* p = std::aligned_alloc(kHugePage, rounded);
  if (p == nullptr) throw std::bad_alloc();
  // Advice only: where transparent huge pages are off this is a no-op.
  ::madvise(p, rounded, MADV_HUGEPAGE);
  return p;
}

void free_pixels(void* p, std::size_t bytes) noexcept {
  if (bytes < kHugeThreshold) {
    ::operator delete(p);
  } else {
    std::free(p);
  }
}

}  // namespace detail

namespace {

RasterShape checked_image_shape(int height, int width, int channels) {
  if (height <= 0 || width <= 0) {
    throw InputError("image size " + std::to_string(width) + "x" + std::to_string(height) +
                     " is not positive");
  }
  if (channels != 1 && channels != 3 && channels != 4) {
    throw InputError("image with " + std::to_string(channels) +
                     " channels is not supported (1, 3 or 4)");
  }
  if (static_cast<std::size_t>(height) * static_cast<std::size_t>(width) > Image::kMaxPixels) {
    throw InputError("image size " + std::to_string(width) + "x" + std::to_string(height) +
                     " exceeds the limit of 16384x16384 pixels");
  }
  return {height, width, channels};
}

}  // namespace

Image::Image(int height, int width, int channels, float fill)
    : Raster(checked_image_shape(height, width, channels), fill) {}

cv::Mat to_mat(const Image& image) {
  if (image.empty()) return {};
  cv::Mat mat(image.height(), image.width(), CV_32FC(image.channels()));
  // cv::Mat rows of a freshly allocated matrix are contiguous.
  std::memcpy(mat.data, image.data().data(), image.data().size() * sizeof(float));
  return mat;
}

Image from_mat(const cv::Mat& mat) {
  if (mat.empty()) throw InputError("cannot convert an empty cv::Mat to an image");
  const int channels = mat.channels();
  if (channels != 1 && channels != 3 && channels != 4) {
    throw InputError("cv::Mat with " + std::to_string(channels) + " channels is not supported");
  }
  double scale = 1.0;
  switch (mat.depth()) {
    case CV_8U:
      scale = 1.0 / 255.0;
      break;
    case CV_16U:
      scale = 1.0 / 65535.0;
      break;
    case CV_32F:
      scale = 1.0;
      break;
    case CV_64F:
      scale = 1.0;
      break;
    default:
      throw InputError("cv::Mat depth " + std::to_string(mat.depth()) +
                       " is not supported (8U, 16U, 32F, 64F)");
  }
  cv::Mat f;
  mat.convertTo(f, CV_32F, scale);
  Image image(f.rows, f.cols, channels);
  const std::size_t row_floats =
      static_cast<std::size_t>(f.cols) * static_cast<std::size_t>(channels);
  for (int y = 0; y < f.rows; ++y) {
    std::memcpy(image.pixel(y, 0), f.ptr<float>(y), row_floats * sizeof(float));
  }
  return image;
}

Image convert_channels(const Image& image, int channels) {
  if (image.channels() == channels) return image;
  Image out(image.height(), image.width(), channels, 1.0f);
  const int in_c = image.channels();
  for (int y = 0; y < image.height(); ++y) {
    for (int x = 0; x < image.width(); ++x) {
      const float* p = image.pixel(y, x);
      float* q = out.pixel(y, x);
      if (channels == 1) {
        q[0] = in_c == 1 ? p[0] : 0.2126f * p[0] + 0.7152f * p[1] + 0.0722f * p[2];
      } else {
        for (int c = 0; c < 3; ++c) q[c] = in_c == 1 ? p[0] : p[c];
        if (channels == 4) q[3] = in_c == 4 ? p[3] : 1.0f;
      }
    }
  }
  return out;
}

}  // namespace e3d
