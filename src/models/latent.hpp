#pragma once
// Latent: an H×W×C float32 tensor, the value a LatentCodec produces and a VelocityModel consumes.
// Stored row-major and interleaved like e3d::Image (index ((y · W) + x) · C + c), but with any
// channel count ≥ 1: FLUX's VAE latents have 16 channels, the built-in pixel codec's have 3.
// Latent is a value type: copying copies the data. The arithmetic helpers below require equal
// shapes and throw InputError otherwise.

#include <cstddef>
#include <span>
#include <vector>

#include "core/image.hpp"

namespace e3d {

class Latent {
 public:
  Latent() = default;
  // Throws InputError when a dimension is not positive.
  Latent(int height, int width, int channels, float fill = 0.0f);

  [[nodiscard]] int height() const { return height_; }
  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int channels() const { return channels_; }
  [[nodiscard]] bool empty() const { return data_.empty(); }
  [[nodiscard]] std::size_t size() const { return data_.size(); }

  [[nodiscard]] float& at(int y, int x, int c = 0) { return data_[index(y, x, c)]; }
  [[nodiscard]] float at(int y, int x, int c = 0) const { return data_[index(y, x, c)]; }
  // Pointer to the C channels of pixel (y, x).
  [[nodiscard]] float* pixel(int y, int x) { return data_.data() + index(y, x, 0); }
  [[nodiscard]] const float* pixel(int y, int x) const { return data_.data() + index(y, x, 0); }

  [[nodiscard]] std::span<float> data() { return data_; }
  [[nodiscard]] std::span<const float> data() const { return data_; }

  friend bool operator==(const Latent&, const Latent&) = default;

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
  std::vector<float> data_;
};

// True when a and b have the same height, width and channel count.
[[nodiscard]] bool same_shape(const Latent& a, const Latent& b);

// a + b, a − b, s · a (element-wise).
[[nodiscard]] Latent operator+(const Latent& a, const Latent& b);
[[nodiscard]] Latent operator-(const Latent& a, const Latent& b);
[[nodiscard]] Latent operator*(double s, const Latent& a);

// y ← y + s · x, in place.
void axpy(double s, const Latent& x, Latent& y);

// Rectified-flow interpolation (DESIGN.md section 5): (1 − σ) x0 + σ ε.
[[nodiscard]] Latent noised(const Latent& x0, const Latent& eps, double sigma);

// Element-wise m ⊙ a + (1 − m) ⊙ b, with m an H×W×1 latent broadcast over the channels of a and b.
[[nodiscard]] Latent masked_blend(const Latent& mask, const Latent& a, const Latent& b);

// Columns [x0, x0 + width) of z, all rows and channels. Throws InputError when out of range.
[[nodiscard]] Latent crop_columns(const Latent& z, int x0, int width);

// Writes `part` into z starting at column x0 (same height and channels).
void paste_columns(const Latent& part, int x0, Latent& z);

// Root-mean-square difference over all elements.
[[nodiscard]] double rmse(const Latent& a, const Latent& b);

// Element-wise copies between Image and Latent (same layout). to_image requires C ∈ {1, 3, 4}.
[[nodiscard]] Latent latent_from_image(const Image& image);
[[nodiscard]] Image image_from_latent(const Latent& latent);

}  // namespace e3d
