#pragma once
// L0 gradient minimization (Xu, Lu, Xu and Jia, "Image Smoothing via L0 Gradient Minimization",
// SIGGRAPH Asia 2011), used to smooth the rendered base normals of M_i before the UDN blend so
// that the facets of a decimated input do not print through (DESIGN.md section 6; the paper,
// section 4.2 and supplementary A.3, only names the blend; λ = 0.25, κ = 2, β from 2λ to 1e5 are
// the authors' code's values as listed in DESIGN.md).
//
// Problem (Xu et al. eq. 2 with the colour count of section 3):
//     S = argmin_S  Σ_p Σ_c (S_pc − I_pc)²  +  λ · C(S),
//     C(S) = #{ p : Σ_c |∂x S_pc| + |∂y S_pc| ≠ 0 },
// solved by the alternating half-quadratic splitting of Xu et al. section 3: auxiliary gradients
// (h, v), β multiplied by κ each round from β0 = 2λ until β > β_max, each round one hard threshold
// (eq. 12) and one FFT solve (eq. 8).
//
// λ scale. λ is in units of squared pixel values and is NOT normalized by the image size: C(S) is a
// raw pixel count (as in Xu et al., whose images are in [0, 1] and whose typical λ is 2e−3 … 1e−1).
// λ = 0.25 therefore assumes values in [0, 1]. l0_smooth works on the values as given;
// l0_smooth_normals smooths the 8-bit-style encoding (n + 1) / 2 of DESIGN.md section 2 (in [0, 1])
// rather than n itself in [−1, 1]: on n the same result needs λ × 4 with the same β schedule (a
// gradient of n is twice the gradient of its encoding, the threshold is |∇|² ≤ λ/β).
// What λ = 0.25 does in practice: the continuation starts at β0 = 2λ, where the threshold λ/β0 is
// 1/2 whatever λ, so every pixel with Σ_c |∇|² ≤ 1/2 starts out "flat" and the first solve blurs
// it with strength β0 = 2λ. With λ = 0.25 that blurs even a 0.6 step around a 30×32 block (test
// LargeLambdaBlursBlocks), although keeping the step would lower eq. 2: the default is a strong
// smoother that removes facets (encoded steps ~0.01–0.1) and keeps the smooth shape, not an
// edge-keeping filter. λ ≈ 0.02–0.04 (Xu et al.'s range) keeps such steps and removes noise.
//
// Boundaries: the FFT solve treats the image as periodic (as Xu et al.), so a gradient across the
// image border wraps around; l0_smooth_normals fills the background before smoothing so that the
// wrap-around and the silhouette add no spurious edges.
//
// Cost: ⌈log_κ(β_max / 2λ)⌉ rounds (18 with the defaults), each one forward and one inverse DFT per
// channel; an H×W×3 map of 1024² took ~2.2 s (512²: 0.4 s) on these 2-core machines.

#include "core/image.hpp"

namespace e3d {

struct L0Options {
  double lambda = 0.25;   // weight of the gradient count, in squared value units of [0, 1] data
  double kappa = 2.0;     // β multiplier per round (> 1)
  double beta_max = 1e5;  // last β; the first is 2λ (Xu et al.)
};

// Xu et al. eq. 12 (sub-problem for h, v): per pixel p, with the forward periodic differences
// gx = ∂x S, gy = ∂y S (H×W×C each), zero both where Σ_c gx² + gy² ≤ λ/β, keep them elsewhere.
// Modifies gx, gy in place. Throws InputError on mismatched shapes.
void l0_threshold_gradients(Image& gx, Image& gy, double lambda, double beta);

// Xu et al. eq. 8 (sub-problem for S): the minimizer of Σ (S − I)² + β Σ (∂x S − h)² + (∂y S − v)²
// with periodic forward differences, solved exactly by FFT (cv::dft) channel by channel:
//     S = F⁻¹[ (F(I) + β (F(∂x)* F(h) + F(∂y)* F(v))) / (1 + β (|F(∂x)|² + |F(∂y)|²)) ].
// All images H×W×C. Throws InputError on mismatched shapes.
Image l0_solve_image(const Image& input, const Image& h, const Image& v, double beta);

// Xu et al. eq. 2: E(S) = Σ (S − I)² + λ C(S), the gradient count C taken with periodic forward
// differences and a pixel counted when Σ_c |∂x S| + |∂y S| > zero_tolerance (the FFT solution is
// only piecewise constant up to round-off, ~1/β). Throws InputError on mismatched shapes.
double l0_energy(const Image& smoothed, const Image& input, double lambda,
                 double zero_tolerance = 1e-3);

// The full algorithm of Xu et al. (Algorithm 1) on an H×W×C image (any C the Image allows), values
// used as given (see "λ scale"). Returns H×W×C. Throws InputError for an empty image, a non-finite
// value, λ ≤ 0, κ ≤ 1 or β_max < 2λ.
Image l0_smooth(const Image& image, const L0Options& options = {});

// L0 smoothing of an H×W×3 view-space unit normal map inside an H×W×1 foreground mask
// (foreground where > 0.5), for the base normals of DESIGN.md section 6:
//   1. encode e = (n + 1) / 2 (the λ scale above);
//   2. fill every background pixel with the encoded normal of its nearest foreground pixel
//      (Euclidean distance transform, cv::distanceTransform with pixel labels), so that the
//      silhouette and the periodic wrap add no gradient the count would have to pay for;
//   3. l0_smooth;
//   4. decode n = 2e − 1, renormalize to unit length on the foreground (a smoothed normal of zero
//      length, possible only where opposite normals meet, becomes (0, 0, 1));
//   5. restore the input's background pixels unchanged.
// An all-background mask returns the input unchanged. Throws InputError for shapes that do not
// match (normals H×W×3, mask H×W×1), a non-finite foreground normal, or bad options.
Image l0_smooth_normals(const Image& normals, const Image& foreground,
                        const L0Options& options = {});

}  // namespace e3d
