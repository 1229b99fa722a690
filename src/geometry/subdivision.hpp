#pragma once
// Adaptive, conforming subdivision in image space for the residual displacement fusion
// (DESIGN.md section 6; issue 16, "resolution where it is needed"): the faces of a mesh that
// project onto the pixels where a view asks for change are split until every edge of theirs
// covers at most about one pixel of that view, and nowhere else.
//
// Rule. Each round, every edge of a face "in scope" whose projected length (orthographic, in
// pixels of `camera`) exceeds max_edge_pixels is split at its midpoint; then every face of the
// mesh, in scope or not, is re-triangulated by how many of its edges split: one edge → 2 faces
// (midpoint to the opposite corner), two → 3 (the corner triangle and the remaining quad cut along
// its shorter diagonal), three → 4 (the 1-to-4 split). Edges are identified by their welded
// vertices (geometry/mesh_topology.hpp), so both faces of an edge always split it together and no
// T-junction arises even where the mesh duplicates positions along a seam. Rounds repeat until no
// edge in scope is too long, the face cap is reached, or max_rounds.
//
// Scope. A face is in scope when the input face it descends from is marked in `selected` and the
// pixel squares its projected bounding box overlaps contain a pixel of `active` (H×W×1, > 0.5).
//
// Positions. A midpoint lies on its edge, or, where both ends have a welded normal (a smooth
// vertex: `welded_normals` nonzero), on the Phong-tessellated surface through the ends (Boubekeur
// and Alexa, "Phong Tessellation", SIGGRAPH Asia 2008): the mean of the midpoint's projections on
// the two tangent planes, blended with the straight midpoint by phong_shape. A coarse mesh shaded
// with smooth normals then subdivides into the surface its shading shows instead of its facets
// (bench/RESULTS.md, "displacement"); the new vertex's welded normal is the normalized mean of
// its ends'. A vertex with a zero normal (a crease, or no normals given) keeps its edges straight.
// Each welded edge's midpoint is computed once, so coincident positions stay bitwise equal.
//
// Attributes. A split edge gets one new position per distinct pair of position indices on it
// (so duplicated seam positions stay duplicated, at bitwise-equal midpoints, and a single shared
// position stays single), one new UV per distinct pair of UV indices (a seam edge gets its own
// new UV on each side, each the midpoint of its side's UVs, so texture lookups are exactly
// interpolated), one new normal per pair of normal indices (the normalized mean), and the mean
// vertex colour. Children keep their parent's material and winding (counter-clockwise stays
// counter-clockwise). Input faces keep their indices: a split face's first child takes its place,
// the others are appended.

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "core/mesh.hpp"
#include "geometry/mesh_topology.hpp"

namespace e3d {

struct SubdivisionOptions {
  double max_edge_pixels = 1.0;        // split edges longer than this (projected, in pixels)
  std::int64_t max_faces = 2'000'000;  // growth cap on the total face count of the output
  int max_rounds = 24;
  double phong_shape = 0.75;  // 0: straight midpoints; Boubekeur and Alexa's default 3/4
};

struct SubdivisionResult {
  Mesh mesh;
  Weld weld;                     // of mesh: the input weld, extended to the new positions
  std::vector<int> face_parent;  // per output face: the input face it lies in
  // Per new position (index = input position count + k): the two positions, of the output, whose
  // midpoint it is (a position made in a later round may have earlier new positions as parents).
  std::vector<Eigen::Vector2i> position_parents;
  std::int64_t edges_split = 0;  // welded edges split, over all rounds
  std::int64_t faces_split = 0;  // faces re-triangulated, over all rounds
  int rounds = 0;                // rounds that split something
  // The cap stopped the subdivision: some edges in scope are still too long. The last round then
  // split the longest edges that fit under max_faces.
  bool cap_hit = false;
};

// See above. `weld` is weld_positions(mesh); `selected` has one entry per input face;
// `welded_normals` is empty (straight midpoints) or has one unit-or-zero normal per welded vertex.
// The mesh must satisfy sanitize_mesh's invariants (core/mesh_check.hpp). Throws InputError for a
// weld, selection or normals of the wrong size, an `active` image of another size than the
// camera's, or options out of range (max_edge_pixels not positive, max_rounds < 0, max_faces < 1,
// phong_shape outside [0, 1]).
[[nodiscard]] SubdivisionResult subdivide_in_view(
    const Mesh& mesh, const Weld& weld, const Camera& camera, const Image& active,
    std::span<const std::uint8_t> selected, const SubdivisionOptions& options = {},
    std::span<const Eigen::Vector3f> welded_normals = {});

}  // namespace e3d
