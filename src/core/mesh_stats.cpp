#include "core/mesh_stats.hpp"

#include <algorithm>
#include <unordered_map>

#include "core/union_find.hpp"
#include "core/weld.hpp"

namespace e3d {

MeshStats compute_stats(const Mesh& mesh) {
  MeshStats s;
  s.vertices = mesh.positions.size();
  s.faces = mesh.faces.size();
  s.uvs = mesh.uvs.size();
  s.normals = mesh.normals.size();
  s.vertex_colors = mesh.has_colors();
  s.bounds = bounding_box(mesh);
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) s.surface_area += face_area(mesh, f);

  if (mesh.has_uvs()) {
    s.uv_min.setConstant(std::numeric_limits<float>::infinity());
    s.uv_max.setConstant(-std::numeric_limits<float>::infinity());
    for (const auto& t : mesh.uv_faces) {
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector2f& uv = mesh.uvs[static_cast<std::size_t>(t[k])];
        s.uv_min = s.uv_min.cwiseMin(uv);
        s.uv_max = s.uv_max.cwiseMax(uv);
      }
    }
  }

  // Topology over welded positions: formats such as glTF split vertices at UV seams, which must
  // not count as open edges. Positions are welded only when bit-identical (core/weld.hpp).
  const std::vector<int> weld = weld_positions(mesh).id;
  std::unordered_map<std::uint64_t, int> edge_use;
  edge_use.reserve(mesh.faces.size() * 3);
  std::vector<char> used(mesh.positions.size(), 0);
  UnionFind sets(mesh.positions.size());
  for (const auto& t : mesh.faces) {
    for (int k = 0; k < 3; ++k) {
      used[static_cast<std::size_t>(t[k])] = 1;
      const int wa = weld[static_cast<std::size_t>(t[k])];
      const int wb = weld[static_cast<std::size_t>(t[(k + 1) % 3])];
      const auto a = static_cast<std::uint32_t>(wa);
      const auto b = static_cast<std::uint32_t>(wb);
      const std::uint64_t key = (static_cast<std::uint64_t>(std::min(a, b)) << 32) | std::max(a, b);
      ++edge_use[key];
      sets.unite(wa, wb);
    }
  }
  for (const auto& [key, count] : edge_use) {
    if (count == 1) ++s.boundary_edges;
    if (count > 2) ++s.non_manifold_edges;
  }
  std::vector<char> is_root(mesh.positions.size(), 0);
  for (std::size_t i = 0; i < used.size(); ++i) {
    if (!used[i]) {
      ++s.unreferenced_vertices;
      continue;
    }
    const auto root = static_cast<std::size_t>(sets.find(weld[i]));
    if (!is_root[root]) {
      is_root[root] = 1;
      ++s.connected_components;
    }
  }

  s.faces_per_material.assign(std::max<std::size_t>(mesh.materials.size(), 1), 0);
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    ++s.faces_per_material[static_cast<std::size_t>(mesh.material_of(f))];
  }

  auto problem = [&](std::string line) { s.problems.push_back(std::move(line)); };
  if (!mesh.has_uvs()) problem("no texture coordinates: the model cannot carry a texture as is");
  if (mesh.has_uvs() && ((s.uv_min.array() < 0.0f).any() || (s.uv_max.array() > 1.0f).any())) {
    problem("UVs outside [0, 1]: they wrap by each material's sampler mode");
  }
  if (s.boundary_edges > 0) {
    problem(std::to_string(s.boundary_edges) + " boundary edges: the surface is not closed");
  }
  if (s.non_manifold_edges > 0) {
    problem(std::to_string(s.non_manifold_edges) + " non-manifold edges (used by > 2 faces)");
  }
  if (s.unreferenced_vertices > 0) {
    problem(std::to_string(s.unreferenced_vertices) + " vertices used by no face");
  }
  for (std::size_t m = 0; m < mesh.materials.size(); ++m) {
    const Material& mat = mesh.materials[m];
    if (!mat.base_color_texture && !mat.texture_name.empty()) {
      problem("material '" + mat.name + "': texture '" + mat.texture_name +
              "' could not be loaded, flat colour used");
    }
  }
  return s;
}

}  // namespace e3d
