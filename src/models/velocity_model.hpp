#pragma once
// VelocityModel: the interface of a rectified-flow denoiser (DESIGN.md sections 5 and 8).
//
// Convention: x_t = (1 − σ) x_0 + σ ε, and the model returns the velocity v = ε − x_0 (its
// estimate of it), so that x̂_0 = x_t − σ v and an Euler step is x ← x + (σ_next − σ) v.
// σ ∈ (0, 1]; σ = 0 is never passed (the last step goes to σ = 0, it does not start there).

#include <optional>
#include <string>

#include "core/image.hpp"
#include "models/latent.hpp"

namespace e3d {

// How the latent is laid out in views. columns = 1: one view fills the latent. columns = 2: the
// two-view grid of DESIGN.md section 5, [reference | current] side by side, each half W/2 wide,
// reference (the first refined view) on the left.
struct GridLayout {
  int columns = 1;
  friend bool operator==(const GridLayout&, const GridLayout&) = default;
};

struct Conditioning {
  // Text prompt (DESIGN.md section 5 gives the fixed prefix); may be empty.
  std::string prompt;
  // Depth conditioning for backends that take it: an image of the model's whole input (the full
  // grid when layout.columns = 2), H×W×1 disparity in [0, 1], background 0 (DESIGN.md section 5).
  std::optional<Image> depth;
  GridLayout layout;
};

class VelocityModel {
 public:
  virtual ~VelocityModel() = default;

  // v(x_t, σ, conditioning): same shape as x_t. Implementations may keep caches between calls
  // (mutable members); a single instance is called by one sampler at a time unless it documents
  // otherwise. Throws InputError on a latent of the wrong channel count, BackendError on failure.
  // With layout.columns = 2 the sampler (diffusion/sampler.hpp) replaces the reference half's
  // velocity by the exact one toward the encoded reference, so a model may leave that half's
  // values unspecified and compute only what the current half needs.
  [[nodiscard]] virtual Latent velocity(const Latent& x_t, double sigma,
                                        const Conditioning& conditioning) const = 0;
};

}  // namespace e3d
