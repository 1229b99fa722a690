#include "diffusion/schedule.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.hpp"

namespace e3d {

double flux_mu(int image_height, int image_width) {
  if (image_height <= 0 || image_width <= 0) {
    throw InputError("flux_mu: image size must be positive, got " + std::to_string(image_width) +
                     "x" + std::to_string(image_height));
  }
  // DESIGN.md §5: the slope and intercept of FLUX's shift line.
  const double m = (1.15 - 0.5) / (4096.0 - 256.0);
  const double b = 0.5 - 256.0 * m;
  // Integer division as FLUX computes its token grid (a 16-pixel patch per token).
  const double tokens =
      static_cast<double>(image_height / 16) * static_cast<double>(image_width / 16);
  return tokens * m + b;
}

double shift_sigma(double sigma, double mu) {
  // DESIGN.md §5: σ' = e^μ / (e^μ + (1/σ − 1)).
  const double e = std::exp(mu);
  return e / (e + (1.0 / sigma - 1.0));
}

int start_index(int steps, double strength) {
  if (steps < 1) throw InputError("steps must be at least 1, got " + std::to_string(steps));
  if (!(strength > 0.0 && strength <= 1.0)) {
    throw InputError("strength must be in (0, 1], got " + std::to_string(strength));
  }
  const double n = static_cast<double>(steps);
  // DESIGN.md §5: int(N − min(N·s, N)).
  return static_cast<int>(n - std::min(n * strength, n));
}

FluxSchedule::FluxSchedule(int image_height, int image_width, ScheduleOptions options) {
  if (options.steps < 1) {
    throw InputError("steps must be at least 1, got " + std::to_string(options.steps));
  }
  mu_ = options.time_shift ? flux_mu(image_height, image_width) : 0.0;
  if (image_height <= 0 || image_width <= 0) {
    throw InputError("FluxSchedule: image size must be positive");
  }
  const int n = options.steps;
  sigmas_.resize(static_cast<std::size_t>(n) + 1);
  for (int i = 0; i < n; ++i) {
    // linspace(1, 1/N, N); N = 1 gives the single value 1.
    const double s =
        n == 1 ? 1.0 : 1.0 + (1.0 / n - 1.0) * static_cast<double>(i) / static_cast<double>(n - 1);
    sigmas_[static_cast<std::size_t>(i)] = options.time_shift ? shift_sigma(s, mu_) : s;
  }
  sigmas_.back() = 0.0;
}

}  // namespace e3d
