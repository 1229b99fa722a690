#pragma once
// Internal to the fusion (geometry/fusion.hpp), shared by its two parts: fusion_cleanup.cpp
// (frontal faces, face removal, islands, the vertex weld and small components) and fusion.cpp
// (oriented points, screened Poisson, fuse_patches).

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "core/mesh.hpp"

namespace e3d::fusion_detail {

// The invariants every step below relies on; MeshRenderer and sanitize_mesh check the same ones,
// but a patch built by a caller has been through neither.
void check_mesh(const Mesh& m, const std::string& what);

// The faces of `m` flagged in `keep` (with their normals where `m` has them), positions and
// normals no kept face uses dropped, one default material. `faces` may replace m.faces (same
// size, e.g. after vertex merging).
Mesh compact(const Mesh& m, const std::vector<Eigen::Vector3i>& faces,
             const std::vector<char>& keep, const char* material);

// Faces of `patch` outside its connected components whose bounding-box diagonal is below
// `min_diagonal`.
std::vector<char> island_mask(const Mesh& patch, double min_diagonal, std::int64_t& dropped);

// Corner k of face t in double precision.
inline Eigen::Vector3d corner(const Mesh& m, const Eigen::Vector3i& t, int k) {
  return m.positions[static_cast<std::size_t>(t[k])].cast<double>();
}

// Twice the area vector of a triangle (counter-clockwise winding: points outward).
inline Eigen::Vector3d area_vector2(const Mesh& m, const Eigen::Vector3i& t) {
  const Eigen::Vector3d a = corner(m, t, 0);
  return (corner(m, t, 1) - a).cross(corner(m, t, 2) - a);
}

}  // namespace e3d::fusion_detail
