#include "diffusion/frequency_filter.hpp"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <numbers>
#include <string>
#include <vector>

#include <fftw3.h>

#include "core/error.hpp"

namespace e3d {

namespace {

// FFTW's planner keeps global state and is not thread-safe (FFTW manual, "Thread safety"):
// every plan creation and destruction in this process goes through this one lock.
std::mutex& planner_mutex() {
  static std::mutex m;
  return m;
}

struct PlanDeleter {
  void operator()(fftwf_plan_s* p) const noexcept {
    if (p == nullptr) return;
    const std::lock_guard lock(planner_mutex());
    fftwf_destroy_plan(p);
  }
};
using PlanPtr = std::unique_ptr<fftwf_plan_s, PlanDeleter>;

struct FftwFree {
  void operator()(void* p) const noexcept { fftwf_free(p); }
};
template <typename T>
using FftwBuffer = std::unique_ptr<T, FftwFree>;

template <typename T>
FftwBuffer<T> fftw_alloc(std::size_t count) {
  auto* p = static_cast<T*>(fftwf_malloc(sizeof(T) * count));
  if (p == nullptr) throw std::bad_alloc();
  return FftwBuffer<T>(p);
}

// Signed frequency of DFT bin k of an n-point transform, in cycles per sample.
double bin_frequency(int k, int n) {
  const int s = k <= n / 2 ? k : k - n;
  return static_cast<double>(s) / static_cast<double>(n);
}

}  // namespace

double cutoff_frequency(double sigma) {
  if (!(sigma > 0.0))
    throw InputError("Gaussian filter σ must be positive, got " + std::to_string(sigma));
  return 1.0 / (2.0 * std::numbers::pi * sigma);
}

double gaussian_transfer(double fx, double fy, double sigma) {
  const double fc = cutoff_frequency(sigma);
  return std::exp(-0.5 * (fx * fx + fy * fy) / (fc * fc));
}

double scale_sigma_to_latent(double sigma_ref, int latent_height, int reference_latent_height) {
  if (!(sigma_ref > 0.0) || latent_height <= 0 || reference_latent_height <= 0) {
    throw InputError("scale_sigma_to_latent: σ and heights must be positive");
  }
  return sigma_ref * static_cast<double>(latent_height) /
         static_cast<double>(reference_latent_height);
}

struct GaussianFilter::Impl {
  int height = 0;
  int width = 0;
  int channels = 0;
  double sigma = 0.0;
  std::vector<float> mask;  // H × (W/2 + 1), transfer × 1/(H·W) (FFTW is unnormalized)
  PlanPtr forward;
  PlanPtr inverse;

  [[nodiscard]] std::size_t real_count() const {
    return static_cast<std::size_t>(height) * static_cast<std::size_t>(width) *
           static_cast<std::size_t>(channels);
  }
  [[nodiscard]] std::size_t complex_count() const {
    return static_cast<std::size_t>(height) * static_cast<std::size_t>(width / 2 + 1) *
           static_cast<std::size_t>(channels);
  }
};

GaussianFilter::GaussianFilter(int height, int width, int channels, double sigma)
    : impl_(std::make_unique<Impl>()) {
  if (height <= 0 || width <= 0 || channels <= 0) {
    throw InputError("GaussianFilter: latent dimensions must be positive");
  }
  const double fc = cutoff_frequency(sigma);
  Impl& d = *impl_;
  d.height = height;
  d.width = width;
  d.channels = channels;
  d.sigma = sigma;
  const int wc = width / 2 + 1;
  d.mask.resize(static_cast<std::size_t>(height) * static_cast<std::size_t>(wc));
  const double norm = 1.0 / (static_cast<double>(height) * static_cast<double>(width));
  for (int ky = 0; ky < height; ++ky) {
    const double fy = bin_frequency(ky, height);
    for (int kx = 0; kx < wc; ++kx) {
      const double fx = static_cast<double>(kx) / static_cast<double>(width);
      d.mask[static_cast<std::size_t>(ky) * static_cast<std::size_t>(wc) +
             static_cast<std::size_t>(kx)] =
          static_cast<float>(norm * std::exp(-0.5 * (fx * fx + fy * fy) / (fc * fc)));
    }
  }

  // The C channels are interleaved (stride C, distance 1), as Latent stores them.
  auto in = fftw_alloc<float>(d.real_count());
  auto out = fftw_alloc<fftwf_complex>(d.complex_count());
  const int n[2] = {height, width};
  const std::lock_guard lock(planner_mutex());
  d.forward.reset(fftwf_plan_many_dft_r2c(2, n, channels, in.get(), nullptr, channels, 1, out.get(),
                                          nullptr, channels, 1, FFTW_ESTIMATE));
  d.inverse.reset(fftwf_plan_many_dft_c2r(2, n, channels, out.get(), nullptr, channels, 1, in.get(),
                                          nullptr, channels, 1, FFTW_ESTIMATE));
  if (!d.forward || !d.inverse)
    throw InputError("GaussianFilter: FFTW could not plan the transform");
}

GaussianFilter::~GaussianFilter() = default;
GaussianFilter::GaussianFilter(GaussianFilter&&) noexcept = default;
GaussianFilter& GaussianFilter::operator=(GaussianFilter&&) noexcept = default;

double GaussianFilter::sigma() const { return impl_->sigma; }

Latent GaussianFilter::lowpass(const Latent& z) const {
  const Impl& d = *impl_;
  if (z.height() != d.height || z.width() != d.width || z.channels() != d.channels) {
    throw InputError("GaussianFilter: latent is " + std::to_string(z.height()) + "x" +
                     std::to_string(z.width()) + "x" + std::to_string(z.channels()) +
                     ", the filter was made for " + std::to_string(d.height) + "x" +
                     std::to_string(d.width) + "x" + std::to_string(d.channels));
  }
  // Buffers from fftwf_malloc have the alignment the plans were made with, so the new-array
  // execute functions (thread-safe) apply.
  auto in = fftw_alloc<float>(d.real_count());
  auto spec = fftw_alloc<fftwf_complex>(d.complex_count());
  std::copy(z.data().begin(), z.data().end(), in.get());
  fftwf_execute_dft_r2c(d.forward.get(), in.get(), spec.get());
  const auto c = static_cast<std::size_t>(d.channels);
  for (std::size_t bin = 0; bin < d.mask.size(); ++bin) {
    const float m = d.mask[bin];
    for (std::size_t k = 0; k < c; ++k) {
      spec.get()[bin * c + k][0] *= m;
      spec.get()[bin * c + k][1] *= m;
    }
  }
  fftwf_execute_dft_c2r(d.inverse.get(), spec.get(), in.get());
  Latent out(d.height, d.width, d.channels);
  std::copy(in.get(), in.get() + d.real_count(), out.data().begin());
  return out;
}

Latent GaussianFilter::highpass(const Latent& z) const { return z - lowpass(z); }

}  // namespace e3d
