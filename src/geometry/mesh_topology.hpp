#pragma once
// The welded topology of a Mesh (the weld itself is core/weld.hpp): edges, boundaries and
// manifoldness are judged on the welded vertices, and the displacement fusion
// (geometry/displacement.hpp) moves coincident positions together so that seams never crack.

#include <cstdint>
#include <span>
#include <vector>

#include "core/mesh.hpp"
#include "core/weld.hpp"  // Weld, weld_positions

namespace e3d {

// Welded undirected edges by the number of faces that use them.
struct EdgeCensus {
  std::int64_t boundary = 0;      // one face
  std::int64_t manifold = 0;      // two faces
  std::int64_t non_manifold = 0;  // three or more
};

// Counts the welded edges of all faces. A face whose corners weld to fewer than three distinct
// vertices contributes only its non-degenerate edges. Throws InputError for a weld of another
// mesh (size mismatch) or face indices out of range.
[[nodiscard]] EdgeCensus edge_census(const Mesh& mesh, const Weld& weld);

// For every welded vertex listed in `vertices` (any order, duplicates allowed): 1 when it must not
// move, i.e. it lies on a boundary edge (one face), on a non-manifold edge (three or more faces),
// or its faces do not form one connected fan (a non-manifold "bowtie" vertex); else 0. The
// result has weld.count entries; vertices not listed are 0. Cost is proportional to the faces
// (one pass) plus the faces around the listed vertices. Same throws as edge_census.
[[nodiscard]] std::vector<std::uint8_t> locked_vertices(const Mesh& mesh, const Weld& weld,
                                                        std::span<const int> vertices);

}  // namespace e3d
