#include "geometry/simplify.hpp"

#include <meshoptimizer.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <type_traits>
#include <unordered_map>
#include <utility>
#include <vector>

#include <spdlog/spdlog.h>

#include "core/error.hpp"
#include "core/mesh_check.hpp"

namespace e3d {

namespace {

// A face corner's attribute combination: (position, uv, normal, material); −1 where absent.
using WedgeKey = std::array<int, 4>;

struct WedgeKeyHash {
  std::size_t operator()(const WedgeKey& k) const {
    std::size_t h = 0;
    for (const int v : k) {
      h ^= static_cast<std::size_t>(static_cast<unsigned>(v)) + 0x9E3779B97F4A7C15ull + (h << 6) +
           (h >> 2);
    }
    return h;
  }
};

struct WedgeMesh {
  std::vector<WedgeKey> wedges;       // attribute indices of each wedge
  std::vector<float> positions;       // 3 floats per wedge, copied from the wedge's position
  std::vector<unsigned int> indices;  // 3 per face, into wedges
  // Area-weighted normal of the input faces around each wedge: which side is up, for fold repair.
  std::vector<Eigen::Vector3d> surface_normals;
};

void check_range(const std::vector<Eigen::Vector3i>& index_faces, std::size_t count,
                 const char* what) {
  for (std::size_t f = 0; f < index_faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int i = index_faces[f][k];
      if (i < 0 || static_cast<std::size_t>(i) >= count) {
        throw InputError("simplify_mesh: face " + std::to_string(f) + " has " + what + " index " +
                         std::to_string(i) + " out of range [0, " + std::to_string(count) +
                         "); run sanitize_mesh on the input first");
      }
    }
  }
}

void check_input(const Mesh& mesh) {
  const std::size_t nf = mesh.faces.size();
  if (nf == 0) throw InputError("simplify_mesh: the mesh has no faces");
  if ((mesh.has_uvs() && mesh.uv_faces.size() != nf) ||
      (mesh.has_normals() && mesh.normal_faces.size() != nf) ||
      (!mesh.face_materials.empty() && mesh.face_materials.size() != nf)) {
    throw InputError("simplify_mesh: index arrays of the mesh differ in size from its faces");
  }
  if (mesh.has_colors() && mesh.colors.size() != mesh.positions.size()) {
    throw InputError("simplify_mesh: vertex colour count differs from the vertex count");
  }
  check_range(mesh.faces, mesh.positions.size(), "vertex");
  check_range(mesh.uv_faces, mesh.uvs.size(), "UV");
  check_range(mesh.normal_faces, mesh.normals.size(), "normal");
}

WedgeMesh build_wedges(const Mesh& mesh) {
  WedgeMesh w;
  const std::size_t nf = mesh.faces.size();
  if (nf * 3 > std::numeric_limits<unsigned int>::max()) {
    throw InputError("simplify_mesh: too many faces for 32-bit indices");
  }
  std::unordered_map<WedgeKey, unsigned int, WedgeKeyHash> lookup;
  lookup.reserve(nf * 2);
  w.indices.reserve(nf * 3);
  for (std::size_t f = 0; f < nf; ++f) {
    const Eigen::Vector3d n = face_normal(mesh, f).cast<double>() * face_area(mesh, f);
    for (int k = 0; k < 3; ++k) {
      const WedgeKey key{mesh.faces[f][k], mesh.has_uvs() ? mesh.uv_faces[f][k] : -1,
                         mesh.has_normals() ? mesh.normal_faces[f][k] : -1, mesh.material_of(f)};
      const auto [it, inserted] =
          lookup.try_emplace(key, static_cast<unsigned int>(w.wedges.size()));
      if (inserted) {
        w.wedges.push_back(key);
        const Eigen::Vector3f& p = mesh.positions[static_cast<std::size_t>(key[0])];
        w.positions.insert(w.positions.end(), {p.x(), p.y(), p.z()});
        w.surface_normals.emplace_back(Eigen::Vector3d::Zero());
      }
      w.surface_normals[it->second] += n;
      w.indices.push_back(it->second);
    }
  }
  return w;
}

struct Attempt {
  std::vector<unsigned int> indices;
  float error = 0.0f;
  double bound = 0.0;
};

Attempt run_meshopt(const WedgeMesh& w, std::size_t target_faces, double bound, bool lock_border) {
  Attempt a;
  a.bound = bound;
  a.indices.resize(w.indices.size());  // meshopt's worst case is the input size
  const unsigned int flags = lock_border ? unsigned{meshopt_SimplifyLockBorder} : 0u;
  const std::size_t n = meshopt_simplify(
      a.indices.data(), w.indices.data(), w.indices.size(), w.positions.data(), w.wedges.size(),
      sizeof(float) * 3, target_faces * 3, static_cast<float>(bound), flags, &a.error);
  a.indices.resize(n);
  return a;
}

// For each wedge, the first wedge with bit-identical coordinates: the vertex meshopt sees.
std::vector<unsigned int> position_classes(const WedgeMesh& w) {
  struct Hash {
    std::size_t operator()(const std::array<float, 3>& p) const {
      std::array<std::uint32_t, 3> b{};
      std::memcpy(b.data(), p.data(), sizeof(b));
      return (std::size_t{b[0]} * 73856093u) ^ (std::size_t{b[1]} * 19349663u) ^
             (std::size_t{b[2]} * 83492791u);
    }
  };
  struct Equal {  // bitwise, as meshopt compares (so −0 ≠ +0 and NaN never occurs)
    bool operator()(const std::array<float, 3>& a, const std::array<float, 3>& b) const {
      return std::memcmp(a.data(), b.data(), sizeof(a)) == 0;
    }
  };
  std::unordered_map<std::array<float, 3>, unsigned int, Hash, Equal> first;
  first.reserve(w.wedges.size());
  std::vector<unsigned int> cls(w.wedges.size());
  for (std::size_t i = 0; i < w.wedges.size(); ++i) {
    const std::array<float, 3> p{w.positions[3 * i], w.positions[3 * i + 1],
                                 w.positions[3 * i + 2]};
    cls[i] = first.try_emplace(p, static_cast<unsigned int>(i)).first->second;
  }
  return cls;
}

// meshopt 0.18 does not check the link condition of a collapse, so on fine meshes it sometimes
// pinches the surface into "flaps": two triangles on the same three vertices, back to back,
// hanging off non-manifold edges. A flap covers no area of the surface; both triangles go. A
// same-orientation duplicate loses its copies. Returns the number of triangles removed.
std::size_t remove_flaps(const std::vector<unsigned int>& cls, std::vector<unsigned int>& idx) {
  const std::size_t nt = idx.size() / 3;
  struct Hash {
    std::size_t operator()(const std::array<unsigned int, 3>& k) const {
      return (std::size_t{k[0]} * 73856093u) ^ (std::size_t{k[1]} * 19349663u) ^
             (std::size_t{k[2]} * 83492791u);
    }
  };
  // Sorted vertex triple → the triangles on it, split by orientation (even / odd permutation).
  std::unordered_map<std::array<unsigned int, 3>, std::array<std::vector<std::size_t>, 2>, Hash>
      groups;
  for (std::size_t t = 0; t < nt; ++t) {
    std::array<unsigned int, 3> k{cls[idx[3 * t]], cls[idx[3 * t + 1]], cls[idx[3 * t + 2]]};
    if (k[0] == k[1] || k[1] == k[2] || k[0] == k[2]) continue;
    // Rotate the smallest first; then (a, b, c) with b < c is one orientation, b > c the other.
    while (k[0] > k[1] || k[0] > k[2]) std::rotate(k.begin(), k.begin() + 1, k.end());
    const int odd = k[1] > k[2] ? 1 : 0;
    if (odd) std::swap(k[1], k[2]);
    groups[k][static_cast<std::size_t>(odd)].push_back(t);
  }
  std::vector<char> drop(nt, 0);
  std::size_t dropped = 0;
  for (const auto& [key, sides] : groups) {
    if (sides[0].size() + sides[1].size() < 2) continue;
    // Back-to-back pairs go; of the same-orientation copies left over, the first stays.
    const std::size_t pairs = std::min(sides[0].size(), sides[1].size());
    for (const auto& list : sides) {
      for (std::size_t i = 0; i < list.size(); ++i) {
        if (i < pairs || i > pairs) {
          drop[list[i]] = 1;
          ++dropped;
        }
      }
    }
  }
  if (dropped == 0) return 0;
  std::size_t out = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    if (drop[t]) continue;
    for (int k = 0; k < 3; ++k) idx[3 * out + k] = idx[3 * t + k];
    ++out;
  }
  idx.resize(3 * out);
  return dropped;
}

