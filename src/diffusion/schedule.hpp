#pragma once
// The FLUX noise schedule (DESIGN.md section 5) as a small value object, separate from the sampler.
//
// σ_i for i = 0 … N−1 is linspace(1, 1/N, N), optionally time-shifted by
//   σ' = e^μ / (e^μ + (1/σ − 1)),   μ = L·m + b,  m = (1.15 − 0.5)/(4096 − 256),  b = 0.5 − 256·m,
// with L = (H/16)(W/16) latent tokens of an H×W image (FLUX: 8× VAE, 2×2 patches); σ_N = 0 is
// appended, so a schedule holds N + 1 values, strictly decreasing from σ_0 = 1 to σ_N = 0.
// An img2img run of strength s starts at index int(N − min(N·s, N)) and runs steps start … N−1.

#include <vector>

namespace e3d {

struct ScheduleOptions {
  int steps = 30;          // N
  bool time_shift = true;  // false: μ = 0 (no shift), for backends that are not FLUX-like
};

// μ = L·m + b with L = (H/16)(W/16) (DESIGN.md §5; FLUX's resolution-dependent shift, a line
// through (256 tokens, 0.5) and (4096 tokens, 1.15), extrapolated beyond them).
// Throws InputError when a dimension is not positive.
[[nodiscard]] double flux_mu(int image_height, int image_width);

// σ' = e^μ / (e^μ + (1/σ − 1)) (DESIGN.md §5). σ ∈ (0, 1]; σ = 1 maps to 1, μ = 0 is the identity.
[[nodiscard]] double shift_sigma(double sigma, double mu);

// int(N − min(N·s, N)) (DESIGN.md §5, as diffusers' img2img computes it).
// Throws InputError when N < 1 or s is outside (0, 1].
[[nodiscard]] int start_index(int steps, double strength);

class FluxSchedule {
 public:
  // Schedule for an H×W image (the size the model sees, e.g. the 1024×2048 grid).
  // Throws InputError when steps < 1 or a dimension is not positive.
  FluxSchedule(int image_height, int image_width, ScheduleOptions options = {});

  [[nodiscard]] int steps() const { return static_cast<int>(sigmas_.size()) - 1; }
  // σ_i for i ∈ [0, N]; σ_N = 0.
  [[nodiscard]] double sigma(int i) const { return sigmas_.at(static_cast<std::size_t>(i)); }
  [[nodiscard]] const std::vector<double>& sigmas() const { return sigmas_; }
  // The μ used (0 when the shift is off).
  [[nodiscard]] double mu() const { return mu_; }

 private:
  double mu_ = 0.0;
  std::vector<double> sigmas_;
};

}  // namespace e3d
