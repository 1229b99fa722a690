#include "geometry/fusion.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <exception>
#include <limits>
#include <memory>
#include <numeric>
#include <random>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "core/error.hpp"
#include "core/union_find.hpp"
#include "geometry/fusion_detail.hpp"
#include "render/gbuffer.hpp"

namespace e3d {

namespace {

using fusion_detail::area_vector2;
using fusion_detail::check_mesh;
using fusion_detail::compact;
using fusion_detail::island_mask;

// Component root of every face (through shared vertex indices); with `live`, only the faces
// flagged there connect vertices (the others get −1).
std::vector<int> face_components(const std::vector<Eigen::Vector3i>& faces, std::size_t vertices,
                                 const std::vector<char>* live = nullptr) {
  UnionFind sets(vertices);
  for (std::size_t f = 0; f < faces.size(); ++f) {
    if (live && !(*live)[f]) continue;
    sets.unite(faces[f][0], faces[f][1]);
    sets.unite(faces[f][0], faces[f][2]);
  }
  std::vector<int> root(faces.size(), -1);
  for (std::size_t f = 0; f < faces.size(); ++f) {
    if (!live || (*live)[f]) root[f] = sets.find(faces[f][0]);
  }
  return root;
}

// Merge map of the close-vertex weld: rep[i] = the first vertex (in index order) within `eps` of
// vertex i whose own rep is itself, or i. Cells are much larger than eps so that a vertex almost
// always looks in one cell only (a neighbour cell is visited only when the vertex lies within eps
// of the shared cell wall); the cell key is a hash, and colliding cells merely share a list.
std::vector<int> weld_map(const Mesh& m, const std::vector<char>& used, const Bounds& box,
                          double eps) {
  // The cell must stay far above the rounding of the positions (and keep the cell coordinates in
  // range): at least 1e-12 of the diagonal; eps = 0 merges bit-identical positions only.
  const double diag = box.diagonal() > 0.0f ? static_cast<double>(box.diagonal()) : 1.0;
  const double cell = eps > 0.0
                          ? std::max({2.0 * eps, std::min(256.0 * eps, 1e-4 * diag), 1e-12 * diag})
                          : 1e-4 * diag;
  const Eigen::Vector3d origin = box.min.cast<double>();
  const auto key = [](const std::array<std::int64_t, 3>& c) {
    std::uint64_t h = 0x9E3779B97F4A7C15ull;
    for (const std::int64_t v : c) {
      h ^= static_cast<std::uint64_t>(v) + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
      h *= 0xBF58476D1CE4E5B9ull;
    }
    return h;
  };
  const std::size_t n = m.positions.size();
  std::vector<int> rep(n, -1);
  std::vector<int> next(n, -1);  // list of representatives per cell key
  // Open addressing (linear probing) from cell key to the head of its list: a node-based map
  // spends more on allocating its millions of nodes than on the lookups.
  const auto live = static_cast<std::size_t>(std::count(used.begin(), used.end(), 1));
  std::size_t capacity = 16;
  while (capacity < 2 * live) capacity *= 2;
  const std::size_t mask = capacity - 1;
  std::vector<std::uint64_t> slot_key(capacity);
  std::vector<int> slot_head(capacity, -1);
  const auto slot = [&](std::uint64_t k) {
    std::size_t h = static_cast<std::size_t>(k) & mask;
    while (slot_head[h] >= 0 && slot_key[h] != k) h = (h + 1) & mask;
    return h;
  };
  const double eps2 = eps * eps;
  for (std::size_t i = 0; i < n; ++i) {
    if (!used[i]) continue;
    const Eigen::Vector3d p = m.positions[i].cast<double>();
    std::array<std::int64_t, 3> c{};
    std::array<int, 3> lo{}, hi{};
    for (int k = 0; k < 3; ++k) {
      const double u = (p[k] - origin[k]) / cell;
      c[static_cast<std::size_t>(k)] = static_cast<std::int64_t>(std::floor(u));
      const double frac = (u - std::floor(u)) * cell;
      lo[static_cast<std::size_t>(k)] = frac <= eps ? -1 : 0;
      hi[static_cast<std::size_t>(k)] = frac >= cell - eps ? 1 : 0;
    }
    int found = -1;
    for (int dx = lo[0]; dx <= hi[0] && found < 0; ++dx) {
      for (int dy = lo[1]; dy <= hi[1] && found < 0; ++dy) {
        for (int dz = lo[2]; dz <= hi[2] && found < 0; ++dz) {
          const std::size_t h = slot(key({c[0] + dx, c[1] + dy, c[2] + dz}));
          for (int r = slot_head[h]; r >= 0; r = next[static_cast<std::size_t>(r)]) {
            if ((m.positions[static_cast<std::size_t>(r)].cast<double>() - p).squaredNorm() <=
                eps2) {
              found = r;
              break;
            }
          }
        }
      }
    }
    if (found >= 0) {
      rep[i] = found;
      continue;
    }
    rep[i] = static_cast<int>(i);
    const std::uint64_t k = key(c);
    const std::size_t h = slot(k);
    slot_key[h] = k;
    next[i] = slot_head[h];  // −1 for a new cell
    slot_head[h] = static_cast<int>(i);
  }
  return rep;
}

}  // namespace

namespace fusion_detail {

// The invariants every step below relies on; MeshRenderer and sanitize_mesh check the same ones,
// but a patch built by a caller has been through neither.
void check_mesh(const Mesh& m, const std::string& what) {
  for (std::size_t i = 0; i < m.positions.size(); ++i) {
    if (!m.positions[i].allFinite()) {
      throw InputError(what + ": position " + std::to_string(i) +
                       " is not finite (NaN or inf); drop such vertices (e.g. unproject only "
                       "pixels with finite depth) before fusing");
    }
  }
  const auto check_indices = [&](const std::vector<Eigen::Vector3i>& index_faces, std::size_t count,
                                 const char* kind) {
    for (std::size_t f = 0; f < index_faces.size(); ++f) {
      for (int k = 0; k < 3; ++k) {
        const int i = index_faces[f][k];
        if (i < 0 || static_cast<std::size_t>(i) >= count) {
          throw InputError(what + ": face " + std::to_string(f) + " has " + kind + " index " +
                           std::to_string(i) + " out of range [0, " + std::to_string(count) + ")");
        }
      }
    }
  };
  check_indices(m.faces, m.positions.size(), "vertex");
  if (m.has_normals()) {
    if (m.normal_faces.size() != m.faces.size()) {
      throw InputError(what + ": " + std::to_string(m.normal_faces.size()) + " normal faces for " +
                       std::to_string(m.faces.size()) + " faces");
    }
    check_indices(m.normal_faces, m.normals.size(), "normal");
  }
}

// The faces of `m` flagged in `keep` (with their normals where `m` has them), positions and
// normals no kept face uses dropped, one default material. `faces` may replace m.faces (same
// size, e.g. after vertex merging).
Mesh compact(const Mesh& m, const std::vector<Eigen::Vector3i>& faces,
             const std::vector<char>& keep, const char* material) {
  Mesh out;
  // Sized up front: on these machines growing multi-million-element vectors costs more in fresh
  // page faults than the copying itself.
  const auto kept = static_cast<std::size_t>(std::count(keep.begin(), keep.end(), 1));
  out.faces.reserve(kept);
  out.positions.reserve(std::min(m.positions.size(), 3 * kept));
  if (m.has_normals()) {
    out.normal_faces.reserve(kept);
    out.normals.reserve(std::min(m.normals.size(), 3 * kept));
  }
  std::vector<int> vmap(m.positions.size(), -1);
  std::vector<int> nmap(m.has_normals() ? m.normals.size() : 0, -1);
  const auto remap = [](std::vector<int>& map, int i, auto& values, const auto& source) {
    int& j = map[static_cast<std::size_t>(i)];
    if (j < 0) {
      j = static_cast<int>(values.size());
      values.push_back(source[static_cast<std::size_t>(i)]);
    }
    return j;
  };
  for (std::size_t f = 0; f < faces.size(); ++f) {
    if (!keep[f]) continue;
    Eigen::Vector3i t;
    for (int k = 0; k < 3; ++k) t[k] = remap(vmap, faces[f][k], out.positions, m.positions);
    out.faces.push_back(t);
    if (m.has_normals()) {
      Eigen::Vector3i n;
      for (int k = 0; k < 3; ++k) n[k] = remap(nmap, m.normal_faces[f][k], out.normals, m.normals);
      out.normal_faces.push_back(n);
    }
  }
  out.materials.push_back(Material{.name = material});
  return out;
}

// Faces of `patch` outside its connected components whose bounding-box diagonal is below
// `min_diagonal`.
std::vector<char> island_mask(const Mesh& patch, double min_diagonal, std::int64_t& dropped) {
  const std::vector<int> root = face_components(patch.faces, patch.positions.size());
  // Bounding box of every component, accumulated at its root.
  const Eigen::Vector3f inf = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
  std::vector<Eigen::Vector3f> lo(patch.positions.size(), inf), hi(patch.positions.size(), -inf);
  for (std::size_t f = 0; f < patch.faces.size(); ++f) {
    const auto r = static_cast<std::size_t>(root[f]);
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f& p = patch.positions[static_cast<std::size_t>(patch.faces[f][k])];
      lo[r] = lo[r].cwiseMin(p);
      hi[r] = hi[r].cwiseMax(p);
    }
  }
  std::vector<char> keep(patch.faces.size(), 1);
  dropped = 0;
  for (std::size_t f = 0; f < patch.faces.size(); ++f) {
    const auto r = static_cast<std::size_t>(root[f]);
    if (static_cast<double>((hi[r] - lo[r]).norm()) < min_diagonal) {
      keep[f] = 0;
      ++dropped;
    }
  }
  return keep;
}

}  // namespace fusion_detail

