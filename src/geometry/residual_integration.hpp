#pragma once
// The integration half of the residual displacement fusion (DESIGN.md section 6, "Fusion,
// default: residual displacement"; issue 16): residual depth gradients g from two normal maps, and
// their integration into a depth change Δz on the change region R (geometry/change_region.hpp)
// with Δz = 0 outside R. geometry/displacement.hpp moves the mesh with the result.
//
// Units and signs are those of geometry/bini.hpp: pixel units (a pixel step is 1, depths are
// depth / pixel_size), column c to the right and row r down, depth larger is farther, so a
// view-space unit normal n gives the depth slopes
//     s_u(n) = ∂z/∂c =  n_x / max(n_z, min_normal_z)
//     s_v(n) = ∂z/∂r = −n_y / max(n_z, min_normal_z)
// (DESIGN.md writes the same with x right, y up as ∇(n) = (−n_x/n_z, −n_y/n_z) for the height
// toward the camera). Converting Δz to world units (× pixel_size(camera)) is the caller's, done
// in one place (geometry/displacement.cpp).
//
// Thread count never changes a result: loops are element-wise or reduce in fixed blocks whose
// partial sums are added in block order.

#include <Eigen/Core>
#include <optional>

#include "core/image.hpp"

namespace e3d {

// The slopes (s_u, s_v) above of a view-space normal (any length), or nothing for a zero-length
// (< 1e−6) or non-finite one. min_normal_z in (0, 1].
[[nodiscard]] std::optional<Eigen::Vector2d> depth_slope(const Eigen::Vector3d& normal,
                                                         double min_normal_z);

// Residual gradients g = s(target) − s(null) per pixel, pixel units (H×W×1 each).
struct ResidualGradients {
  Image u;  // ∂Δz/∂c: horizontal, pairs with the right neighbour
  Image v;  // ∂Δz/∂r: vertical, pairs with the neighbour below
};

// How the two slopes make the residual, per component c ∈ {u, v}:
//   kDifference  g_c = s_c(target) − s_c(null)
//   kGrowOnly    g_c = sign(s_c(target)) · max(0, |s_c(target)| − |s_c(null)|)
// kGrowOnly keeps only relief that the target has beyond the null's: where the target's slope is
// the null's made steeper it is the difference, where it is the null's made gentler (a refined
// image that lost part of a painted line) it is 0, instead of the line's relief with the opposite
// sign. Continuous in both slopes; equal slopes give 0 under both rules.
enum class ResidualRule { kDifference, kGrowOnly };

// One component g_c of the residual under `rule`, from the target's and the null's slopes.
[[nodiscard]] double residual_slope(double target, double null, ResidualRule rule);

// g on the pixels of `region` (H×W×1, > 0.5), 0 elsewhere. Both normal maps are H×W×3 view-space
// normals (DESIGN.md section 2), normalized here; n_z is clamped below at min_normal_z as in
// integrate_bini. Where target and null are bitwise equal g is exactly 0 (the same arithmetic on
// the same bits), so "the models return the render's normals" gives g ≡ 0. Throws InputError for
// mismatched shapes, min_normal_z outside (0, 1], or a non-finite or zero-length normal on a
// region pixel.
[[nodiscard]] ResidualGradients residual_gradients(const Image& target_normals,
                                                   const Image& null_normals, const Image& region,
                                                   double min_normal_z = 0.05,
                                                   ResidualRule rule = ResidualRule::kDifference);

struct ResidualSolveOptions {
  // Weight of BiNI's prior term toward the prior 0, λ Σ Δz² (pixel units). 0, the default, leaves
  // Δz to the gradients and the boundary condition alone (see integrate_residual).
  double lambda = 0.0;
  double cg_tolerance = 1e-4;  // relative residual ‖b − A Δz‖ / ‖b‖ that stops CG
  int max_cg_iterations = 2000;
  int threads = 0;  // OpenMP threads (0: omp_get_max_threads()); the result does not depend on it
  // The boundary of R: fixed (Δz = 0 on the pixels around R, the edges to them kept) or free
  // (only the edges inside R; Δz at R's border follows the gradients, and λ or the anchors fix
  // the constant the gradients leave open).
  bool free_boundary = false;
};

struct ResidualSolveResult {
  Image delta;  // H×W×1 Δz in pixel units (depth change / pixel_size), 0 outside R
  int unknowns = 0;
  int cg_iterations = 0;
  double relative_residual = 0.0;  // ‖b − A Δz‖ / ‖b‖ at the end (0 when b = 0)
};

// Solves, over the pixels i of `region` (H×W×1, > 0.5),
//     min Σ_{edges (i, j)} (Δz_j − Δz_i − t_ij)² + Σ_{i ∈ R} (λ + a_i) Δz_i²,
//     t_ij = ½ (g_i + g_j)   (g.u for horizontal edges i → right j, g.v for i → below j)
// with a_i the optional `anchor_weight` image (H×W×1, finite, ≥ 0; none: 0). With the fixed
// boundary (options.free_boundary false) Δz = 0 on every other pixel and the edges are those with
// at least one end in R (g is 0 outside R); with the free one only the edges with both ends in R,
// so Δz at R's border follows the gradients and λ and the anchors set the constant they leave
// open (λ must be > 0 then: a part of R without an anchor would be singular). This is BiNI's
// energy (geometry/bini.hpp, unscaled form) with all bilateral weights at ½ (its first outer
// iteration), on the residual g instead of the normals' slopes, with the prior 0. Why not the
// bilateral reweighting: its job is to let depth jump at discontinuities, and R excludes those by
// construction; the quadratic energy is linear in g, so a zero right-hand side gives Δz = 0
// exactly (CG starting at 0 stops before its first step) and one solve suffices (BiNI needs 7–65
// on the maps of bench/RESULTS.md).
//
// Solver: CG preconditioned with a V-cycle of unsmoothed-aggregation multigrid on the region's
// bounding box (2×2 aggregates, Galerkin coarse operators, damped Jacobi, coarse corrections
// over-corrected by 1.5, the coarsest level solved exactly), as integrate_bini's default, with
// fixed-block reductions (identical bytes for any thread count). Throws InputError
// for mismatched shapes or options out of range; SolverError when CG meets non-finite values.
// An empty region returns Δz = 0 with 0 unknowns.
[[nodiscard]] ResidualSolveResult integrate_residual(const ResidualGradients& g,
                                                     const Image& region,
                                                     const ResidualSolveOptions& options = {},
                                                     const Image* anchor_weight = nullptr);

}  // namespace e3d
