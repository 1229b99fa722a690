#pragma once
// A summary of a mesh for `elevate3d info`: counts, bounds, materials, UV range and problems
// worth telling a user about (open boundaries, non-manifold edges, faces without UVs, ...).

#include <cstddef>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/mesh.hpp"

namespace e3d {

struct MeshStats {
  std::size_t vertices = 0;
  std::size_t faces = 0;
  std::size_t uvs = 0;
  std::size_t normals = 0;
  bool vertex_colors = false;
  Bounds bounds;
  double surface_area = 0.0;
  // UV range over the faces that have UVs; meaningless when uvs == 0.
  Eigen::Vector2f uv_min = Eigen::Vector2f::Zero();
  Eigen::Vector2f uv_max = Eigen::Vector2f::Zero();
  std::size_t boundary_edges = 0;      // edges used by one face
  std::size_t non_manifold_edges = 0;  // edges used by more than two faces
  std::size_t unreferenced_vertices = 0;
  std::size_t connected_components = 0;  // over positions welded when bit-identical
  std::vector<std::size_t> faces_per_material;
  std::vector<std::string> problems;  // human-readable, one line each
};

MeshStats compute_stats(const Mesh& mesh);

}  // namespace e3d