// Repairs the triangles meshopt 0.18 leaves flat or upside down. Its flip test passes a collapse
// when a triangle's old or new normal is exactly zero and does not see every fold its collapses
// make together, so it leaves flat triangles ("caps": three collinear corners, on exactly planar
// regions) and folds (a face lying on its neighbours, upside down). sanitize_mesh would drop a
// cap and leave an open edge of zero width; a fold would stay. Both are repaired by flipping an
// edge of the bad triangle with the neighbour across it: T = (u, v, x) and N = (v, u, d) become
// (u, d, x) and (d, v, x), with the same outline and the same face count. A flip is made only if
// the edge is manifold, N uses the same wedges on it (so a flip never crosses a seam), both new
// triangles have non-zero area and face up (normal · the input surface normal at their corners
// > 0), and the new edge d–x does not exist yet. Returns the number of flips; `remaining_folds`
// gets the triangles still upside down afterwards (flat ones are left to sanitize_mesh).
std::size_t repair_folds(const WedgeMesh& w, const std::vector<unsigned int>& cls,
                         std::vector<unsigned int>& idx, std::size_t& remaining_folds) {
  const std::size_t nt = idx.size() / 3;
  const auto pos = [&](unsigned i) {
    return Eigen::Vector3d(w.positions[3 * i], w.positions[3 * i + 1], w.positions[3 * i + 2]);
  };
  // Same arithmetic as face_area (double cross product of the float positions), so "flat" here
  // is exactly what sanitize_mesh drops.
  enum class Shape { kGood, kFlat, kFolded };
  const auto shape = [&](unsigned a, unsigned b, unsigned c) {
    const Eigen::Vector3d n = (pos(b) - pos(a)).cross(pos(c) - pos(a));
    if (n.squaredNorm() == 0.0) return Shape::kFlat;
    const Eigen::Vector3d up = w.surface_normals[a] + w.surface_normals[b] + w.surface_normals[c];
    return n.dot(up) > 0.0 ? Shape::kGood : Shape::kFolded;
  };
  // Directed edges between position classes (what meshopt sees as vertices), with how many
  // triangles use each and one of them.
  struct EdgeUse {
    std::size_t face = 0;
    int count = 0;
  };
  std::unordered_map<std::uint64_t, EdgeUse> edges;
  edges.reserve(idx.size());
  const auto key = [&](unsigned a, unsigned b) {
    return (static_cast<std::uint64_t>(cls[a]) << 32) | static_cast<std::uint64_t>(cls[b]);
  };
  const auto add = [&](std::size_t t) {
    for (int k = 0; k < 3; ++k) {
      EdgeUse& e = edges[key(idx[3 * t + k], idx[3 * t + (k + 1) % 3])];
      e.face = t;
      ++e.count;
    }
  };
  const auto remove = [&](std::size_t t) {
    for (int k = 0; k < 3; ++k) {
      const auto it = edges.find(key(idx[3 * t + k], idx[3 * t + (k + 1) % 3]));
      if (--it->second.count == 0) edges.erase(it);
    }
  };
  const auto uses = [&](unsigned a, unsigned b) {
    const auto it = edges.find(key(a, b));
    return it == edges.end() ? 0 : it->second.count;
  };
  for (std::size_t t = 0; t < nt; ++t) add(t);

  std::size_t flips = 0;
  std::vector<std::size_t> bad;
  for (int round = 0; round < 16; ++round) {
    bad.clear();
    for (std::size_t t = 0; t < nt; ++t) {
      if (shape(idx[3 * t], idx[3 * t + 1], idx[3 * t + 2]) != Shape::kGood) bad.push_back(t);
    }
    std::size_t this_round = 0;
    for (const std::size_t t : bad) {
      if (shape(idx[3 * t], idx[3 * t + 1], idx[3 * t + 2]) == Shape::kGood) continue;
      for (int k = 0; k < 3; ++k) {
        const unsigned u = idx[3 * t + k], v = idx[3 * t + (k + 1) % 3],
                       x = idx[3 * t + (k + 2) % 3];
        if (uses(u, v) != 1 || uses(v, u) != 1) continue;  // open, seam-less or non-manifold
        const std::size_t n = edges.find(key(v, u))->second.face;
        int kv = 0;
        while (kv < 3 && idx[3 * n + kv] != v) ++kv;  // same wedges, or a seam runs here
        if (kv == 3 || idx[3 * n + (kv + 1) % 3] != u) continue;
        const unsigned d = idx[3 * n + (kv + 2) % 3];
        if (cls[d] == cls[x] || uses(d, x) > 0 || uses(x, d) > 0) continue;
        const int good_before = (shape(d, u, v) == Shape::kGood ? 1 : 0);  // T is not good
        const int good_after =
            (shape(u, d, x) == Shape::kGood ? 1 : 0) + (shape(d, v, x) == Shape::kGood ? 1 : 0);
        if (good_after <= good_before || shape(u, d, x) == Shape::kFlat ||
            shape(d, v, x) == Shape::kFlat) {
          continue;
        }
        remove(t);
        remove(n);
        idx[3 * t] = u;
        idx[3 * t + 1] = d;
        idx[3 * t + 2] = x;
        idx[3 * n] = d;
        idx[3 * n + 1] = v;
        idx[3 * n + 2] = x;
        add(t);
        add(n);
        ++this_round;
        break;
      }
    }
    flips += this_round;
    if (this_round == 0) break;
  }
  remaining_folds = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    remaining_folds += shape(idx[3 * t], idx[3 * t + 1], idx[3 * t + 2]) == Shape::kFolded ? 1 : 0;
  }
  return flips;
}

