#pragma once
// Raster: the storage and access that Image (core/image.hpp) and Latent (models/latent.hpp)
// share, an H×W×C float32 array stored row-major and interleaved (index ((y · W) + x) · C + c).
// The two types differ only in what they accept (an Image has 1, 3 or 4 channels and a size
// limit, a Latent any channel count) and in what they mean, so each checks its shape and then
// hands it to this base. A value type: copying copies the values.

#include <cstddef>
#include <span>
#include <vector>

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

// A shape already checked by the derived type's constructor.
struct RasterShape {
  int height = 0;
  int width = 0;
  int channels = 0;
};

class Raster {
 public:
  [[nodiscard]] int height() const { return height_; }
  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int channels() const { return channels_; }
  [[nodiscard]] bool empty() const { return values_.empty(); }
  [[nodiscard]] std::size_t pixel_count() const {
    return static_cast<std::size_t>(height_) * static_cast<std::size_t>(width_);
  }
  // Number of floats: pixel_count() · channels().
  [[nodiscard]] std::size_t size() const { return values_.size(); }

  [[nodiscard]] float& at(int y, int x, int c = 0) { return values_[index(y, x, c)]; }
  [[nodiscard]] float at(int y, int x, int c = 0) const { return values_[index(y, x, c)]; }
  // Pointer to the C channels of pixel (y, x).
  [[nodiscard]] float* pixel(int y, int x) { return values_.data() + index(y, x, 0); }
  [[nodiscard]] const float* pixel(int y, int x) const { return values_.data() + index(y, x, 0); }

  [[nodiscard]] std::span<float> data() { return values_; }
  [[nodiscard]] std::span<const float> data() const { return values_; }

  friend bool operator==(const Raster&, const Raster&) = default;

 protected:
  Raster() = default;
  Raster(RasterShape shape, float fill)
      : height_(shape.height),
        width_(shape.width),
        channels_(shape.channels),
        values_(pixel_count() * static_cast<std::size_t>(shape.channels), fill) {}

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
  std::vector<float, detail::PixelAllocator<float>> values_;
};

}  // namespace e3d
