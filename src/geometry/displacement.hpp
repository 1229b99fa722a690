#pragma once
// Fusion by residual displacement, the default fusion (DESIGN.md section 6, "Fusion, default:
// residual displacement"; issue 16). One refined view changes only what it asks for: the residual
// between its target normals and what the same normal pipeline makes of the mesh's own render is
// integrated into a depth change Δz on a change region R (geometry/change_region.hpp,
// geometry/residual_integration.hpp), the
// faces under R are subdivided where Δz has detail to carry (geometry/subdivision.hpp), and the
// visible vertices in R move along the view ray by φ·Δz. A view whose models return the render's
// normals changes nothing, bit for bit. The paper's fusion (screened Poisson of all patches,
// geometry/fusion.hpp) stays available as the alternative.
//
// Steps of displace_view, with the names of DisplacementStats' timings:
//   region     R and φ (change_region), g = s(target) − s(null) on R (residual_gradients)
//   solve      Δz on R (integrate_residual): R's border free and the input's vertices anchoring
//              Δz (free_boundary, anchor_weight), or Δz = 0 around R
//   subdivide  faces hit by pixels of R where |g| or |Δz| > epsilon, split until their projected
//              edges are ≤ max_edge_pixels (subdivide_in_view, capped at max_faces)
//   move       each welded vertex (geometry/mesh_topology.hpp) whose pixel lies in R and that the
//              view sees moves by φ·Δz, bilinear at its projection, along the view direction,
//              subject to the rules below
//   normals    corner normals around moved vertices recomputed (where the mesh has normals)
//
// Which vertices move. A welded vertex v projects to the pixel q (the one containing it; for a
// Phong midpoint, the one containing its place on the input's facets, which the render saw). It
// moves when q ∈ R and
//   - it is seen there: its depth is within (depth_tolerance_pixels + the render's slope at q)
//     pixels of the rendered depth at q, and its area-weighted normal faces the same way as the
//     face hit at q (so a back surface, however thin the part, is never moved by a front view);
//   - it is not locked: boundary, non-manifold-edge and bowtie vertices never move;
//   - the view is at least as frontal there as the one that last moved it: its camera cosine
//     |n_v · d| ≥ DisplacementState::cosine of v (then, if its step exceeds epsilon pixels, the
//     state takes the new cosine). So a vertex keeps the displacement of the most frontal view
//     that moved it, and overlapping views leave no ridge.
// Guards on the step δ_v = φ·Δz·pixel_size (world units along view_direction; positive = away
// from the camera), applied in this order:
//   - thickness: moving away from the camera, δ_v ≤ max_thickness_fraction × (far − depth(v)),
//     with `far` the depth of the far side along the same ray (the first hit of the opposite
//     camera, opposite_camera()); none where that far hit is not turned away from the view (an
//     open sheet's far hit is the sheet itself). With the default ½, two opposite views can never
//     push the two sides of a thin part through each other. The far side is the last surface
//     along the ray, so a thin part in front of another part is bounded by the part behind it, not
//     by its own back: there only the flip guard and the visibility rule protect it.
//   - flips: a face whose normal would reverse (n_new · n_old ≤ 0) halves the steps of its moving
//     vertices; repeated max_flip_halvings times, then the steps of vertices of faces still
//     flipping are set to 0 until none flips.
// Coincident positions (duplicates along seams) move as one, to bitwise-equal coordinates.
//
// Units. Images are pixel-grid images of view.render.camera; Δz is integrated in pixel units and
// converted to world units (× pixel_size(camera)) only where the steps are made (and for the
// reported delta_depth image).
//
// Determinism. The same inputs give the same bytes whatever the OpenMP thread count (the solve
// reduces in fixed blocks; everything else is element-wise or sequential).

#include <cstdint>
#include <span>
#include <vector>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "core/mesh.hpp"
#include "geometry/residual_integration.hpp"
#include "render/gbuffer.hpp"

