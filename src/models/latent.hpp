#pragma once
// Latent: an H×W×C float32 tensor, the value a LatentCodec produces and a VelocityModel consumes.
// The same storage as e3d::Image (core/raster.hpp: row-major, interleaved), but with any
// channel count ≥ 1: FLUX's VAE latents have 16 channels, the built-in pixel codec's have 3.
// Latent is a value type: copying copies the data. The arithmetic helpers below require equal
// shapes and throw InputError otherwise.

#include <cstddef>
#include <span>
#include <vector>

#include "core/image.hpp"
#include "core/raster.hpp"

namespace e3d {

class Latent : public Raster {
 public:
  Latent() = default;
  // Throws InputError when a dimension is not positive.
  Latent(int height, int width, int channels, float fill = 0.0f);

  friend bool operator==(const Latent&, const Latent&) = default;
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
