#include "geometry/fusion.hpp"

// Open3D only here: its headers take long to compile.
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/TriangleMesh.h>
#include <spdlog/spdlog.h>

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
#include "render/gbuffer.hpp"

namespace e3d {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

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

// Union-find with path halving; indices are vertex indices.
class DisjointSets {
 public:
  explicit DisjointSets(std::size_t n) : parent_(n) {
    std::iota(parent_.begin(), parent_.end(), 0);
  }
  int find(int i) {
    while (parent_[static_cast<std::size_t>(i)] != i) {
      int& p = parent_[static_cast<std::size_t>(i)];
      p = parent_[static_cast<std::size_t>(p)];
      i = p;
    }
    return i;
  }
  void unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a != b) parent_[static_cast<std::size_t>(std::max(a, b))] = std::min(a, b);
  }

 private:
  std::vector<int> parent_;
};

// Component root of every face (through shared vertex indices); with `live`, only the faces
// flagged there connect vertices (the others get −1).
std::vector<int> face_components(const std::vector<Eigen::Vector3i>& faces, std::size_t vertices,
                                 const std::vector<char>* live = nullptr) {
  DisjointSets sets(vertices);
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

Eigen::Vector3d corner(const Mesh& m, const Eigen::Vector3i& t, int k) {
  return m.positions[static_cast<std::size_t>(t[k])].cast<double>();
}

// Twice the area vector of a triangle (counter-clockwise winding: points outward).
Eigen::Vector3d area_vector2(const Mesh& m, const Eigen::Vector3i& t) {
  const Eigen::Vector3d a = corner(m, t, 0);
  return (corner(m, t, 1) - a).cross(corner(m, t, 2) - a);
}

// Appends the faces of `part` flagged in `keep` (all without it) to `out`, with all of its
// positions (clean_mesh drops the unused ones). With `normals`, `out` carries normals for every
// face: parts without normals get their face normal on every corner, so the sampler's
// interpolation reproduces the face normal there.
void append_part(Mesh& out, const Mesh& part, const std::vector<char>* keep, bool normals) {
  const Eigen::Vector3i v0 = Eigen::Vector3i::Constant(static_cast<int>(out.positions.size()));
  const Eigen::Vector3i n0 = Eigen::Vector3i::Constant(static_cast<int>(out.normals.size()));
  out.positions.insert(out.positions.end(), part.positions.begin(), part.positions.end());
  if (normals && part.has_normals()) {
    out.normals.insert(out.normals.end(), part.normals.begin(), part.normals.end());
  }
  for (std::size_t f = 0; f < part.faces.size(); ++f) {
    if (keep && !(*keep)[f]) continue;
    out.faces.push_back(part.faces[f] + v0);
    if (!normals) continue;
    if (part.has_normals()) {
      out.normal_faces.push_back(part.normal_faces[f] + n0);
      continue;
    }
    const Eigen::Vector3d a = area_vector2(part, part.faces[f]);
    const double len = a.norm();
    out.normals.push_back(len > 0.0 ? Eigen::Vector3f((a / len).cast<float>())
                                    : Eigen::Vector3f::Zero());
    out.normal_faces.push_back(Eigen::Vector3i::Constant(static_cast<int>(out.normals.size()) - 1));
  }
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

OrientedPoints sample_oriented_points(const Mesh& mesh, std::int64_t count, std::uint64_t seed) {
  if (count <= 0) {
    throw InputError("sample_oriented_points: the point count must be positive (got " +
                     std::to_string(count) + ")");
  }
  check_mesh(mesh, "sample_oriented_points");
  if (mesh.faces.empty()) {
    throw InputError("sample_oriented_points: the mesh has no faces, nothing to sample");
  }
  const std::size_t nf = mesh.faces.size();
  std::vector<double> cdf(nf);
  double total = 0.0;
  for (std::size_t f = 0; f < nf; ++f) {
    total += 0.5 * area_vector2(mesh, mesh.faces[f]).norm();
    cdf[f] = total;
  }
  if (!(total > 0.0) || !std::isfinite(total)) {
    throw InputError("sample_oriented_points: the mesh has zero (or non-finite) surface area");
  }

  OrientedPoints out;
  const auto n = static_cast<std::size_t>(count);
  out.positions.resize(n);
  out.normals.resize(n);
  // Fixed blocks, each with its own generator: the points do not depend on the thread count.
  constexpr std::size_t kBlock = 1 << 16;
  const std::size_t blocks = (n + kBlock - 1) / kBlock;
  const bool interpolate = mesh.has_normals();
#pragma omp parallel for schedule(dynamic)
  for (std::size_t b = 0; b < blocks; ++b) {
    std::seed_seq seq{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32),
                      static_cast<std::uint32_t>(b), static_cast<std::uint32_t>(b >> 32)};
    std::mt19937_64 rng(seq);
    // 53 random bits to [0, 1): the same on every standard library, unlike the distributions.
    const auto uniform = [&rng] { return static_cast<double>(rng() >> 11) * 0x1.0p-53; };
    const std::size_t end = std::min(n, (b + 1) * kBlock);
    for (std::size_t i = b * kBlock; i < end; ++i) {
      const double target = uniform() * total;
      const auto it = std::upper_bound(cdf.begin(), cdf.end(), target);
      const auto f = static_cast<std::size_t>(
          std::min<std::ptrdiff_t>(it - cdf.begin(), static_cast<std::ptrdiff_t>(nf) - 1));
      const Eigen::Vector3i& t = mesh.faces[f];
      // Uniform on the triangle: w = (1 − √u, √u (1 − v), √u v).
      const double su = std::sqrt(uniform());
      const double v = uniform();
      const Eigen::Vector3d w(1.0 - su, su * (1.0 - v), su * v);
      const Eigen::Vector3d p =
          w[0] * corner(mesh, t, 0) + w[1] * corner(mesh, t, 1) + w[2] * corner(mesh, t, 2);
      Eigen::Vector3d nrm = Eigen::Vector3d::Zero();
      if (interpolate) {
        const Eigen::Vector3i& tn = mesh.normal_faces[f];
        for (int k = 0; k < 3; ++k) {
          nrm += w[k] * mesh.normals[static_cast<std::size_t>(tn[k])].cast<double>();
        }
      }
      double len = nrm.norm();
      if (!(len > 1e-12) || !std::isfinite(len)) {
        nrm = area_vector2(mesh, t);
        len = nrm.norm();
      }
      out.positions[i] = p.cast<float>();
      out.normals[i] = (nrm / len).cast<float>();
    }
  }
  return out;
}

Mesh poisson_reconstruct(const OrientedPoints& points, int octree_depth,
                         double density_trim_quantile, int threads) {
  const std::size_t n = points.positions.size();
  if (n < 10) {
    throw InputError("poisson_reconstruct: needs at least 10 oriented points, got " +
                     std::to_string(n));
  }
  if (points.normals.size() != n) {
    throw InputError("poisson_reconstruct: " + std::to_string(points.normals.size()) +
                     " normals for " + std::to_string(n) + " points");
  }
  if (octree_depth < 1 || octree_depth > 12) {
    throw InputError(
        "poisson_reconstruct: octree depth " + std::to_string(octree_depth) +
        " is outside 1..12 (9 is the paper's; each level costs ~4-8x time and memory)");
  }
  if (!(density_trim_quantile >= 0.0 && density_trim_quantile < 1.0)) {
    throw InputError("poisson_reconstruct: density_trim_quantile must be in [0, 1) (0: off)");
  }
  open3d::geometry::PointCloud cloud;
  cloud.points_.resize(n);
  cloud.normals_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (!points.positions[i].allFinite() || !points.normals[i].allFinite()) {
      throw InputError("poisson_reconstruct: point " + std::to_string(i) +
                       " has a non-finite position or normal");
    }
    cloud.points_[i] = points.positions[i].cast<double>();
    cloud.normals_[i] = points.normals[i].cast<double>();
  }

  std::shared_ptr<open3d::geometry::TriangleMesh> result;
  std::vector<double> density;
  try {
    std::tie(result, density) = open3d::geometry::TriangleMesh::CreateFromPointCloudPoisson(
        cloud, static_cast<std::size_t>(octree_depth), /*width=*/0.0f, /*scale=*/1.1f,
        /*linear_fit=*/false, threads > 0 ? threads : -1);
  } catch (const std::exception& e) {
    throw BackendError(std::string("poisson_reconstruct: Open3D's screened Poisson failed: ") +
                       e.what());
  }
  if (!result || result->triangles_.empty() || density.size() != result->vertices_.size()) {
    throw BackendError("poisson_reconstruct: Open3D's screened Poisson returned no surface for " +
                       std::to_string(n) + " points at depth " + std::to_string(octree_depth));
  }

  Mesh mesh;
  mesh.positions.resize(result->vertices_.size());
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    mesh.positions[i] = result->vertices_[i].cast<float>();
  }
  mesh.faces.assign(result->triangles_.begin(), result->triangles_.end());

  if (density_trim_quantile > 0.0) {
    std::vector<double> sorted = density;
    const auto q =
        static_cast<std::size_t>(density_trim_quantile * static_cast<double>(sorted.size() - 1));
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(q), sorted.end());
    const double threshold = sorted[q];
    std::vector<char> keep(mesh.faces.size(), 1);
    for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
      for (int k = 0; k < 3; ++k) {
        if (density[static_cast<std::size_t>(mesh.faces[f][k])] < threshold) keep[f] = 0;
      }
    }
    mesh = compact(mesh, mesh.faces, keep, "fused");
    if (mesh.faces.empty()) {
      throw InputError("poisson_reconstruct: the density trim at quantile " +
                       std::to_string(density_trim_quantile) + " removed every face");
    }
  }
  // Where the indicator function is exactly at the iso-value on an octree corner, the marching
  // cubes emit several vertices at one position with zero-area triangles between them: manifold
  // by index, but pinched once positions are compared (seen at depth 8 on a sphere). Welding them
  // and dropping the collapsed triangles closes the pinch.
  mesh = clean_mesh(mesh, 1e-7, 0.0);
  compute_vertex_normals(mesh);
  return mesh;
}

