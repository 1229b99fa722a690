#pragma once
// Gaussian low-pass / high-pass split of a latent, the G_σ of HFS-SDEdit (paper eq. 2,
// DESIGN.md section 5), applied per channel in the frequency domain (FFTW, periodic boundary, as
// the authors' FFT-based filter).
//
// Transfer function on normalized frequencies f = (f_x, f_y) in cycles per latent pixel
// (f_x = k_x / W, f_y = k_y / H, k wrapped to [−N/2, N/2)):
//   H(f) = exp(−½ |f|² / f_c²),   f_c = 1 / (2π σ)
// — exactly the Fourier transform of a spatial Gaussian of standard deviation σ latent pixels.
// The paper's σ = 4 for an 8× codec at 1024 px is the authors' mask exp(−½ f²/0.04²).

#include <memory>

#include "models/latent.hpp"

namespace e3d {

// f_c = 1/(2π σ) cycles per latent pixel. Throws InputError when σ ≤ 0.
[[nodiscard]] double cutoff_frequency(double sigma);

// The closed-form transfer function exp(−½ (f_x² + f_y²) / f_c²).
[[nodiscard]] double gaussian_transfer(double fx, double fy, double sigma);

// The paper's σ is given for a reference latent height (128 = 1024 px / 8×). To keep the cutoff
// the same fraction of the image for another codec or resolution, σ scales with the latent height
// of one view (the height, because a two-view grid widens the latent but not the view):
//   σ = σ_ref · latent_height / reference_latent_height.
// Then f_c · latent_height (the cutoff in cycles per image height) is unchanged.
// Throws InputError when an argument is not positive.
[[nodiscard]] double scale_sigma_to_latent(double sigma_ref, int latent_height,
                                           int reference_latent_height = 128);

class GaussianFilter {
 public:
  // A filter for H×W×C latents with a Gaussian of σ latent pixels. Creates the FFTW plans once
  // (under a process-wide lock: FFTW's planner is not thread-safe); lowpass/highpass may then be
  // called concurrently. Throws InputError on a non-positive size or σ ≤ 0.
  GaussianFilter(int height, int width, int channels, double sigma);
  ~GaussianFilter();
  GaussianFilter(const GaussianFilter&) = delete;
  GaussianFilter& operator=(const GaussianFilter&) = delete;
  GaussianFilter(GaussianFilter&&) noexcept;
  GaussianFilter& operator=(GaussianFilter&&) noexcept;

  // G_σ * z. Throws InputError when z's shape is not the filter's.
  [[nodiscard]] Latent lowpass(const Latent& z) const;
  // (δ − G_σ) * z = z − lowpass(z).
  [[nodiscard]] Latent highpass(const Latent& z) const;

  [[nodiscard]] double sigma() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace e3d
