#pragma once
// Image: an H×W×C float32 raster, C ∈ {1, 3, 4}, stored row-major and interleaved
// (index ((y · W) + x) · C + c). Conventions (DESIGN.md section 2): row 0 is the top, x grows to
// the right, colour is in [0, 1] with channels in RGB(A) order, alpha is straight (not
// premultiplied). Values are not clamped: depth maps hold +inf on the background, normals hold [−1,
// 1].
//
// Image is a value type: copying copies the pixels.

#include <cstddef>
#include <span>
#include <vector>

namespace cv {
class Mat;
}

namespace e3d {

namespace detail {

// Raw storage for pixel buffers. Buffers of 2 MiB and more are 2 MiB-aligned and advised for
// transparent huge pages: a fresh 2048² G-buffer is ~270 MiB, and touching it in 4 KiB pages
// costs more than rendering into it on these VMs (bench/RESULTS.md). Smaller buffers come
// from operator new. Throws std::bad_alloc.
void* allocate_pixels(std::size_t bytes);
void free_pixels(void* p, std::size_t bytes) noexcept;

template <typename T>
struct PixelAllocator {
  using value_type = T;
  PixelAllocator() = default;
  template <typename U>
  PixelAllocator(const PixelAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) { return static_cast<T*>(allocate_pixels(n * sizeof(T))); }
  void deallocate(T* p, std::size_t n) noexcept { free_pixels(p, n * sizeof(T)); }
  friend bool operator==(const PixelAllocator&, const PixelAllocator&) { return true; }
};

}  // namespace detail

class Image {
 public:
  Image() = default;
  // Throws InputError when a dimension is not positive, the channel count is not 1, 3 or 4, or the
  // image would exceed kMaxPixels.
  Image(int height, int width, int channels, float fill = 0.0f);

  // Upper bound on width × height accepted anywhere (16384², 268M pixels): a larger request is
  // almost always a corrupt header, and refusing it keeps a hostile file from exhausting memory.
  static constexpr std::size_t kMaxPixels = std::size_t{16384} * 16384;

  [[nodiscard]] int height() const { return height_; }
  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int channels() const { return channels_; }
  [[nodiscard]] bool empty() const { return pixels_.empty(); }
  [[nodiscard]] std::size_t pixel_count() const {
    return static_cast<std::size_t>(height_) * static_cast<std::size_t>(width_);
  }

  [[nodiscard]] float& at(int y, int x, int c = 0) { return pixels_[index(y, x, c)]; }
  [[nodiscard]] float at(int y, int x, int c = 0) const { return pixels_[index(y, x, c)]; }
  // Pointer to the C channels of pixel (y, x).
  [[nodiscard]] float* pixel(int y, int x) { return pixels_.data() + index(y, x, 0); }
  [[nodiscard]] const float* pixel(int y, int x) const { return pixels_.data() + index(y, x, 0); }

  [[nodiscard]] std::span<float> data() { return pixels_; }
  [[nodiscard]] std::span<const float> data() const { return pixels_; }

  friend bool operator==(const Image&, const Image&) = default;

 private:
  [[nodiscard]] std::size_t index(int y, int x, int c) const {
    return (static_cast<std::size_t>(y) * static_cast<std::size_t>(width_) +
            static_cast<std::size_t>(x)) *
               static_cast<std::size_t>(channels_) +
           static_cast<std::size_t>(c);
  }

  int height_ = 0;
  int width_ = 0;
  int channels_ = 0;
  std::vector<float, detail::PixelAllocator<float>> pixels_;
};

// Copies an Image into a new cv::Mat of type CV_32FC(C), channels kept in RGB(A) order.
cv::Mat to_mat(const Image& image);

// Copies a cv::Mat into an Image. Accepts 1, 3 or 4 channels of depth CV_8U (scaled by 1/255),
// CV_16U (scaled by 1/65535) or CV_32F (copied). The channel order is taken as it is: callers that
// hold OpenCV's BGR order convert first. Throws InputError on any other type.
Image from_mat(const cv::Mat& mat);

// Returns a copy with `channels` channels: 1 → 3 replicates, 3 → 4 adds alpha 1, 4 → 3 drops
// alpha, 3/4 → 1 takes Rec. 709 luma of RGB. Same count returns a copy.
Image convert_channels(const Image& image, int channels);

}  // namespace e3d
