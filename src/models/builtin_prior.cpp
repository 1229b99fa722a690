#include "models/builtin_prior.hpp"

#include <algorithm>
#include <string>
#include <utility>

#include "core/error.hpp"

namespace e3d {

namespace {

// Top-left crop to a multiple of f in both dimensions, as 3 channels.
Image crop_to_multiple(const Image& image, int f) {
  const Image rgb = image.channels() == 3 ? image : convert_channels(image, 3);
  const int h = rgb.height() / f * f;
  const int w = rgb.width() / f * f;
  if (h == rgb.height() && w == rgb.width()) return rgb;
  if (h == 0 || w == 0) {
    throw InputError("exemplar image " + std::to_string(rgb.width()) + "×" +
                     std::to_string(rgb.height()) + " is smaller than the working downsample " +
                     std::to_string(f));
  }
  Image out(h, w, 3);
  for (int y = 0; y < h; ++y) std::copy_n(rgb.pixel(y, 0), w * 3, out.pixel(y, 0));
  return out;
}

}  // namespace

PatchPriorOptions builtin_patch_defaults() {
  PatchPriorOptions o;
  o.aggregation = PatchAggregation::tent;
  o.stride = 3;
  return o;
}

std::vector<Latent> encode_exemplars(const PixelCodec& codec, const std::vector<Image>& exemplars) {
  std::vector<Latent> latents;
  for (const Image& e : exemplars) {
    if (e.empty()) continue;
    latents.push_back(codec.encode(crop_to_multiple(e, codec.downsampling_factor())));
  }
  return latents;
}

std::unique_ptr<PatchPriorVelocity> make_builtin_prior(
    const PixelCodec& codec, std::vector<Latent> latents,
    const std::optional<Image>& self_exemplar_source, const std::vector<int>& factors,
    const PatchPriorOptions& options) {
  if (latents.empty() && !self_exemplar_source) {
    throw InputError(
        "the built-in prior needs exemplar images or a self-exemplar source (the input image)");
  }
  if (self_exemplar_source) {
    const Latent z =
        codec.encode(crop_to_multiple(*self_exemplar_source, codec.downsampling_factor()));
    for (Latent& s : self_exemplars(z, factors, options.patch_size)) {
      latents.push_back(std::move(s));
    }
  }
  if (latents.empty()) throw InputError("the built-in prior got no usable exemplar image");
  return std::make_unique<PatchPriorVelocity>(latents, options);
}

std::unique_ptr<PatchPriorVelocity> make_builtin_prior(const PixelCodec& codec,
                                                       const PriorImages& images,
                                                       const PatchPriorOptions& options) {
  return make_builtin_prior(codec, encode_exemplars(codec, images.exemplars),
                            images.self_exemplar_source, images.self_exemplar_factors, options);
}

}  // namespace e3d
