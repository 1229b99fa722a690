#pragma once
// Normals of welded vertices (geometry/mesh_topology.hpp) for the displacement fusion: which
// welded vertices are smooth (one shading normal over all their corners, possibly over
// duplicated seam positions) and the corner normals of a mesh after some of its vertices moved.
// Written for geometry/displacement.cpp; both keep hard edges hard and smooth seams smooth.

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "core/mesh.hpp"
#include "geometry/mesh_topology.hpp"

namespace e3d {

// Per welded vertex of `mesh`: its shading normal where all its corners agree on one (within
// about 0.8°), else zero (a crease, or a seam whose sides shade differently). The corners'
// normals are the mesh's, or, for a mesh without normals, the area-weighted normals per position
// that MeshRenderer computes (so duplicated seam positions, each with its own partial normal,
// come out as creases). Returns weld.count entries, unit or zero. Throws InputError for a weld of
// another mesh.
[[nodiscard]] std::vector<Eigen::Vector3f> welded_shading_normals(const Mesh& mesh,
                                                                  const Weld& weld);

// Recomputes the corner normals at the welded vertices flagged in `dirty` (weld.count entries)
// from the current faces, area-weighted. Corners at one vertex whose old normals agree (within
// about 0.8°: one smooth group, possibly split over duplicated seam positions) get one normal;
// different old normals at a vertex (a hard edge) stay separate groups. A normal index used only
// by one group is overwritten; one also used by corners outside the group keeps its value for
// them and the group gets a new normal (appended). Requires mesh.has_normals(); does nothing
// otherwise. Deterministic. Throws InputError for a weld or flag array of another mesh.
void recompute_corner_normals(Mesh& mesh, const Weld& weld, std::span<const std::uint8_t> dirty);

}  // namespace e3d
