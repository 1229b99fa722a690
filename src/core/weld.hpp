#pragma once
// Welding positions by exact value: positions that are bitwise equal (with −0 = +0) are one
// vertex, whatever their indices. Loaders of glTF duplicate positions along UV and normal seams
// (core/mesh.hpp keeps separate index sets, but a glTF file has one index per vertex), so
// topology (edges, boundaries, components, chart adjacency) is judged on welded vertices. The one
// weld for core/mesh_stats.cpp, geometry/mesh_topology.hpp (and the displacement fusion through
// it) and texture/atlas_charts.cpp.

#include <span>
#include <vector>

#include <Eigen/Core>

#include "core/mesh.hpp"

namespace e3d {

struct Weld {
  std::vector<int> id;  // P: the welded vertex of each position, numbered by first occurrence
  int count = 0;        // number of welded vertices
};

// Welds positions by exact value (bit patterns, −0 folded onto +0; a NaN welds only with the
// same NaN bits). Deterministic: depends on the values and their order only. Sorts, O(P log P).
[[nodiscard]] Weld weld_positions(std::span<const Eigen::Vector3f> positions);

// weld_positions(mesh.positions).
[[nodiscard]] Weld weld_positions(const Mesh& mesh);

}  // namespace e3d