std::vector<int> frontal_faces(const Mesh& mesh, std::span<const Camera> views,
                               double frontal_cosine) {
  if (!std::isfinite(frontal_cosine)) {
    throw InputError("frontal_faces: frontal_cosine must be finite (0.1 by default)");
  }
  if (views.empty()) return {};
  const MeshRenderer renderer(mesh);
  std::vector<char> seen(mesh.faces.size(), 0);
  // Face normals once, in double: the test |n · d| ≥ c is made per hit pixel.
  std::vector<Eigen::Vector3d> normals(mesh.faces.size());
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    const Eigen::Vector3d a = area_vector2(mesh, mesh.faces[f]);
    const double len = a.norm();
    normals[f] = len > 0.0 ? Eigen::Vector3d(a / len) : Eigen::Vector3d::Zero();
  }
  GBuffer g;
  for (const Camera& camera : views) {
    renderer.render(camera, g);
    const Eigen::Vector3d d = view_direction(camera);
    for (const std::int32_t f : g.face_id) {
      if (f < 0 || seen[static_cast<std::size_t>(f)]) continue;
      if (std::abs(normals[static_cast<std::size_t>(f)].dot(d)) >= frontal_cosine) {
        seen[static_cast<std::size_t>(f)] = 1;
      }
    }
  }
  std::vector<int> out;
  for (std::size_t f = 0; f < seen.size(); ++f) {
    if (seen[f]) out.push_back(static_cast<int>(f));
  }
  return out;
}

