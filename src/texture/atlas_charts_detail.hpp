#pragma once
// Internal to texture/atlas_charts.hpp, between its three parts: atlas_segment.cpp (steps 3–4:
// per-face geometry, adjacency, chart growth), atlas_lscm.cpp (steps 5–6: cutting charts into
// disks, LSCM, the checks that split a chart again) and atlas_charts.cpp (validation and the
// driver, chart_and_parameterize).

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <utility>
#include <vector>

#include "core/mesh.hpp"
#include "texture/atlas_charts.hpp"

namespace e3d::atlas_detail {

// Faces whose area is at most this fraction of their longest edge squared are zero-area at
// float precision (height / edge < 2e-8, below float's epsilon): their normal and their LSCM
// weight 1/area would be noise.
constexpr double kDegenerateAreaRatio = 1e-8;
// Charts above this many faces are split before LSCM: the sparse Cholesky's fill and time grow
// faster than linearly (a 200k-face flat chart took 0.5 GB), while halves pack nearly as well.
constexpr std::size_t kMaxChartFaces = 50'000;

// Per face of the mesh: its welded corners, unit normal, centroid and area (zero, with a zero
// normal, for degenerate faces).
struct FaceGeometry {
  std::vector<Eigen::Vector3i> welded_faces;
  std::vector<Eigen::Vector3d> normal, centroid;
  std::vector<double> area;
  std::vector<char> degenerate;
};

FaceGeometry face_geometry(const Mesh& mesh, const std::vector<int>& welded, int threads);

// nbr[3f + k]: the half-edge 3g + l on the other side of edge k of face f (from corner k to
// k + 1), or −1 where the edge is a border, non-manifold (not exactly two faces) or joins two
// faces of opposite orientation. Degenerate faces have no neighbours and are nobody's.
std::vector<int> face_adjacency(const FaceGeometry& g);

// Greedy chart growth over the face adjacency (step 4 of atlas_charts.hpp). All seeds grow at
// once from one priority queue; non-degenerate faces no seed reached start new charts, one at a
// time in face order. Returns the chart of every face (−1 for degenerate ones) and the count.
std::pair<std::vector<int>, int> grow_charts(const FaceGeometry& g, const std::vector<int>& nbr,
                                             const std::vector<int>& seeds, double cos_max);

// Per chart, the face nearest to the chart's area-weighted centroid: the next round's seeds.
std::vector<int> central_faces(const FaceGeometry& g, const std::vector<int>& chart, int count);

// What the chart jobs share: the mesh, its face geometry and adjacency, the chart of every face.
struct Context {
  const Mesh& mesh;
  const FaceGeometry& geometry;
  const std::vector<int>& nbr;
  const std::vector<int>& face_chart;  // read-only during a round
  std::vector<int>& face_slot;         // each chart writes only its own faces
  double max_stretch;
};

// One chart job's result: a parameterized chart (done), or the two halves to redo.
struct Outcome {
  bool done = false;
  ParameterizedChart chart;
  std::array<std::vector<int>, 2> halves;
};

// Builds the chart `id` from its faces, cuts it to a disk, solves LSCM and checks the result
// (steps 5–6 of atlas_charts.hpp). Safe to run in parallel for different charts.
Outcome process_chart(const Context& ctx, std::vector<int> faces, int id);

}  // namespace e3d::atlas_detail
