#pragma once
// Regularized bilateral normal integration, orthographic (Cao et al., ECCV 2022, "Bilateral
// Normal Integration", plus the paper's eq. 1 prior term and the λ2 term; DESIGN.md section 6).
// Written from the papers and DESIGN.md.
//
// Units. The solver works in pixel units: the unknown is z = depth / pixel_size per foreground
// pixel, so that a pixel step is 1 and the normal gives the slope directly. The conversion is
// done in exactly one place each way (prior depth in: d / pixel_size; depth out: z · pixel_size);
// λ1, λ2, k and the reported energies are in those pixel units. Pass the camera's
// pixel_size(camera) (core/camera.hpp) to get depths back in world units.
//
// Sign and pairing convention (DESIGN.md section 2: view-space normals x right, y up, z toward
// the camera; depth larger is farther; row 0 at the top), checked by the plane and sphere tests.
// A surface of depth D(x, y) has the normal ∝ (∂D/∂x, ∂D/∂y, 1), so with column c (x grows with
// c) and row r (y shrinks as r grows):
//     ∂z/∂c =  n_x / n_z     (u: the horizontal direction, pairs with n_x)
//     ∂z/∂r = −n_y / n_z     (v: the vertical direction, pairs with −n_y)
// Per foreground pixel i there are four one-sided differences, each present only when the
// neighbour is foreground (a missing neighbour gives an empty row):
//     u+ = z(r, c+1) − z(r, c)   (right)      u− = z(r, c) − z(r, c−1)   (left)
//     v+ = z(r+1, c) − z(r, c)   (down)       v− = z(r, c) − z(r−1, c)   (up)
// and the energy is
//     E(z) = Σ_i  w_u (u+ − g_u)² + (1 − w_u)(u− − g_u)² + w_v (v+ − g_v)² + (1 − w_v)(v− − g_v)²
//          + λ1 Σ_{prior} (z − d)² + λ2 Σ_{prior ∩ kept} (z − d)²
// with g_u = n_x/n_z and g_v = −n_y/n_z at pixel i. (DESIGN.md writes the same energy with
// difference operators of the opposite sign, "A z + n/n_z".) w_u weighs the forward (right)
// difference and 1 − w_u the backward (left) one; w_v the forward (down) and backward (up) ones.
//
// Scaled form (scale_by_normal_z, the default). Every term of pixel i is multiplied by n_z(i)²,
// i.e. w_u (n_z·u+ − n_x)² etc., and the weights compare n_z-scaled differences,
// w_u = sigmoid(k · n_z² ((u−)² − (u+)²)): Cao et al.'s own orthographic formulation. The literal
// DESIGN.md energy above (scale_by_normal_z = false) weighs near-silhouette pixels by 1/n_z²; on
// rendered maps of real objects (bench/bini) its weights then flip at the silhouettes every outer
// iteration and the energy oscillates instead of converging (spot 256²: 150 outer iterations,
// not converged; scaled: 25). On smooth fixtures both forms agree (tests/geometry/bini_test.cpp).
//
// Iteration. w = 0.5 at the start and z = the prior where there is one, else (the prior's mean or)
// 0. The solver works relative to the prior's mean over its valid pixels (an exact shift of the
// energy; it makes the relative CG tolerance independent of the distance to the camera). Each outer
// iteration solves the normal equations of E for fixed weights (a weighted graph Laplacian on the
// 4-neighbour pixel grid plus the λ diagonal, applied matrix-free) with preconditioned CG
// warm-started from the last z (with predict_start, from the last z plus the last outer step
// scaled by its Galerkin-optimal factor), stopping at ‖b − A z‖ ≤ cg_tolerance · ‖b‖; then updates
//     w_u = sigmoid(k · ((u−)² − (u+)²)),   w_v = sigmoid(k · ((v−)² − (v+)²))
// (sigmoid(t) = 1 / (1 + e^−t); a missing difference counts as 0) and evaluates E with the new z
// and the new weights. It stops when |E_t − E_{t−1}| ≤ outer_tolerance · E_{t−1} (E_0 is the
// energy of the starting z with w = 0.5), or after max_outer_iterations.
//
// Gauge. Where a connected component (4-neighbour) of the foreground holds no pixel with a prior
// weight (λ1 or λ2 > 0 on a valid prior pixel), its depth is defined only up to a constant; the
// solver then returns that component with mean depth 0 (so depths may be negative: relative depth).
//
// Normals. Foreground normals are normalized (unless normalize_normals is off); a non-finite or
// (near) zero normal (length < 1e−6) is an InputError. n_z is clamped from below to min_normal_z
// (so pixels facing away from the camera, n_z ≤ 0, get the steepest slope allowed rather than a
// division by zero or a sign flip); n_x, n_y are kept, so the slope is n_x / max(n_z,
// min_normal_z). The scaled form divides by no n_z, so there min_normal_z may be anything down to
// −1, i.e. no clamp: a pixel with n_z ≈ 0 then constrains nothing and one with n_z < 0 asks for the
// opposite slope, as in Cao et al.'s code. On their published maps this is the difference that
// matters: e.g. 740 of the owl's 107,599 pixels have n_z ≤ 0, and the clamp at 0.05 turns them
// into 20 px/px cliffs (bench/RESULTS.md, "bini: against the reference").

#include <cstdint>
#include <functional>
#include <vector>

#include "core/image.hpp"

