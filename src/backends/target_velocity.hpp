#pragma once
// The exact rectified-flow velocity toward a known target latent x0 (velocity_model.hpp's
// convention x_t = (1 − σ) x0 + σ ε): v = (x_t − x0)/σ, so x̂0 = x_t − σ v = x0 at every step and
// an Euler run to σ = 0 lands on x0. The identity and reference backends (backends/backend.hpp)
// are this model with the target they define; it is not a learned model of anything.

#include <string>
#include <utility>

#include "core/error.hpp"
#include "models/velocity_model.hpp"

namespace e3d {

class TargetVelocity final : public VelocityModel {
 public:
  explicit TargetVelocity(Latent target) : target_(std::move(target)) {}

  // Throws InputError when x_t is not the target's shape or σ ∉ (0, 1].
  [[nodiscard]] Latent velocity(const Latent& x_t, double sigma,
                                const Conditioning& /*conditioning*/) const override {
    if (!same_shape(x_t, target_)) {
      throw InputError("target velocity: the latent is " + std::to_string(x_t.width()) + "×" +
                       std::to_string(x_t.height()) + "×" + std::to_string(x_t.channels()) +
                       ", the target " + std::to_string(target_.width()) + "×" +
                       std::to_string(target_.height()) + "×" + std::to_string(target_.channels()));
    }
    if (!(sigma > 0.0 && sigma <= 1.0)) {
      throw InputError("target velocity: σ must be in (0, 1], got " + std::to_string(sigma));
    }
    Latent v(x_t.height(), x_t.width(), x_t.channels());
    const auto x = x_t.data();
    const auto t = target_.data();
    const auto out = v.data();
    const float inv = static_cast<float>(1.0 / sigma);
    for (std::size_t i = 0; i < out.size(); ++i) out[i] = (x[i] - t[i]) * inv;
    return v;
  }

 private:
  Latent target_;
};

}  // namespace e3d