Mesh remove_faces(const Mesh& mesh, std::span<const int> faces_to_remove) {
  check_mesh(mesh, "remove_faces");
  std::vector<char> keep(mesh.faces.size(), 1);
  for (const int f : faces_to_remove) {
    if (f < 0 || static_cast<std::size_t>(f) >= mesh.faces.size()) {
      throw InputError("remove_faces: face index " + std::to_string(f) + " out of range [0, " +
                       std::to_string(mesh.faces.size()) + ")");
    }
    keep[static_cast<std::size_t>(f)] = 0;
  }
  return compact(mesh, mesh.faces, keep, "fused");
}

Mesh drop_small_islands(const Mesh& patch, double min_diagonal, std::int64_t* faces_dropped) {
  check_mesh(patch, "drop_small_islands");
  std::int64_t dropped = 0;
  const std::vector<char> keep = island_mask(patch, min_diagonal, dropped);
  if (faces_dropped) *faces_dropped = dropped;
  return compact(patch, patch.faces, keep, "patch");
}

Mesh clean_mesh(const Mesh& mesh, double merge_distance_fraction, double min_component_fraction,
                std::int64_t* components_dropped) {
  if (!(merge_distance_fraction >= 0.0) || !(min_component_fraction >= 0.0) ||
      !std::isfinite(merge_distance_fraction) || !std::isfinite(min_component_fraction)) {
    throw InputError(
        "clean_mesh: merge_distance_fraction and min_component_fraction must be "
        "finite and ≥ 0 (defaults 1e-6 and 0.01)");
  }
  check_mesh(mesh, "clean_mesh");
  if (components_dropped) *components_dropped = 0;
  if (mesh.faces.empty()) return compact(mesh, mesh.faces, {}, "fused");

  std::vector<char> used(mesh.positions.size(), 0);
  for (const auto& t : mesh.faces) {
    for (int k = 0; k < 3; ++k) used[static_cast<std::size_t>(t[k])] = 1;
  }
  const Bounds box = bounding_box(mesh);
  const std::vector<int> rep =
      weld_map(mesh, used, box, merge_distance_fraction * static_cast<double>(box.diagonal()));

  std::vector<Eigen::Vector3i> faces(mesh.faces.size());
  std::vector<char> keep(mesh.faces.size(), 1);
  std::int64_t left = 0;
  for (std::size_t f = 0; f < faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) faces[f][k] = rep[static_cast<std::size_t>(mesh.faces[f][k])];
    const Eigen::Vector3i& t = faces[f];
    keep[f] = t[0] != t[1] && t[1] != t[2] && t[0] != t[2];  // collapsed by the weld
    left += keep[f];
  }

  // Components are counted over the faces that survived the weld, so that collapsed slivers
  // neither join nor inflate them.
  const std::vector<int> root = face_components(faces, mesh.positions.size(), &keep);
  // Components are measured by area, not by face count: the patches of high-resolution views
  // have far more (and smaller) faces than the mesh they are merged into, so a face count would
  // drop, say, the whole unrefined back of a 20k-face input next to a 1M-face 1024² patch.
  std::vector<double> area(mesh.positions.size(), 0.0);
  double total = 0.0;
  for (std::size_t f = 0; f < faces.size(); ++f) {
    if (root[f] < 0) continue;
    const Eigen::Vector3f& a = mesh.positions[static_cast<std::size_t>(faces[f][0])];
    const Eigen::Vector3f& b = mesh.positions[static_cast<std::size_t>(faces[f][1])];
    const Eigen::Vector3f& c = mesh.positions[static_cast<std::size_t>(faces[f][2])];
    const double fa = 0.5 * static_cast<double>((b - a).cross(c - a).norm());
    area[static_cast<std::size_t>(root[f])] += fa;
    total += fa;
  }
  const double min_area = min_component_fraction * total;
  std::vector<std::uint8_t> has_face(mesh.positions.size(), 0);
  for (const int r : root) {
    if (r >= 0) has_face[static_cast<std::size_t>(r)] = 1;
  }
  std::int64_t dropped = 0;
  for (std::size_t r = 0; r < area.size(); ++r) {
    if (has_face[r] && area[r] < min_area) ++dropped;
  }
  for (std::size_t f = 0; f < faces.size(); ++f) {
    if (root[f] >= 0 && area[static_cast<std::size_t>(root[f])] < min_area) keep[f] = 0;
  }
  if (components_dropped) *components_dropped = dropped;
  return compact(mesh, faces, keep, "fused");
}

}  // namespace e3d
