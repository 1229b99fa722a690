#pragma once
// Image metrics for the 2D benchmark and the evaluation (issue 3; paper section 5.3):
// full-reference PSNR, SSIM and low-pass PSNR, the no-reference BRISQUE score, and the radially
// averaged power spectral density (RAPSD) with its scalar "high-band gap".
//
// Common conventions:
// - Images are e3d::Image, H×W×C float32, C ∈ {1, 3, 4}, colour in [0, 1] (RGB(A)). Metrics are
//   taken over the colour channels only: the alpha channel of a 4-channel image is ignored.
// - A mask is an H×W×1 image of the same size; a pixel counts where mask > 0.5.
// - Two-image metrics need the same height, width and channel count.
// - Every metric throws InputError for an empty image, mismatched sizes or channel counts, a mask
//   of the wrong shape or one that selects no pixel, and a NaN or infinite value in the channels
//   used (or in the mask).

#include <filesystem>
#include <vector>

#include "core/image.hpp"

namespace e3d {

// Peak signal-to-noise ratio in dB: 10·log10(peak² / MSE), MSE the mean squared difference over
// the masked pixels (all when `mask` is null) and all colour channels (alpha excluded), computed
// in double precision. Identical images (MSE = 0) give +infinity: callers cap it for reports.
// Throws InputError as above, and for peak ≤ 0 or non-finite.
double psnr(const Image& a, const Image& b, const Image* mask = nullptr, double peak = 1.0);

struct SsimOptions {
  // false (default): SSIM of each colour channel (R, G, B; alpha excluded) averaged with equal
  // weights, as scikit-image's structural_similarity(channel_axis=...) does on RGB.
  // true: SSIM of the Rec. 709 luma only (convert_channels(image, 1)).
  bool luma = false;
};

// Structural similarity of Wang, Bovik, Sheikh & Simoncelli, "Image quality assessment: from error
// visibility to structural similarity", IEEE TIP 13(4), 2004, eq. (13):
//   SSIM(x, y) = (2 μx μy + C1)(2 σxy + C2) / ((μx² + μy² + C1)(σx² + σy² + C2)),
// with the local statistics weighted by an 11×11 Gaussian window of σ = 1.5 (normalised to sum 1),
// C1 = (0.01 L)², C2 = (0.03 L)², L = 1 (the dynamic range of [0, 1] images), population
// (not sample) variances, all in double precision. The SSIM map is evaluated where the whole
// window lies inside the image (a (H−10)×(W−10) map, as the authors' reference code's 'valid'
// filtering), and the result is its mean over the map pixels whose centre the mask selects.
// In [−1, 1]; 1 for identical images. Throws InputError as above, and for an image smaller than
// 11×11 or a mask that selects no pixel at least 5 pixels away from the border.
double ssim(const Image& a, const Image& b, const Image* mask = nullptr,
            const SsimOptions& options = {});

// Folder of the BRISQUE model files shipped by Debian's opencv-data package.
inline constexpr const char kBrisqueModelDir[] = "/usr/share/opencv4/quality";

// BRISQUE no-reference quality score (Mittal, Moorthy & Bovik, "No-reference image quality
// assessment in the spatial domain", IEEE TIP 21(12), 2012) through OpenCV's
// cv::quality::QualityBRISQUE with the LIVE-trained model files brisque_model_live.yml and
// brisque_range_live.yml in `model_dir`. Roughly 0 (best) to 100 (worst); lower is better.
// The image is quantised to 8 bits (values clamped to [0, 1], rounded) and passed as BGR (or
// grey for C = 1; alpha dropped), which is what OpenCV expects: it converts to grey and scales
// by 1/255 itself. Each call loads the model (a 0.6 MB YAML file).
// Throws InputError for an empty image, NaN/inf, or an image smaller than 16×16; IoError naming
// the missing file (install Debian's opencv-data) when a model file is absent; Error when OpenCV
// fails.
double brisque(const Image& image, const std::filesystem::path& model_dir = kBrisqueModelDir);

struct RapsdOptions {
  // Multiply the image by a separable 2D Hann window before the FFT (default). Without it, the
  // jump between opposite borders of a non-periodic image puts a 1/f² cross into the spectrum
  // that hides the high frequencies of the content (and is untouched by blur). Window: periodic
  // Hann, w(y, x) = sin²(π y / H) · sin²(π x / W). The choice matters for the gap: on skimage's
  // chelsea, ×8 down + bicubic up gives a high-band gap of 11.9 with the window, 2.9 without.
  bool hann_window = true;
};

// Radially averaged power spectral density of the luma (Rec. 709, convert_channels(image, 1), or
// the single channel of a 1-channel image).
// Let N = min(H, W) and l the luma. The luma minus its (window-weighted) mean is multiplied by the
// window w (Hann, or 1 when disabled), transformed (2D DFT), and the power is
//   P(u, v) = |F(u, v)|² / Σ w²,
// normalised so that white noise of variance s² has E[P] = s² at every frequency, with or without
// the window. A frequency (fx, fy) in cycles per pixel (fx = u/W, fy = v/H, signed) has radius
// r = N·sqrt(fx² + fy²); bin k = 1 … floor(N/2) averages P over r ∈ [k − ½, k + ½), i.e. bins of
// unit radius up to Nyquist (the DC bin and the corners beyond Nyquist are left out).
struct Rapsd {
  std::vector<double> frequency;  // bin k's centre k/N, in cycles per pixel, (0, 0.5]
  std::vector<double> power;      // mean P of bin k, ≥ 0 (squared image units)
};

// Throws InputError as above, and for an image with min(H, W) < 4.
Rapsd rapsd(const Image& image, const RapsdOptions& options = {});

// High-band gap of `out` to `ref`: the mean over the RAPSD bins in the upper half of the radial
// range (bins k with 2k > floor(N/2), i.e. frequencies above a quarter cycle per pixel up to
// Nyquist) of |ln P_out(k) − ln P_ref(k)| (natural log; 1 means a factor e on average). Powers are
// floored at 1e-20 before the log, so that constant images give a finite value. 0 for identical
// images; grows as `out` loses (or gains) high-frequency detail relative to `ref`.
// Throws InputError as above (the two images must have the same size; channel counts may differ,
// both are reduced to luma).
double rapsd_high_band_gap(const Image& out, const Image& ref, const RapsdOptions& options = {});

// PSNR (as psnr above, same mask and peak) after a Gaussian blur of σ = W/32 pixels (W the image
// width) on both images: how well the content, as opposed to the detail, is kept. The blur is
// OpenCV's GaussianBlur (kernel sampled out to 4σ, borders reflected without repeating the edge
// pixel) on every channel. Throws what psnr throws.
double lowpass_psnr(const Image& a, const Image& b, const Image* mask = nullptr, double peak = 1.0);

}  // namespace e3d
