#pragma once
// PatchPriorVelocity: the built-in backend's VelocityModel (DESIGN.md section 8, issue 3). It is a
// real diffusion denoiser with no learned weights: the exact posterior mean (hence the exact score)
// of a rectified-flow-smoothed *empirical patch distribution*, applied locally and translation-
// equivariantly as in the equivariant local score machine of Kamb & Ganguli (2024). It is not a
// filter: at every σ it returns E[x0 | x_t] under a stated prior, and sampling its ODE draws from
// (the local approximation of) that prior.
//
// Prior. The exemplar latents (images encoded with the backend's codec, optionally each of the 8
// flips/rotations) contribute every p×p patch P_i (all valid positions, no padding), D = p·p·C
// values each, equally likely; when there are more than max_patches, a seeded uniform subset is
// kept (that subset *is* the prior).
//
// Posterior at one patch position. For the p×p patch y of x_t at position q (a valid position:
// fully inside the latent) and x_t = (1 − σ) x0 + σ ε,
//   w_i ∝ exp(−‖y − (1 − σ) P_i‖² / (2σ²)),   m_q = Σ_i w_i P_i   (the exact E[patch of x0 | y]).
// Aggregation to a pixel (PatchAggregation):
//   centre   x̂0(pixel) = the element of m_q at the pixel's offset, q = the position centred on the
//            pixel, clamped to the valid range near the border (so border pixels read off-centre);
//   average  x̂0(pixel) = mean of m_q[pixel − q] over all valid positions q (on the stride grid)
//            whose patch covers the pixel — less of the patch-mosaic look, at the same cost.
//            With stride s > 1 the mean is weighted by a separable trapezoid over the patch,
//            the box of width p − s + 1 convolved with the box of width s (s = 3, p = 7:
//            1 2 3 3 3 2 1 per axis), whose copies on the stride grid sum to the same weight at
//            every pixel; stride 1 (and s > p) is the plain mean. With equal weights at s = 3
//            pixels were covered by 3, 2, 2 patches per axis in turn and the output carried a
//            3-pixel grid of alternating smoothing (flat interior of a σ = 4 px blurred disk,
//            builtin defaults at N = 10: the 9 grid phases' means spread by 0.0022 and the mean
//            |Laplacian| was 0.0077; trapezoid: 0.0010 and 0.0039), spurious power near ⅓
//            cycle per pixel that lowered the RAPSD gap without adding detail.
//   tent     the weighted mean over the covering grid positions with the triangle window
//            max(0, s − |k − p/2|) per axis (s = 3, p = 7: 0 1 2 3 2 1 0; needs 2s − 1 ≤ p), which
//            also sums to the same weight at every pixel: each pixel blends the centre pixels of
//            the (up to 2 per axis) nearest grid patches, linearly in its distance to their
//            centres; the first and last positions of an axis keep the full weight toward the
//            border. Stride 1 gives exactly the centre aggregation. The trapezoid's mean over
//            every covering patch averages neighbours retrieved for shifted windows, which are not
//            aligned, and blurs; the tent keeps most of the centre aggregation's sharpness at the
//            stride's cost (bench/RESULTS.md "enhance2d", aggregation).
//            Denoising RMSE of centre and average is within 5% (64² procedural texture, exact
//            search: σ = 0.2: 0.167 both; σ = 0.5: centre 0.231, average 0.243), and stride 2
//            changes it by < 1%. PatchPriorOptions{} keeps average; the built-in backend uses
//            tent at stride 3 (models/registry.hpp, benchmarked there).
// Velocity: v = (x_t − x̂0) / σ (VelocityModel's convention, x̂0 = x_t − σ v).
//
// Global case. With p equal to the latent size (and exemplars of that size, no flips) there is one
// position and both aggregations give exactly the global exemplar posterior mean.
//
// Search (PatchSearch):
//   exact  brute force over all N prior patches (double precision GEMM): cost ∝ positions · N · D.
//          For tests and small inputs.
//   fast   an inverted-file index: patches are PCA-projected (pca_dims) and k-means clustered
//          (clusters); each query probes the `probes` clusters whose (1−σ)-scaled centroids are
//          nearest its projection, keeps the `neighbours` members nearest in PCA space, and takes
//          the softmax above over them with their exact full-D distances (a top-k truncation of
//          the same posterior). Measured against exact on the 64×64 case of the tests
//          (FastModeMatchesExactOn64: a procedural texture, self-exemplars at ½ and ¼ with flips,
//          N = 6208 patches, p = 7, average aggregation, stride 1, the default fast options):
//            σ = 0.2: ‖v_fast − v_exact‖ / ‖v_exact‖ = 0.036,  ‖x̂0_fast − x̂0_exact‖ / ‖x̂0_exact‖ =
//            0.029 σ = 0.5: velocity 0.082, x̂0 0.18 (x̂0_exact is strongly shrunk toward the mean
//            there)
//          and the test bounds them at 1.5× these values. Speed (2 shared cores, g++ 12 -O3):
//          ~20 ms per call at 64², ~1.1 s per call at 512×1024 with N = 16000 and stride 2
//          (~4 s at stride 1), ~1.8 s per full sampler step of `elevate3d enhance` at 512×1024
//          (load average 3 on the 2 cores); on an idle machine a step takes 3.3 s at stride 2 and
//          1.4 s at stride 3 (the built-in default, registry.hpp); exact mode is ~100× slower.
//          Truncation error grows with σ (the posterior spreads over more patches); as σ → 1 the
//          fast mode degrades toward the mean of the retrieved neighbours rather than of all.
//
// Threads: OpenMP over patch positions; each position's posterior is computed independently and
// the aggregation is summed serially in a fixed order, so the result depends only on the inputs
// and the options (seed included), not on the thread count (tested).
//
// Shapes: exemplars and x_t are H×W×C latents with one common C; H, W ≥ p.

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "models/latent.hpp"
#include "models/velocity_model.hpp"

