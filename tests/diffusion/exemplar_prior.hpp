#pragma once
// Test fixture: the exact rectified-flow velocity of a global empirical prior — the data
// distribution is a handful of exemplar latents E_i, equally likely. For x_t = (1 − σ) x0 + σ ε,
//   w_i ∝ exp(−‖x_t − (1 − σ) E_i‖² / (2σ²)),   x̂0 = Σ w_i E_i,   v = (x_t − x̂0) / σ.
// Sampling its ODE from pure noise must end on one exemplar: the closed-form "optimal denoiser".

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "models/latent.hpp"
#include "models/velocity_model.hpp"

namespace e3d::testing {

class GlobalExemplarPrior final : public VelocityModel {
 public:
  explicit GlobalExemplarPrior(std::vector<Latent> exemplars) : exemplars_(std::move(exemplars)) {}

  [[nodiscard]] std::vector<double> weights(const Latent& x_t, double sigma) const {
    std::vector<double> logw(exemplars_.size());
    const double a = 1.0 - sigma;
    for (std::size_t i = 0; i < exemplars_.size(); ++i) {
      double d2 = 0.0;
      auto xe = exemplars_[i].data();
      auto xt = x_t.data();
      for (std::size_t k = 0; k < xt.size(); ++k) {
        const double d = static_cast<double>(xt[k]) - a * static_cast<double>(xe[k]);
        d2 += d * d;
      }
      logw[i] = -d2 / (2.0 * sigma * sigma);
    }
    const double top = *std::max_element(logw.begin(), logw.end());
    double sum = 0.0;
    for (double& l : logw) sum += (l = std::exp(l - top));
    for (double& l : logw) l /= sum;
    return logw;
  }

  [[nodiscard]] Latent x0_estimate(const Latent& x_t, double sigma) const {
    const std::vector<double> w = weights(x_t, sigma);
    Latent x0(x_t.height(), x_t.width(), x_t.channels());
    for (std::size_t i = 0; i < exemplars_.size(); ++i) axpy(w[i], exemplars_[i], x0);
    return x0;
  }

  [[nodiscard]] Latent velocity(const Latent& x_t, double sigma,
                                const Conditioning& /*conditioning*/) const override {
    return (1.0 / sigma) * (x_t - x0_estimate(x_t, sigma));
  }

  [[nodiscard]] const std::vector<Latent>& exemplars() const { return exemplars_; }

 private:
  std::vector<Latent> exemplars_;
};

}  // namespace e3d::testing