// Drops positions (with their colours), UVs and normals that no face references.
void compact_unused(Mesh& mesh) {
  auto compact = [](auto& values, std::vector<Eigen::Vector3i>& index_faces, auto* parallel) {
    if (values.empty()) return;
    std::vector<int> remap(values.size(), -1);
    int next = 0;
    for (auto& f : index_faces) {
      for (int k = 0; k < 3; ++k) {
        int& r = remap[static_cast<std::size_t>(f[k])];
        if (r < 0) r = next++;
        f[k] = r;
      }
    }
    auto apply = [&](auto& v) {
      std::remove_reference_t<decltype(v)> out(static_cast<std::size_t>(next));
      for (std::size_t i = 0; i < remap.size(); ++i) {
        if (remap[i] >= 0) out[static_cast<std::size_t>(remap[i])] = v[i];
      }
      v = std::move(out);
    };
    apply(values);
    if (parallel != nullptr && !parallel->empty()) apply(*parallel);
  };
  compact(mesh.positions, mesh.faces, &mesh.colors);
  compact(mesh.uvs, mesh.uv_faces, static_cast<std::vector<Eigen::Vector2f>*>(nullptr));
  compact(mesh.normals, mesh.normal_faces, static_cast<std::vector<Eigen::Vector3f>*>(nullptr));
}

}  // namespace