namespace e3d {

enum class BiniPreconditioner {
  kJacobi,  // diagonal of the normal equations: matrix-free, OpenMP
  // Eigen's IncompleteCholesky (natural order) on the assembled matrix, refactored every outer
  // iteration, Eigen's CG; single-threaded factorization and triangular solves. Measured in
  // bench/RESULTS.md ("bini").
  kIncompleteCholesky,
  // The default: unsmoothed-aggregation multigrid V-cycle on the pixel grid (2×2 aggregates,
  // Galerkin coarse operators, damped-Jacobi smoothing). On Cao et al.'s owl at their parameters
  // (k = 2) 660 CG iterations with predict_start against their Jacobi CG's 8,908, and about 21×
  // their numpy code's time on two threads (bench/RESULTS.md, "bini"); the bilateral cuts at
  // discontinuities slow the 2×2 aggregates down. The fine level and the coarse levels from 8,192
  // cells use the OpenMP threads; the loops are vectorized (AVX2 where the CPU has it).
  kMultigrid,
};

struct BiniOptions {
  double k = 1.0;                 // sigmoid sharpness of the bilateral weights (BiNI default 2)
  double lambda1 = 0.008;         // prior weight on every foreground pixel with a valid prior
  double lambda2 = 0.1;           // extra prior weight on the "kept" pixels
  double cg_tolerance = 1e-3;     // relative residual ‖b − A z‖ / ‖b‖ of each inner solve
  double outer_tolerance = 1e-5;  // relative energy change that stops the outer loop
  int max_outer_iterations = 150;  // BiNI's default
  int max_cg_iterations = 5000;    // per outer iteration; reaching it is not an error
  double pixel_size = 1.0;         // world units per pixel (pixel_size(camera)); must be > 0
  // Lower clamp of n_z (0.05: max slope ≈ 20 px per px). (0, 1] with scale_by_normal_z off;
  // [−1, 1] with it on, −1 meaning no clamp (the reference implementation's behaviour).
  double min_normal_z = 0.05;
  // Normalize every foreground normal (true) or use it as given (Cao et al.'s code does not
  // normalize; their 8-bit maps are within 1.3% of unit length).
  bool normalize_normals = true;
  // When the outer loop reaches max_outer_iterations without meeting outer_tolerance: throw
  // SolverError (true) or return the last iterate with converged = false (false).
  bool throw_on_max_iterations = true;
  BiniPreconditioner preconditioner = BiniPreconditioner::kMultigrid;
  // Scale every difference term, and the differences the weights are computed from, by the
  // pixel's n_z: (n_z·u+ − n_x)² instead of (u+ − n_x/n_z)² (Cao et al.'s own orthographic
  // formulation). See "Scaled form" above.
  bool scale_by_normal_z = true;
  // OpenMP threads (0: omp_get_max_threads()) for the matrix-free loops. Maps under 32,768
  // foreground pixels always run on one thread. On a loaded machine (other processes on the cores)
  // two threads can be several times slower than one: each CG loop ends at a barrier that waits for
  // a descheduled thread (bench/RESULTS.md, "bini").
  int threads = 0;
  // Start each outer iteration's CG (from the second on) at z + β d instead of z: d the last
  // outer step, β = dᵀ(b − A z) / dᵀA d with the new weights (minimizes the A-norm error along d;
  // two operator applications). Consecutive steps point much the same way, so CG starts closer:
  // on Cao et al.'s owl and human 1,020 → 660 and 1,006 → 683 CG iterations at an equal or lower
  // final energy (bench/RESULTS.md, "bini"). Off: Cao et al.'s warm start.
  bool predict_start = true;
  // Called after each outer iteration with (iteration from 1, energy, CG iterations of it).
  std::function<void(int, double, int)> progress;
};

struct BiniInput {
  Image normals;  // H×W×3 view-space normals (DESIGN.md section 2), read on the foreground only
  Image mask;     // H×W×1 foreground: pixels with value > 0.5 are integrated
  // Optional prior (eq. 1's d), world units, H×W×1. Empty: no prior (λ1 and λ2 unused).
  Image prior_depth;
  // Optional H×W×1 validity of the prior (> 0.5). Empty: valid wherever prior_depth is finite.
  // Either way a non-finite prior value is never used.
  Image prior_mask;
  // Optional H×W×1 "kept" mask (> 0.5): pixels that get λ2 in addition to λ1 (the pixels outside
  // the refinement mask). Requires a prior.
  Image kept_mask;
};

struct BiniResult {
  Image depth;  // H×W×1 world units; +inf outside the foreground
  Image w_u;    // H×W×1 horizontal bilateral weight (of the right difference); 0.5 off foreground
  Image w_v;    // H×W×1 vertical bilateral weight (of the down difference); 0.5 off foreground
  std::vector<double> energy;  // E_0 (start) then E after each outer iteration; pixel units
  int outer_iterations = 0;
  std::int64_t cg_iterations = 0;  // total over all outer iterations
  int halvings = 0;  // outer steps halved because they raised the energy (see integrate_bini)
  bool converged = false;
  int unknowns = 0;  // foreground pixels
};

// Integrates `input.normals` over `input.mask`. Throws InputError for: layers of wrong shape or
// size (the mask, prior, prior mask and kept mask must all be H×W×1 of the normal map's size), a
// foreground without pixels, a non-finite or zero foreground normal, a kept mask without a prior,
// or options out of range (pixel_size, k, tolerances, caps, min_normal_z not positive and finite;
// λ negative). Throws SolverError when CG breaks down (non-finite values) or, with
// throw_on_max_iterations, when the outer loop hits its cap (the message gives the iteration
// count and the last relative energy change). A 1×1 foreground (or any pixel with no foreground
// neighbour) has no difference terms: it takes the prior where there is one, else 0.
BiniResult integrate_bini(const BiniInput& input, const BiniOptions& options = {});

}  // namespace e3d
