#include "geometry/simplify.hpp"

#include <meshoptimizer.h>

#include <algorithm>
#include <array>
#include <cmath>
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
    for (int k = 0; k < 3; ++k) {
      const WedgeKey key{mesh.faces[f][k], mesh.has_uvs() ? mesh.uv_faces[f][k] : -1,
                         mesh.has_normals() ? mesh.normal_faces[f][k] : -1, mesh.material_of(f)};
      const auto [it, inserted] =
          lookup.try_emplace(key, static_cast<unsigned int>(w.wedges.size()));
      if (inserted) {
        w.wedges.push_back(key);
        const Eigen::Vector3f& p = mesh.positions[static_cast<std::size_t>(key[0])];
        w.positions.insert(w.positions.end(), {p.x(), p.y(), p.z()});
      }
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
  const std::size_t n = meshopt_simplify(a.indices.data(), w.indices.data(), w.indices.size(),
                                         w.positions.data(), w.wedges.size(), sizeof(float) * 3,
                                         target_faces * 3, static_cast<float>(bound), flags,
                                         &a.error);
  a.indices.resize(n);
  return a;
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
      1, static_cast<std::size_t>(std::llround(options.face_fraction *
                                               static_cast<double>(faces_before))));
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
  sanitize_mesh(out, "simplify_mesh");
  compact_unused(out);

  if (report != nullptr) {
    report->faces_before = faces_before;
    report->faces_target = target;
    report->faces_after = out.faces.size();
    report->error = static_cast<double>(best.error);
    report->error_bound = best.bound;
    report->attempts = attempts;
  }
  spdlog::debug("simplify_mesh: {} -> {} faces (target {}), error {:.4g} at bound {:.4g}, {} "
                "attempt(s)",
                faces_before, out.faces.size(), target, best.error, best.bound, attempts);
  return out;
}

}  // namespace e3d
