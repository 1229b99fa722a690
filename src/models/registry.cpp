#include "models/registry.hpp"

#include <algorithm>
#include <utility>

#include "core/error.hpp"
#include "models/luminance_relief.hpp"
#include "models/pixel_codec.hpp"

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

Backend make_builtin(const BackendConfig& config) {
  if (config.working_downsample < 1) throw InputError("working downsample must be ≥ 1");
  if (config.exemplars.empty() && !config.self_exemplar_source) {
    throw InputError(
        "the builtin backend needs exemplar images or a self-exemplar source (the input image)");
  }
  Backend b;
  b.codec = std::make_unique<PixelCodec>(PixelCodecOptions{config.working_downsample});
  std::vector<Latent> latents;
  for (const Image& e : config.exemplars) {
    if (e.empty()) continue;
    latents.push_back(b.codec->encode(crop_to_multiple(e, config.working_downsample)));
  }
  if (config.self_exemplar_source) {
    const Latent z =
        b.codec->encode(crop_to_multiple(*config.self_exemplar_source, config.working_downsample));
    for (Latent& s : self_exemplars(z, config.self_exemplar_factors, config.patch.patch_size)) {
      latents.push_back(std::move(s));
    }
  }
  if (latents.empty()) throw InputError("the builtin backend got no usable exemplar image");
  b.velocity = std::make_unique<PatchPriorVelocity>(latents, config.patch);
  b.normals = std::make_unique<LuminanceReliefPredictor>();
  b.defaults = builtin_sampler_defaults();
  return b;
}

Backend make_remote(const BackendConfig& config) {
  if (config.working_downsample < 1) throw InputError("working downsample must be ≥ 1");
  RemoteExemplars ex;
  for (const Image& e : config.exemplars) {
    if (!e.empty()) ex.exemplars.push_back(e);
  }
  ex.self_exemplar_source = config.self_exemplar_source;
  RemoteParts parts = make_remote_parts(config.remote, ex);
  const bool builtin = parts.velocity_platform == kBuiltinPlatform;
  if (builtin && parts.codec->downsampling_factor() != config.working_downsample) {
    throw InputError("the built-in server at " + config.remote.client.endpoint +
                     " works at downsample " + std::to_string(parts.codec->downsampling_factor()) +
                     ", this run asks for " + std::to_string(config.working_downsample) +
                     "; start `elevate3d serve` with the same --downsample");
  }
  Backend b;
  b.codec = std::move(parts.codec);
  b.velocity = std::move(parts.velocity);
  b.normals = std::move(parts.normals);
  b.defaults = builtin ? builtin_sampler_defaults() : SamplerOptions{};
  return b;
}

}  // namespace

PatchPriorOptions builtin_patch_defaults() {
  PatchPriorOptions o;
  o.aggregation = PatchAggregation::tent;
  o.stride = 3;
  return o;
}

SamplerOptions builtin_sampler_defaults() {
  SamplerOptions o;
  o.steps = 30;
  o.strength = 0.5;
  o.method = SamplingMethod::hfs;
  o.time_shift = false;
  o.swap_until = 3;  // start 15 → swaps after steps 15 … 26 (12 steps); see the header
  return o;
}

std::vector<std::string> backend_names() { return {"builtin", "remote"}; }

Backend make_backend(const std::string& name, const BackendConfig& config) {
  if (name == "builtin") return make_builtin(config);
  if (name == "remote") return make_remote(config);
  std::string valid;
  for (const std::string& n : backend_names()) valid += (valid.empty() ? "" : ", ") + n;
  throw InputError("unknown model backend '" + name + "'; valid names: " + valid);
}

}  // namespace e3d
