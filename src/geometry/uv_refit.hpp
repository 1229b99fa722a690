#pragma once
// Appearance-preserving UV refit of a simplified mesh: moves the UV coordinates of the simplified
// mesh (and nothing else) so that its surface samples the texture where the original surface did.
//
// Why: meshopt 0.18 collapses half-edges and ignores UVs, so a kept vertex keeps its original UV
// while the faces around it grow; the linear UV interpolation over a large face then differs from
// the original's piecewise-linear map and texture features shift (1–2 px on spot at 512²). The
// refit re-solves the UV values; charts, seams, UV topology (uv_faces) and the texture are kept.
// On spot at 20% it lowers the RMS UV residual from 5.5 to 3.3 texels and raises the render PSNR
// by 1.3–2.5 dB per view (tests/eval/degrade_spot_test.cpp, which also says what limits it).
//
// How it works:
//   1. Charts: connected components of the original's faces through shared UV indices (union of
//      the three UV indices of every face), so that each UV index belongs to exactly one chart.
//      The chart of a simplified face is the chart of its UV indices; the three must agree.
//   2. Samples: every original face with non-zero area gives 7 points (corners, edge midpoints,
//      centroid) with the weights of the 7-point triangle rule (1/20, 2/15, 9/20) × face area,
//      each with its 3D position, its interpolated original UV and its chart.
//   3. Each sample is projected to the closest point of the simplified mesh (Open3D
//      RaycastingScene::ComputeClosestPoints: face and barycentrics, Embree's convention
//      p = (1 − b1 − b2)·P0 + b1·P1 + b2·P2, pinned down by tests/geometry/uv_refit_test.cpp). It
//      is used when that face belongs to the sample's chart and the distance is at most
//      max_distance × the original's bounding-box diagonal; the others are counted and dropped.
//   4. Least squares, the same matrix for u and v, solved for the offsets D = U − U⁰:
//          min_U  Σ_s w_s |Σ_k β_sk U_{uv(g_s, k)} − uv_s|²  +  μ Σ_i |U_i − U⁰_i|²
//      (g_s the face the sample projects to, β its barycentrics, U⁰ the UVs on entry), with
//      μ = regularization × the mean diagonal entry of the sample term over the UV vertices that
//      have samples, so a UV vertex without samples stays put and the system is SPD. Solved with
//      Eigen's SimplicialLDLT on the normal equations. A map that is already exact (UVs affine in
//      the position) comes out unchanged up to rounding.
//   5. Flips: a face is "good" when its signed UV area is non-zero and has the orientation of its
//      chart in the original (the sign of the chart's total signed UV area). Where the solve
//      turns a good face bad, its three UVs are pinned to their values on entry and the system is
//      solved again, up to 8 rounds. If faces are still flipped after that, their chart takes the
//      step U⁰ + t (U − U⁰) with the largest t in {1/2, 1/4, 1/8, 0} that flips none (t = 0 keeps
//      the chart as it was). So no face that was good on entry is bad on return; faces that were
//      already bad (meshopt ignores UVs and can fold them) may become good.
//
// Shapes and units: UVs are in the mesh's UV units (glTF convention, see core/mesh.hpp); the
// report's residuals are in texels (u × width, v × height of the face's base-colour texture) when
// every material of the original has a texture, otherwise in UV units. Cost on spot (5,856 → 1,170
// faces, 41k samples): 25–40 ms on 2 shared cores (simplify_mesh alone: 2.5 ms), plus 50–75 ms
// for the first use of Open3D in a process.

#include <cstddef>

#include "core/mesh.hpp"

namespace e3d {

struct UvRefitOptions {
  // A sample is used only when its closest point on the simplified mesh lies within
  // max_distance × the bounding-box diagonal of the original (0.01 = 1%).
  double max_distance = 0.01;
  // μ relative to the mean per-UV-vertex sample weight (diagonal of the sample term); > 0.
  double regularization = 1e-3;
};

struct UvRefitReport {
  std::size_t charts = 0;               // UV charts of the original
  std::size_t samples = 0;              // samples taken on the original (7 per non-degenerate face)
  std::size_t samples_used = 0;         // projected into their own chart, within max_distance
  std::size_t samples_other_chart = 0;  // closest simplified face is in another chart
  std::size_t samples_too_far = 0;      // closest point farther than max_distance
  std::size_t uvs_solved = 0;           // UV values of the simplified mesh that are unknowns
  std::size_t uvs_without_samples = 0;  // of those, UVs no used sample touches (stay put)
  bool rms_in_texels = false;           // residual unit: texels (true) or UV units (false)
  double rms_before = 0.0;           // area-weighted RMS of |UV(simplified) − UV(original)| over
  double rms_after = 0.0;            //   the used samples, before and after the refit
  std::size_t uv_faces_flipped = 0;  // good faces the first solve turned bad (step 5)
  int pin_rounds = 0;                // re-solves with the corners of flipped faces pinned
  std::size_t uvs_pinned = 0;        // UVs pinned to their value on entry
  std::size_t charts_damped = 0;     // charts still flipping after the rounds, step 0 < t < 1
  std::size_t charts_kept = 0;       // charts still flipping after the rounds, kept (t = 0)
  std::size_t uv_faces_bad_before = 0;  // faces with zero or inverted UV area on entry
  std::size_t uv_faces_bad_after = 0;   // the same after the refit (never more per chart)
};

// Refits `simplified.uvs` in place. `simplified` must be a simplification of `original` whose
// uv_faces still index the original's UV list (simplified.uvs.size() == original.uvs.size(), as
// simplify_mesh has it before dropping unused UVs); positions, faces, uv_faces and everything
// else are left as they are. UV entries no simplified face uses are left untouched.
// A mesh without UVs (either one) is returned unchanged with an empty report.
// Throws InputError when options are not finite and positive (checked first, with or without
// UVs), the UV lists differ in size, uv_faces and faces differ in count, an index is out of range,
// or a simplified face takes its UVs from two charts of the original (a seam was broken: the refit
// would be meaningless) or from a UV no original face uses; SolverError if the linear system
// cannot be factorised or gives non-finite values (not expected: it is SPD by construction).
// `simplified` is left unchanged when it throws.
UvRefitReport refit_uvs(const Mesh& original, Mesh& simplified, const UvRefitOptions& options = {});

}  // namespace e3d
