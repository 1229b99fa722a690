#pragma once
// The built-in weight-free velocity model's prior, built from images (DESIGN.md section 8): the
// exemplar images and the self-exemplars of the image being refined, encoded with the pixel codec
// and indexed by PatchPriorVelocity (models/patch_prior.hpp). Shared by the `builtin` backend
// (backends/) and `elevate3d serve` (models/remote/server.hpp), so both build the same prior from
// the same images.

#include <memory>
#include <optional>
#include <vector>

#include "core/image.hpp"
#include "models/patch_prior.hpp"
#include "models/pixel_codec.hpp"

namespace e3d {

// The built-in prior's patch options: PatchPriorOptions' defaults (p = 7, fast search,
// N ≤ 16000, flips) with the tent aggregation at stride 3. Stride 3: a 1024×512 `enhance` run
// takes 20.7 s for its 15 steps on an idle 2-core machine (1.4 s per step; stride 2: 49 s). Tent
// rather than the trapezoid average, on bench/enhance2d (256², 4 photos, HFS, bench/RESULTS.md):
// PSNR 22.35 vs 22.36 dB at the same cost, BRISQUE 49.9 vs 55.6, RAPSD gap 4.05 vs 4.83 — the
// average blends every covering patch's posterior, retrieved for shifted windows, and blurs.
// Stride 2 (tent) gets 46.8 / 3.11 at twice the cost, the centre aggregation 37.9 / 1.80 at ~9×;
// both are one config key away (builtin.patch_aggregation, builtin.patch_stride).
[[nodiscard]] PatchPriorOptions builtin_patch_defaults();

struct PriorImages {
  // Exemplar images, H×W×3 (1 or 4 channels are converted) in [0, 1], any size; cropped to a
  // multiple of the codec's downsampling factor before encoding. Empty images are skipped.
  std::vector<Image> exemplars;
  // Usually the image being refined: its downscales by self_exemplar_factors join the prior.
  std::optional<Image> self_exemplar_source;
  std::vector<int> self_exemplar_factors = {2, 4, 8};
};

// The prior of `images` encoded with `codec`. Throws InputError when there is no image at all,
// an exemplar is smaller than the codec factor, or no exemplar is at least one patch large at the
// working resolution; what PatchPriorVelocity's constructor throws for bad options.
[[nodiscard]] std::unique_ptr<PatchPriorVelocity> make_builtin_prior(
    const PixelCodec& codec, const PriorImages& images, const PatchPriorOptions& options);

// The latents make_builtin_prior indexes: the encoded exemplars, then the self-exemplars. Split
// out so that a caller refining many images with the same exemplars encodes them once.
[[nodiscard]] std::vector<Latent> encode_exemplars(const PixelCodec& codec,
                                                   const std::vector<Image>& exemplars);
[[nodiscard]] std::unique_ptr<PatchPriorVelocity> make_builtin_prior(
    const PixelCodec& codec, std::vector<Latent> exemplar_latents,
    const std::optional<Image>& self_exemplar_source, const std::vector<int>& factors,
    const PatchPriorOptions& options);

}  // namespace e3d