namespace e3d {

enum class PatchAggregation { centre, average, tent };
enum class PatchSearch { exact, fast };

struct PatchPriorOptions {
  int patch_size = 7;  // p (odd or even; the "centre" of an even patch is at p/2)
  PatchAggregation aggregation = PatchAggregation::average;
  PatchSearch search = PatchSearch::fast;
  // Upper bound on the prior's patch count N (seeded uniform subset when exceeded).
  int max_patches = 16000;
  bool flips = true;       // add the 8 flips/rotations (dihedral group) of every exemplar
  std::uint64_t seed = 0;  // for the subset and the k-means initialisation
  // Average and tent aggregation: patch positions on a grid of this stride (plus the last row and
  // column, so every pixel is covered). 1 = every position; 2 costs a quarter.
  int stride = 1;
  // Fast search.
  int pca_dims = 12;
  int clusters = 256;
  int probes = 8;
  int neighbours = 64;
  int kmeans_iterations = 8;
};

class PatchPriorVelocity final : public VelocityModel {
 public:
  // Throws InputError when there are no exemplars, their channel counts differ, none has a patch
  // (all smaller than p), or an option is out of range (p < 1, max_patches < 1, stride < 1,
  // fast options < 1, tent with 2·stride − 1 > p).
  PatchPriorVelocity(std::span<const Latent> exemplars, PatchPriorOptions options = {});
  ~PatchPriorVelocity() override;
  PatchPriorVelocity(const PatchPriorVelocity&) = delete;
  PatchPriorVelocity& operator=(const PatchPriorVelocity&) = delete;

  // v = (x_t − x̂0)/σ. Throws InputError when x_t has another channel count, is smaller than p,
  // or σ ∉ (0, 1]. The prior is unconditional and translation-equivariant; of the conditioning
  // only the layout counts: on the two-view grid (columns = 2) only the current (right) half is
  // computed, v = 0 on the reference half, which the sampler replaces (models/velocity_model.hpp).
  [[nodiscard]] Latent velocity(const Latent& x_t, double sigma,
                                const Conditioning& conditioning) const override;

  // x̂0 = E[x0 | x_t] as described above, on the columns from `first_column` on: every position
  // whose patch covers one of them is computed, so those columns are bit for bit what the whole
  // latent's estimate gives them; the columns before it are x_t. Same preconditions, and
  // 0 ≤ first_column < width.
  [[nodiscard]] Latent x0_estimate(const Latent& x_t, double sigma, int first_column = 0) const;

  [[nodiscard]] int patch_count() const;
  [[nodiscard]] int channels() const;
  [[nodiscard]] const PatchPriorOptions& options() const { return options_; }

 private:
  struct Impl;
  PatchPriorOptions options_;
  std::unique_ptr<Impl> impl_;
};

// Self-exemplars: z box-downscaled by each factor (floor(H/f)×floor(W/f), the mean of each f×f
// block), skipping results smaller than min_size in either dimension. Downscaled patches of an
// image are sharper versions of its own structures (the self-similarity prior of single-image
// super-resolution). Throws InputError when a factor < 1.
// default_self_exemplar_factors() = {2, 4, 8}.
[[nodiscard]] std::span<const int> default_self_exemplar_factors();
[[nodiscard]] std::vector<Latent> self_exemplars(
    const Latent& z, std::span<const int> factors = default_self_exemplar_factors(),
    int min_size = 1);

}  // namespace e3d