Mesh simplify_mesh(const Mesh& mesh, const SimplifyOptions& options, SimplifyReport* report) {
  if (!std::isfinite(options.face_fraction) || options.face_fraction <= 0.0 ||
      options.face_fraction > 1.0) {
    throw InputError("simplify_mesh: face fraction " + std::to_string(options.face_fraction) +
                     " is outside (0, 1]; give e.g. 0.2 to keep 20% of the faces");
  }
  if (!std::isfinite(options.max_error) || options.max_error < 0.0) {
    throw InputError("simplify_mesh: max_error " + std::to_string(options.max_error) +
                     " must be finite and non-negative (relative to the mesh extent)");
  }
  check_input(mesh);

  const std::size_t faces_before = mesh.faces.size();
  const std::size_t target = std::max<std::size_t>(
      1, static_cast<std::size_t>(
             std::llround(options.face_fraction * static_cast<double>(faces_before))));
  const WedgeMesh w = build_wedges(mesh);

  // The error-bound schedule of SimplifyOptions::max_error. Every attempt restarts from the input
  // so that the quadrics, and the reported error, refer to the original surface.
  double bound = std::min(options.max_error, 1.0);
  Attempt best = run_meshopt(w, target, bound, options.lock_border);
  int attempts = 1;
  while (best.indices.size() / 3 > target && bound < 1.0) {
    bound = std::min(1.0, std::max(2.0 * bound, 1e-3));
    Attempt next = run_meshopt(w, target, bound, options.lock_border);
    ++attempts;
    if (next.indices.size() < best.indices.size()) best = std::move(next);
  }
  if (best.indices.size() / 3 > target) {
    spdlog::warn(
        "simplify_mesh: stopped at {} faces, above the target of {} (seams, borders or topology "
        "allow no further collapse); relative error {:.4g}",
        best.indices.size() / 3, target, best.error);
  }

  const std::vector<unsigned int> cls = position_classes(w);
  const std::size_t flaps = remove_flaps(cls, best.indices);
  std::size_t folds = 0;
  const std::size_t flips = repair_folds(w, cls, best.indices, folds);
  if (folds > 0) {
    spdlog::warn(
        "simplify_mesh: {} face(s) of the result are folded over (upside down) and could not be "
        "repaired by edge flips",
        folds);
  }

  Mesh out;
  out.positions = mesh.positions;
  out.colors = mesh.colors;
  out.uvs = mesh.uvs;
  out.normals = mesh.normals;
  out.materials = mesh.materials;
  const std::size_t nf = best.indices.size() / 3;
  out.faces.reserve(nf);
  if (mesh.has_uvs()) out.uv_faces.reserve(nf);
  if (mesh.has_normals()) out.normal_faces.reserve(nf);
  if (!mesh.face_materials.empty()) out.face_materials.reserve(nf);
  for (std::size_t f = 0; f < nf; ++f) {
    const WedgeKey& a = w.wedges[best.indices[3 * f]];
    const WedgeKey& b = w.wedges[best.indices[3 * f + 1]];
    const WedgeKey& c = w.wedges[best.indices[3 * f + 2]];
    out.faces.push_back({a[0], b[0], c[0]});
    if (mesh.has_uvs()) out.uv_faces.push_back({a[1], b[1], c[1]});
    if (mesh.has_normals()) out.normal_faces.push_back({a[2], b[2], c[2]});
    // A seam collapse moves each wedge onto the wedge of its own side, so the corners agree on
    // the material; corner 0 is as good as any.
    if (!mesh.face_materials.empty()) out.face_materials.push_back(a[3]);
  }
  if (out.faces.empty()) {
    throw InputError("simplify_mesh: meshoptimizer removed every face of the mesh");
  }
  const SanitizeReport sanitized = sanitize_mesh(out, "simplify_mesh");
  // out.uv_faces still index mesh.uvs here, as refit_uvs requires.
  UvRefitReport refit;
  if (options.refit_uvs) refit = refit_uvs(mesh, out, options.uv_refit);
  compact_unused(out);

  if (report != nullptr) {
    report->faces_before = faces_before;
    report->faces_target = target;
    report->faces_after = out.faces.size();
    report->error = static_cast<double>(best.error);
    report->error_bound = best.bound;
    report->attempts = attempts;
    report->edges_flipped = flips;
    report->flap_faces_removed = flaps;
    report->faces_folded = folds;
    report->faces_dropped = sanitized.degenerate_faces_dropped + sanitized.duplicate_faces_dropped;
    report->uv_refit = refit;
  }
  spdlog::debug(
      "simplify_mesh: {} -> {} faces (target {}), error {:.4g} at bound {:.4g}, {} "
      "attempt(s), {} flap face(s) removed, {} edge flip(s) repairing flat or folded faces",
      faces_before, out.faces.size(), target, best.error, best.bound, attempts, flaps, flips);
  if (refit.samples_used > 0) {
    spdlog::debug(
        "simplify_mesh: UV refit from {} of {} samples, RMS UV residual {:.4g} -> {:.4g} {}, {} "
        "UV face(s) the first solve flipped, {} UV(s) pinned, {} chart(s) damped, {} kept",
        refit.samples_used, refit.samples, refit.rms_before, refit.rms_after,
        refit.rms_in_texels ? "texels" : "UV units", refit.uv_faces_flipped, refit.uvs_pinned,
        refit.charts_damped, refit.charts_kept);
  }
  return out;
}

}  // namespace e3d
