#pragma once
// LatentCodec: the interface of an image autoencoder (DESIGN.md section 8): a VAE for FLUX-class
// backends, the identity in pixel space for the built-in one. The sampler only sees this interface.
//
// Shapes: encode takes an H×W×3 RGB image in [0, 1] (DESIGN.md section 2) and returns a
// (H/f)×(W/f)×C latent, f = downsampling_factor(), C = channels(); decode is its inverse and
// returns an (h·f)×(w·f)×3 image in [0, 1]. H and W must be multiples of f.

#include "core/image.hpp"
#include "models/latent.hpp"

namespace e3d {

class LatentCodec {
 public:
  virtual ~LatentCodec() = default;

  // Throws InputError when the image is not 3-channel or its size is not a multiple of the factor;
  // BackendError when the backend fails.
  [[nodiscard]] virtual Latent encode(const Image& rgb) const = 0;
  // Throws InputError when the latent has the wrong channel count; BackendError on failure.
  [[nodiscard]] virtual Image decode(const Latent& latent) const = 0;

  // Image pixels per latent pixel along each axis (8 for FLUX's VAE).
  [[nodiscard]] virtual int downsampling_factor() const = 0;
  // Latent channel count (16 for FLUX's VAE).
  [[nodiscard]] virtual int channels() const = 0;
};

}  // namespace e3d
