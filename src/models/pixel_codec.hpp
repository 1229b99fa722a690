#pragma once
// PixelCodec: the built-in backend's LatentCodec (DESIGN.md section 8) — no autoencoder, the
// latent is the image itself, mapped from [0, 1] to [−1, 1] (the range VAE-based samplers assume),
// optionally at a reduced working resolution.
//
// encode: H×W×3 in [0, 1] → (H/f)×(W/f)×3 in [−1, 1], area-averaged (cv::INTER_AREA) when f > 1.
// decode: h×w×3 → (h·f)×(w·f)×3, (z + 1)/2 clamped to [0, 1], bilinearly upsampled when f > 1.
// With f = 1 decode(encode(x)) == x up to float rounding (≤ 1 ulp of the [−1, 1] mapping).

#include "models/latent_codec.hpp"

namespace e3d {

struct PixelCodecOptions {
  // Working resolution = input size / downsample. 1 = full resolution.
  int downsample = 1;
};

class PixelCodec final : public LatentCodec {
 public:
  // Throws InputError when downsample < 1.
  explicit PixelCodec(PixelCodecOptions options = {});

  [[nodiscard]] Latent encode(const Image& rgb) const override;
  [[nodiscard]] Image decode(const Latent& latent) const override;
  [[nodiscard]] int downsampling_factor() const override { return options_.downsample; }
  [[nodiscard]] int channels() const override { return 3; }

 private:
  PixelCodecOptions options_;
};

}  // namespace e3d
