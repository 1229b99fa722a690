#pragma once
// Internal to the UV atlas (texture/atlas.hpp): chart segmentation, cutting to disks and LSCM
// parameterization, before packing. Exposed so that tests can check the charts on their own.
//
// Pipeline (chart_and_parameterize):
//   1. Weld positions that are bit-identical (glTF files duplicate vertices at seams).
//   2. Zero-area faces (a repeated welded vertex, or area ≤ 1e-8 × longest edge², i.e. zero at
//      float precision) take no part in charts; build_atlas gives them a point-like UV triangle.
//   3. Face adjacency over edges with exactly two faces that traverse the edge in opposite
//      directions. Non-manifold edges (three or more faces) and edges where the two faces
//      disagree on orientation are never crossed, so every chart is an orientable manifold.
//   4. Charts: greedy growth from seeds over that adjacency, a face joining while its normal is
//      within max_normal_deviation_deg of the chart's area-weighted mean normal, the front ordered
//      by distance to the seed inflated by the normal deviation (compact, planar charts); then
//      two Lloyd-style rounds regrow all charts at once from the face nearest each chart's
//      centroid (as in D-Charts), faces left over seeding new charts.
//   5. Each chart's vertices are its corners glued across its interior edges (so a chart that
//      touches itself at a vertex gets two vertices there). A chart is a disk iff its Euler
//      characteristic V − E + F is 1 (it is connected and orientable by construction). Charts
//      that are not disks are split in two (regions grown at once from its two extreme faces
//      along the world axis of its largest extent, a nearly straight cut) until they are. Charts
//      above 50,000 faces are split the same way (the solve's cost grows faster than linearly with
//      its size).
//   6. LSCM (lscm_energy_block) with two pinned vertices far apart, solved with Eigen's sparse
//      Cholesky, in parallel over charts. A chart with a flipped triangle, an L2 stretch above
//      max_chart_stretch or a boundary that crosses itself in UV (the chart folds over itself)
//      is split in two and both halves are redone.

#include <vector>

#include <Eigen/Core>

#include "core/mesh.hpp"
#include "texture/atlas.hpp"

namespace e3d::atlas_detail {

// One chart, parameterized.
struct ParameterizedChart {
  std::vector<int> faces;                  // mesh face indices (non-degenerate faces only)
  std::vector<Eigen::Vector3i> triangles;  // one per entry of faces, into uv
  std::vector<Eigen::Vector2d> uv;         // LSCM coordinates in 3D length units, y up, faces CCW
  std::vector<int> vertex_position;        // per uv vertex, a mesh position index at that vertex
  double surface_area = 0.0;               // 3D area of the faces
  double l2_stretch = 1.0;                 // Sander et al. 2001, normalized (1: isometric)
};

struct ChartedMesh {
  std::vector<ParameterizedChart> charts;
  std::vector<int> degenerate_faces;  // zero-area faces, in no chart
  std::vector<int> welded;            // per position, its welded vertex id
  double seconds_charts = 0.0;
  double seconds_parameterize = 0.0;
};

// Throws InputError for an empty mesh, more than max_faces faces, non-finite positions,
// out-of-range indices, options out of range, or a mesh whose faces all have zero area.
void validate_atlas_input(const Mesh& mesh, const AtlasOptions& options);

// Steps 1–6 above on a validated mesh.
[[nodiscard]] ChartedMesh chart_and_parameterize(const Mesh& mesh, const AtlasOptions& options);

// Normalized L2 stretch (Sander, Snyder, Gortler, Hoppe 2001, "Texture mapping progressive
// meshes", section 3) of a set of triangles mapped from 2D coordinates q (any scale) to 3D p:
//   L2 = sqrt(Σ A3 (|S_s|² + |S_t|²)/2 / Σ A3) · sqrt(Σ A2 / Σ A3),
// S_s, S_t the partial derivatives of the affine map q → p. 1 for an isometry up to scale.
// Triangles with zero 3D area are skipped; one with zero UV area and positive 3D area makes the
// sum +inf.
struct StretchSum {
  double area_3d = 0.0, area_2d = 0.0, weighted = 0.0;
  void add(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& p2,
           const Eigen::Vector2d& q0, const Eigen::Vector2d& q1, const Eigen::Vector2d& q2);
  [[nodiscard]] double value() const;
};

}  // namespace e3d::atlas_detail
