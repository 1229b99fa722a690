#pragma once
// Backend registry (DESIGN.md section 8): a model backend — codec, velocity model, normal
// predictor and the sampler defaults that suit it — created by name from a run config. The
// sampler never names a backend; callers hold a Backend and pass its parts to sample().
//
// Names: "builtin" — no weights, CPU only:
//   codec     PixelCodec (the image itself in [−1, 1]) at 1/working_downsample resolution;
//   velocity  PatchPriorVelocity, the exact posterior mean of the empirical 7×7 patch
//             distribution of the exemplars (see models/patch_prior.hpp; a real diffusion
//             denoiser of a smoothed empirical prior, not a learned model and not a filter);
//   normals   LuminanceReliefPredictor with its default options (models/luminance_relief.hpp):
//             band-pass luminance read as relief, a heuristic stand-in for a learned predictor;
//   defaults  builtin_sampler_defaults() below.
// The exemplars are the user's images plus, by default, self-exemplars of the image being
// refined (its ½, ¼, ⅛ downscales, whose patches are sharper versions of its own structures).
//
// "remote" — models served over the Open Inference Protocol (models/remote/remote_backend.hpp)
//   at config.remote.client.endpoint: FLUX.1-Depth-dev and Marigold-E2E on a GPU worker, or the
//   built-in models served by `elevate3d serve`. The exemplars and the self-exemplar source are
//   sent to a served velocity that declares them (the built-in one, which builds its prior with
//   the server's own patch options and self-exemplar factors: `patch` and
//   `self_exemplar_factors` below do not travel). Sampler defaults: builtin_sampler_defaults()
//   when the server says it serves the built-in models (platform "elevate3d_builtin"), else the
//   paper's SamplerOptions{}. With the built-in server, working_downsample must equal the
//   server's --downsample (checked).

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/image.hpp"
#include "diffusion/sampler.hpp"
#include "models/latent_codec.hpp"
#include "models/normal_predictor.hpp"
#include "models/patch_prior.hpp"
#include "models/remote/remote_backend.hpp"
#include "models/velocity_model.hpp"

namespace e3d {

// The built-in backend's patch options: PatchPriorOptions' defaults (p = 7, fast search,
// N ≤ 16000, flips) with the tent aggregation at stride 3. Stride 3: a 1024×512 `enhance` run
// takes 20.7 s for its 15 steps on an idle 2-core machine (1.4 s per step; stride 2: 49 s). Tent
// rather than the trapezoid average, on bench/enhance2d (256², 4 photos, HFS, bench/RESULTS.md):
// PSNR 22.35 vs 22.36 dB at the same cost, BRISQUE 49.9 vs 55.6, RAPSD gap 4.05 vs 4.83 — the
// average blends every covering patch's posterior, retrieved for shifted windows, and blurs.
// Stride 2 (tent) gets 46.8 / 3.11 at twice the cost, the centre aggregation 37.9 / 1.80 at ~9×;
// both are one config key away (builtin.patch_aggregation, builtin.patch_stride).
[[nodiscard]] PatchPriorOptions builtin_patch_defaults();

// The built-in backend's sampler defaults, from the issue-3 prototype (a local prior cannot carry
// structure through FLUX's near-pure start noise): N = 30, no time shift (μ = 0), strength 0.5,
// HFS with the swap on for the first 12 executed steps. With strength 0.5 the run starts at
// i = int(30 − 15) = 15, so the paper's t_stop = 18 (swap iff i < 12) would never swap; the swap
// limit is therefore set relative to the start: t_stop = N − (start + 12) = 3 (steps 15 … 26).
// Filter σ = 4 at latent height 128 (the same image fraction as the paper), blend until step 25.
[[nodiscard]] SamplerOptions builtin_sampler_defaults();

struct BackendConfig {
  // Exemplar images, H×W×3 (1 or 4 channels are converted) in [0, 1], any size; cropped to a
  // multiple of the working downsample before encoding.
  std::vector<Image> exemplars;
  // Usually the image being refined: its downscales by self_exemplar_factors become exemplars.
  std::optional<Image> self_exemplar_source;
  std::vector<int> self_exemplar_factors = {2, 4, 8};
  PatchPriorOptions patch = builtin_patch_defaults();
  // The pixel codec's working resolution = image size / working_downsample.
  int working_downsample = 1;
  // The "remote" backend: endpoint, model names, timeouts, retries, token, guidance.
  RemoteOptions remote;
};

struct Backend {
  std::unique_ptr<LatentCodec> codec;
  std::unique_ptr<VelocityModel> velocity;
  std::unique_ptr<NormalPredictor> normals;  // may be null for a backend without one
  SamplerOptions defaults;
};

// The registered names ("builtin", "remote").
[[nodiscard]] std::vector<std::string> backend_names();

// Creates the backend `name`. Throws InputError for an unknown name (listing the valid ones),
// for a builtin config without any exemplar image or self-exemplar source, when no exemplar is
// at least one patch large at the working resolution, or for bad options; for "remote", what
// make_remote_parts throws (BackendError when the server is down or breaks the contract).
[[nodiscard]] Backend make_backend(const std::string& name, const BackendConfig& config);

}  // namespace e3d
