#include "core/mesh_check.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <unordered_set>

#include <spdlog/spdlog.h>

#include "core/error.hpp"

namespace e3d {

namespace {

template <typename Vec>
std::size_t count_non_finite(const std::vector<Vec>& values) {
  return static_cast<std::size_t>(
      std::count_if(values.begin(), values.end(), [](const Vec& v) { return !v.allFinite(); }));
}

void check_indices(const std::vector<Eigen::Vector3i>& index_faces, std::size_t count,
                   const char* what, const std::string& source) {
  for (std::size_t f = 0; f < index_faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int i = index_faces[f][k];
      if (i < 0 || static_cast<std::size_t>(i) >= count) {
        throw InputError(source + ": face " + std::to_string(f) + " has " + what + " index " +
                         std::to_string(i) + " out of range [0, " + std::to_string(count) + ")");
      }
    }
  }
}

struct FaceKeyHash {
  std::size_t operator()(const std::array<int, 3>& k) const {
    std::size_t h = static_cast<std::size_t>(k[0]) * 0x9E3779B97F4A7C15ull;
    h ^= static_cast<std::size_t>(k[1]) + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
    h ^= static_cast<std::size_t>(k[2]) + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
    return h;
  }
};

}  // namespace

SanitizeReport sanitize_mesh(Mesh& mesh, const std::string& source) {
  SanitizeReport report;
  if (const std::size_t bad = count_non_finite(mesh.positions); bad > 0) {
    throw InputError(source + ": " + std::to_string(bad) + " of " +
                     std::to_string(mesh.positions.size()) +
                     " vertex positions are NaN or infinite; repair or re-export the model");
  }
  if (mesh.faces.empty()) {
    throw InputError(source + ": the model has no triangles (points, lines or an empty scene)");
  }
  const std::size_t nf = mesh.faces.size();
  if (!mesh.uv_faces.empty() && mesh.uv_faces.size() != nf) {
    throw InputError(source + ": UV index count does not match the face count");
  }
  if (!mesh.normal_faces.empty() && mesh.normal_faces.size() != nf) {
    throw InputError(source + ": normal index count does not match the face count");
  }
  if (!mesh.face_materials.empty() && mesh.face_materials.size() != nf) {
    throw InputError(source + ": material index count does not match the face count");
  }
  if (!mesh.colors.empty() && mesh.colors.size() != mesh.positions.size()) {
    throw InputError(source + ": vertex colour count does not match the vertex count");
  }
  check_indices(mesh.faces, mesh.positions.size(), "vertex", source);
  check_indices(mesh.uv_faces, mesh.uvs.size(), "UV", source);
  check_indices(mesh.normal_faces, mesh.normals.size(), "normal", source);
  const std::size_t n_mat = std::max<std::size_t>(mesh.materials.size(), 1);
  for (std::size_t f = 0; f < mesh.face_materials.size(); ++f) {
    const int m = mesh.face_materials[f];
    if (m < 0 || static_cast<std::size_t>(m) >= n_mat) {
      throw InputError(source + ": face " + std::to_string(f) + " uses material " +
                       std::to_string(m) + ", but the model has " + std::to_string(n_mat));
    }
  }
  // Non-finite UVs and normals are repairable: zero them rather than refuse the model.
  if (const std::size_t bad = count_non_finite(mesh.uvs); bad > 0) {
    for (auto& uv : mesh.uvs) {
      if (!uv.allFinite()) uv.setZero();
    }
    report.warnings.push_back(std::to_string(bad) + " NaN/inf texture coordinates set to 0");
  }
  if (const std::size_t bad = count_non_finite(mesh.normals); bad > 0) {
    mesh.normals.clear();
    mesh.normal_faces.clear();
    report.warnings.push_back(std::to_string(bad) + " NaN/inf normals: normals dropped");
  }

  std::vector<char> keep(nf, 1);
  std::unordered_set<std::array<int, 3>, FaceKeyHash> seen;
  seen.reserve(nf);
  for (std::size_t f = 0; f < nf; ++f) {
    const Eigen::Vector3i& t = mesh.faces[f];
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || face_area(mesh, f) <= 0.0) {
      keep[f] = 0;
      ++report.degenerate_faces_dropped;
      continue;
    }
    std::array<int, 3> key{t[0], t[1], t[2]};
    std::sort(key.begin(), key.end());
    if (!seen.insert(key).second) {
      keep[f] = 0;
      ++report.duplicate_faces_dropped;
    }
  }
  if (report.degenerate_faces_dropped + report.duplicate_faces_dropped > 0) {
    auto compact = [&](auto& values) {
      if (values.empty()) return;
      std::size_t out = 0;
      for (std::size_t f = 0; f < nf; ++f) {
        if (keep[f]) values[out++] = values[f];
      }
      values.resize(out);
    };
    compact(mesh.faces);
    compact(mesh.uv_faces);
    compact(mesh.normal_faces);
    compact(mesh.face_materials);
  }
  if (report.degenerate_faces_dropped > 0) {
    report.warnings.push_back("dropped " + std::to_string(report.degenerate_faces_dropped) +
                              " degenerate faces (repeated vertex or zero area)");
  }
  if (report.duplicate_faces_dropped > 0) {
    report.warnings.push_back("dropped " + std::to_string(report.duplicate_faces_dropped) +
                              " duplicate faces");
  }
  if (mesh.faces.empty()) {
    throw InputError(source + ": every face is degenerate; the model has no usable triangles");
  }
  for (const auto& w : report.warnings) spdlog::warn("{}: {}", source, w);
  return report;
}

}  // namespace e3d