namespace e3d {

struct DisplacementOptions {
  // Change region (geometry/change_region.hpp, ChangeRegionOptions).
  double min_cosine = 0.35;
  int margin_pixels = 3;
  int feather_pixels = 4;
  double discontinuity_pixels = 2.0;
  double min_normal_z = 0.05;  // clamp of n_z in every slope n_x / n_z
  // Solve (ResidualSolveOptions): BiNI's λ toward 0 (pixel units), CG tolerance and cap.
  double lambda = 0.0;
  // R's boundary is free and the input's own vertices anchor Δz (weight anchor_weight at the pixel
  // of each one the view sees in R): the input is taken to pass through its vertices, and what a
  // view changes is the surface between them. A coarse mesh's faces lie inside the surface they
  // approximate (decimation, marching cubes), so Δz at R's border is not 0 there, and a fixed
  // boundary (Δz = 0 around R, free_boundary false) gives only the variation of the sag, never its
  // mean (normals alone cannot say it). On a degraded spot asked for the original's normals the
  // mean depth error on R after one 512² view fell from 0.00163 (fixed) to 0.00123 (free,
  // anchored) against 0.00248 before (bench/RESULTS.md). anchor_weight 0: no anchors (λ, at least
  // kFreeBoundaryLambda, then holds the free solve's constant).
  bool free_boundary = true;
  double anchor_weight = 10.0;
  double cg_tolerance = 1e-4;
  int max_cg_iterations = 2000;
  // Resolution: faces are refined where |g| (pixel slope) or |Δz| (pixels) exceeds epsilon, until
  // their projected edges are at most max_edge_pixels; the mesh never exceeds max_faces. Midpoint
  // splits leave edges between half and all of max_edge_pixels: with 2, 1–2 px, about 2.3 faces
  // per changed pixel on spot (1.5: 3.8; 1.0: the 2M cap in the first 1024² view;
  // bench/RESULTS.md).
  double epsilon = 0.05;
  double max_edge_pixels = 2.0;
  // Midpoints on the Phong-tessellated surface of the shading normals (geometry/subdivision.hpp)
  // with this shape factor; 0, the default, keeps them on the input's facets. On a degraded spot
  // asked for the original's normals 0.75 lowered the normal error after each view by 10–20%
  // more than facets do, but raised the depth error (bench/RESULTS.md): off until the loop's
  // metrics say which matters more.
  double phong_shape = 0.0;
  std::int64_t max_faces = 2'000'000;
  int max_subdivision_rounds = 24;
  // Moving: visibility tolerance, thickness guard, flip guard (see above).
  double depth_tolerance_pixels = 1.0;
  double max_thickness_fraction = 0.5;
  int max_flip_halvings = 8;
  int threads = 0;  // OpenMP threads of the solve (0: all); results do not depend on it
};

struct DisplacementView {
  // MeshRenderer render of the mesh passed to displace_view, at the view's camera (face ids,
  // barycentrics, view normals n_r, depth, foreground, cosine; DESIGN.md section 2). Its camera
  // is the view's camera.
  GBuffer render;
  // H×W×3 view-space target normals on the foreground: in the loop the predicted normals.
  Image target_normals;
  // H×W×3 view-space null normals: what the target is when the view asks for no change (in the
  // loop the mesh's face normals for a backend that predicts surface normals; for one that
  // predicts detail the same model's normals of the unrefined render, or the flat (0, 0, 1) with
  // fusion.detail_null "flat"; pipeline/refine_geometry.cpp). target == null (bitwise) means "no
  // change".
  Image null_normals;
  // How target and null make the residual (residual_integration.hpp): the difference, or only
  // the relief the target adds to the null's (the loop's built-in detail normals against those
  // of the render, fusion.detail_residual "grow").
  ResidualRule rule = ResidualRule::kDifference;
  // H×W×1 refinement mask of the planner, > 0.5 = refine.
  Image refine_mask;
  // Optional render of the same mesh at opposite_camera(render.camera) for the thickness guard
  // (the loop has the mesh's MeshRenderer already). Empty (no face ids): displace_view builds a
  // renderer and renders it when some vertex moves away from the camera.
  GBuffer far_render;
};

// Per-position data carried from view to view, indexed like Mesh::positions of the mesh it goes
// with. Empty: no view has moved anything yet (valid for any mesh). displace_view extends it to
// the positions it creates (a midpoint takes the smaller value of its two parents: it lies on the
// edge they span, which is only as settled as its less settled end).
struct DisplacementState {
  // Camera cosine of the most frontal view that has moved the position; 0 when none has.
  std::vector<float> cosine;
  // Positions [0, input_positions) are the loop's input vertices, the anchors (subdivision appends
  // its midpoints after them). With an empty state the mesh passed is the input: all its positions.
  std::uint64_t input_positions = 0;