Mesh fuse_patches(const Mesh& current, std::span<const Camera> views, std::span<const Mesh> patches,
                  const FusionOptions& options, FusionStats* stats) {
  if (current.faces.empty()) {
    throw InputError("fuse_patches: the current mesh has no faces");
  }
  if (!std::isfinite(options.frontal_cosine) || !(options.min_island_fraction >= 0.0) ||
      !std::isfinite(options.min_island_fraction)) {
    throw InputError(
        "fuse_patches: frontal_cosine and min_island_fraction must be finite, "
        "min_island_fraction ≥ 0 (defaults 0.1 and 0.05)");
  }
  if (options.sample_points < 10) {
    throw InputError("fuse_patches: sample_points must be at least 10 (1M by default), got " +
                     std::to_string(options.sample_points));
  }
  if (options.octree_depth < 1 || options.octree_depth > 12) {
    throw InputError("fuse_patches: octree_depth must be in 1..12 (9 by default), got " +
                     std::to_string(options.octree_depth));
  }
  check_mesh(current, "fuse_patches: current mesh");
  for (std::size_t i = 0; i < patches.size(); ++i) {
    check_mesh(patches[i], "fuse_patches: patch " + std::to_string(i));
  }
  FusionStats s;
  s.faces_in = static_cast<std::int64_t>(current.faces.size());

  auto t0 = Clock::now();
  const std::vector<int> seen = frontal_faces(current, views, options.frontal_cosine);
  const Mesh kept = remove_faces(current, seen);
  s.faces_removed = static_cast<std::int64_t>(seen.size());
  s.seconds_remove = seconds_since(t0);

  t0 = Clock::now();
  const double min_island =
      options.min_island_fraction * static_cast<double>(bounding_box(current).diagonal());
  // One concatenation of the kept part of `current` and the patches without their islands; the
  // positions of dropped faces ride along and clean_mesh drops them.
  std::vector<std::vector<char>> island_keep(patches.size());
  bool normals = kept.has_normals();
  std::size_t positions = kept.positions.size(), faces = kept.faces.size();
  for (std::size_t i = 0; i < patches.size(); ++i) {
    std::int64_t dropped = 0;
    island_keep[i] = island_mask(patches[i], min_island, dropped);
    s.patch_faces += static_cast<std::int64_t>(patches[i].faces.size());
    s.patch_faces_dropped += dropped;
    normals = normals || patches[i].has_normals();
    positions += patches[i].positions.size();
    faces += patches[i].faces.size();
  }
  Mesh combined;
  combined.positions.reserve(positions);
  combined.faces.reserve(faces);
  if (normals) {
    combined.normal_faces.reserve(faces);
    combined.normals.reserve(positions);
  }
  append_part(combined, kept, nullptr, normals);
  for (std::size_t i = 0; i < patches.size(); ++i) {
    append_part(combined, patches[i], &island_keep[i], normals);
  }
  island_keep.clear();
  const Mesh cleaned = clean_mesh(combined, options.merge_distance_fraction,
                                  options.min_component_fraction, &s.components_dropped);
  combined = Mesh{};
  s.faces_cleaned = static_cast<std::int64_t>(cleaned.faces.size());
  s.seconds_clean = seconds_since(t0);
  if (cleaned.faces.empty()) {
    throw InputError(
        "fuse_patches: nothing is left to reconstruct after removing the frontal "
        "faces and cleaning (no patch faces and no kept faces of the current mesh)");
  }

  t0 = Clock::now();
  const OrientedPoints points =
      sample_oriented_points(cleaned, options.sample_points, options.seed);
  s.points = static_cast<std::int64_t>(points.positions.size());
  s.seconds_sample = seconds_since(t0);

  t0 = Clock::now();
  Mesh fused = poisson_reconstruct(points, options.octree_depth, options.density_trim_quantile,
                                   options.threads);
  s.seconds_poisson = seconds_since(t0);
  s.faces_out = static_cast<std::int64_t>(fused.faces.size());
  s.vertices_out = static_cast<std::int64_t>(fused.positions.size());

  spdlog::debug(
      "fusion: {} faces in, {} removed; {} patch faces, {} in islands; {} faces after clean "
      "({} components dropped); {} points; {} faces out ({:.2f} + {:.2f} + {:.2f} + {:.2f} s)",
      s.faces_in, s.faces_removed, s.patch_faces, s.patch_faces_dropped, s.faces_cleaned,
      s.components_dropped, s.points, s.faces_out, s.seconds_remove, s.seconds_clean,
      s.seconds_sample, s.seconds_poisson);
  if (stats) *stats = s;
  return fused;
}

}  // namespace e3d
