#pragma once
// The texture-refinement sampler (paper section 3.2 / 4.1, DESIGN.md section 5): rectified-flow
// img2img with Euler steps on the FLUX schedule, in three variants chosen by option:
//
//   SDEdit      start from the reference noised to σ_start and denoise; nothing else.
//   HFS-SDEdit  after each Euler step while the swap is on (below), replace the latent's high
//               frequencies with those of the reference noised to the next σ (paper eq. 1–2):
//                 z̃ = (1 − σ_next) z_ref + σ_next ε,   z ← G_σ * z + (δ − G_σ) * z̃
//   NC-SDEdit   the same, low frequencies swapped instead:  z ← G_σ * z̃ + (δ − G_σ) * z
//
// then, in this order within a step,
//   masked blending (paper eq. 4) while step ≤ blend_until_step:  z ← m̃ ⊙ z + (1 − m̃) ⊙ z̃,
//     m̃ = the refinement mask area-resized to the latent (1 = refine, 0 = keep the reference);
//   the two-view grid reset: the reference (left) half of z ← the left half of z̃, every step;
// and after the last step, when color_fix_sigma > 0 (off by default, as in the paper), the colour
// fix: the final latent's low frequencies are the noise-free reference's.
// On the grid the reference half's velocity is the exact one toward the encoded reference,
// v = (z − z_ref)/σ (x̂0 = z_ref there), not the model's: that half is known, the model's estimate
// of it was only ever used through the swap's low-pass near the seam, and a model may then skip it
// (models/velocity_model.hpp; the built-in prior computes the current half alone, half the work).
// One ε per step serves the swap, the blend and the reset (drawn fresh every step by default, as
// the authors do; with fresh_noise = false the start noise is reused).
//
// Step indices i are 0-based positions in the N-step schedule; step i goes from σ_i to σ_{i+1}
// and the run executes i = start … N−1 with start = int(N − min(N·s, N)). The paper counts
// timesteps down, t = N − i (its t_s = 29 of T = 30 is i = 1, strength ≈ 0.95). "Swap until
// t_stop" is implemented as: the swap follows step i iff t = N − i > t_stop, i.e. i < N − t_stop.
// With the defaults (N = 30, strength 0.95, t_stop = 18) that is steps 1 … 11: 11 swaps, the
// "first 11–13 steps" of DESIGN.md section 5.
//
// The sampler knows nothing about the model beyond the LatentCodec and VelocityModel interfaces.
//
// Randomness: std::mt19937_64 seeded with options.seed; normals by Box–Muller from 53-bit
// uniforms (own code, not std::normal_distribution, whose algorithm differs between standard
// libraries), so a seed gives the same result with any compiler.

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>

#include "core/image.hpp"
#include "models/latent.hpp"
#include "models/latent_codec.hpp"
#include "models/velocity_model.hpp"

namespace e3d {

enum class SamplingMethod { sdedit, hfs, nc_sdedit };

// "sdedit", "hfs", "nc-sdedit" (also accepted by parse: "nc_sdedit", "hfs-sdedit").
[[nodiscard]] std::string_view method_name(SamplingMethod method);
// Throws InputError naming the accepted values.
[[nodiscard]] SamplingMethod parse_method(std::string_view name);

// The paper's defaults (section 4.1 / supplementary; DESIGN.md section 5), for FLUX-class
// backends. The built-in backend has its own (lower strength, no shift), chosen by its caller.
struct SamplerOptions {
  int steps = 30;          // N
  double strength = 0.95;  // s ∈ (0, 1]; start index int(N − min(N·s, N))
  SamplingMethod method = SamplingMethod::hfs;
  int swap_until = 18;  // t_stop: swap after step i iff N − i > t_stop
  // Gaussian σ in latent pixels at the reference latent height (σ = 4 of an 8× codec at 1024 px);
  // scaled by latent height / filter_reference_height so the cutoff is the same image fraction.
  double filter_sigma = 4.0;
  int filter_reference_height = 128;
  // Last step index whose output is mask-blended (the authors' 25 of 29). Set ≥ N − 1 to blend
  // through the last step, which makes the unmasked region exactly the encoded reference.
  int blend_until_step = 25;
  // Colour fix after the last step (restore_low_frequencies in sampler.cpp): the final latent's
  // low frequencies below a Gaussian of this σ (latent pixels at filter_reference_height, scaled
  // like filter_sigma) are replaced by the encoded reference's, z ← G * z_ref + (δ − G) * z.
  // 0 = off, the paper's sampler. The built-in backend turns it on (registry.hpp): its patch prior
  // draws on patches of the whole view, and their colours drift where the input is blurred.
  double color_fix_sigma = 0.0;
  std::uint64_t seed = 0;
  bool fresh_noise = true;  // a new ε every step (authors) or the start ε reused
  bool time_shift = true;   // FLUX's resolution-dependent shift (μ from the token count)
};

struct SamplerInput {
  // The view to refine (the coarse render): H×W×3 in [0, 1]; H, W multiples of the codec factor.
  Image image;
  // Two-view grid: the reference view (the first refined view), H×W×3, placed left of `image`.
  std::optional<Image> reference;
  // Refinement mask for `image`: H×W×1 in [0, 1] (values are clamped), 1 = refine.
  std::optional<Image> mask;
  std::string prompt;
  // Depth conditioning, H×W×1 each (see Conditioning); with a reference, both or neither.
  std::optional<Image> depth;
  std::optional<Image> reference_depth;
};

struct StepInfo {
  int step;                   // i
  int steps;                  // N
  double sigma;               // σ_i
  double sigma_next;          // σ_{i+1}
  const Latent& latent;       // z after step i (swap, blend and reset applied); the full grid
  const Latent& x0_estimate;  // x̂0 = z_i − σ_i v, the model's estimate at this step
};

// Called after every step; return false to cancel the run.
using StepCallback = std::function<bool(const StepInfo&)>;

struct SampleResult {
  // The refined view, H×W×3 in [0, 1] (the right half of the grid when a reference is given).
  // When cancelled: the decoded x̂0 of the last step run.
  Image image;
  Latent latent;  // the final latent of the whole grid
  bool cancelled = false;
  int steps_run = 0;
};

// The t_stop (SamplerOptions::swap_until) that swaps after the first `share` of the steps a run
// with `steps` and `strength` executes, rounded to the nearest step: the built-in defaults swap 12
// of their 15 steps (share 0.8, backends/registry.hpp), and a caller that moves the start (other
// steps or strength) keeps that share with this.
[[nodiscard]] int swap_until_for_share(int steps, double strength, double share = 0.8);

// Runs the sampler. Throws InputError on bad options (steps < 1, strength outside (0, 1],
// filter σ ≤ 0, colour-fix σ < 0, filter_reference_height < 1) or inputs (image not H×W×3 or
// not a multiple of the codec factor, mask/reference/depth of another size); BackendError when
// the model returns a latent of the wrong shape; whatever the codec or model throw.
[[nodiscard]] SampleResult sample(const LatentCodec& codec, const VelocityModel& model,
                                  const SamplerInput& input, const SamplerOptions& options = {},
                                  const StepCallback& on_step = {});

}  // namespace e3d