  friend bool operator==(const DisplacementState&, const DisplacementState&) = default;
};

// Byte-exact round trip for the run directory: "E3DDISP2", the count and input_positions as
// uint64 little-endian, then the floats' IEEE bits little-endian. deserialize also reads the
// earlier "E3DDISP1" (no input_positions: such a run's later views have no anchors) and throws
// InputError for bytes that are not such a record (wrong magic, truncated, trailing bytes, more
// input positions than entries), naming what was wrong.
[[nodiscard]] std::vector<std::uint8_t> serialize_state(const DisplacementState& state);
[[nodiscard]] DisplacementState deserialize_state(std::span<const std::uint8_t> bytes);

struct DisplacementStats {
  std::int64_t faces_in = 0, faces_out = 0;
  std::int64_t vertices_in = 0, vertices_out = 0;  // positions
  std::int64_t region_pixels = 0;                  // |R|
  std::int64_t active_pixels = 0;                  // pixels of R with |g| or |Δz| > epsilon
  int cg_iterations = 0;
  double cg_relative_residual = 0.0;
  std::int64_t faces_split = 0;  // re-triangulations, over all subdivision rounds
  std::int64_t edges_split = 0;
  int subdivision_rounds = 0;
  bool cap_hit = false;  // max_faces stopped the subdivision
  // Welded vertices: whose pixel is in R and seen; that stayed because locked, because a more
  // frontal view had moved them, or because the guards reduced their step to 0; that moved.
  std::int64_t vertices_in_region = 0;
  std::int64_t vertices_locked = 0;
  std::int64_t vertices_kept_by_state = 0;
  std::int64_t vertices_thickness_limited = 0;
  std::int64_t vertices_zeroed = 0;
  std::int64_t vertices_moved = 0;
  std::int64_t flip_halvings = 0;  // vertex-step halvings by the flip guard
  int flip_rounds = 0;
  double max_step = 0.0;  // largest |δ| applied, world units
  double seconds_region = 0.0, seconds_solve = 0.0, seconds_subdivide = 0.0, seconds_move = 0.0,
         seconds_normals = 0.0, seconds_total = 0.0;
};

struct DisplacementResult {
  Mesh mesh;
  Image region;       // H×W×1 φ ∈ [0, 1]: 0 off R (for the run directory)
  Image delta_depth;  // H×W×1 Δz in world units (before φ), 0 off R
  DisplacementStats stats;
};

// The camera on the other side of the origin (yaw + 180°, −pitch; same distance, zoom and size),
// whose rays are those of `camera` reversed: its first hit along a pixel's ray is the far side.
[[nodiscard]] Camera opposite_camera(const Camera& camera);

// One view's displacement of `mesh` (see above). `state` is updated in place: extended to the new
// positions unless it was empty and nothing moved (empty stays valid for any mesh). When target and
// null normals are bitwise equal on R, or Δz is 0 everywhere, the returned mesh is `mesh` (every
// array equal), no face is split and `state` is unchanged. Throws InputError for: image layers
// whose sizes do not match the render's camera, a render that is not of `mesh` (a face id out of
// range), a state whose size is neither 0 nor the position count, options out of range, a
// non-finite or zero normal on R; and what MeshRenderer throws when it renders the far side.
// SolverError when the solve meets non-finite values.
[[nodiscard]] DisplacementResult displace_view(const Mesh& mesh, const DisplacementView& view,
                                               DisplacementState& state,
                                               const DisplacementOptions& options = {});

}  // namespace e3d
