#include "texture/mesh_color.hpp"

#include <omp.h>
#include <open3d/core/Tensor.h>
#include <open3d/t/geometry/RaycastingScene.h>

#include <cmath>
#include <cstdint>
#include <string>

#include "core/error.hpp"
#include "render/texture_sample.hpp"

namespace e3d {

struct MeshColorSource::Impl {
  const Mesh& mesh;
  open3d::t::geometry::RaycastingScene scene;
  explicit Impl(const Mesh& m) : mesh(m) {}
};

namespace {

void check_source(const Mesh& m) {
  if (m.faces.empty()) throw InputError("MeshColorSource: the mesh has no faces");
  const auto n = static_cast<int>(m.positions.size());
  for (const Eigen::Vector3f& p : m.positions) {
    if (!p.allFinite()) throw InputError("MeshColorSource: the mesh has a non-finite position");
  }
  for (const Eigen::Vector3i& f : m.faces) {
    if (f.minCoeff() < 0 || f.maxCoeff() >= n) {
      throw InputError("MeshColorSource: a face index is out of range");
    }
  }
  if (m.has_uvs()) {
    if (m.uv_faces.size() != m.faces.size()) {
      throw InputError("MeshColorSource: uv_faces and faces differ in count");
    }
    const auto nt = static_cast<int>(m.uvs.size());
    for (const Eigen::Vector3i& f : m.uv_faces) {
      if (f.minCoeff() < 0 || f.maxCoeff() >= nt) {
        throw InputError("MeshColorSource: a UV index is out of range");
      }
    }
  }
  if (m.has_colors() && m.colors.size() != m.positions.size()) {
    throw InputError("MeshColorSource: colours and positions differ in count");
  }
  if (!m.face_materials.empty() && m.face_materials.size() != m.faces.size()) {
    throw InputError("MeshColorSource: face_materials and faces differ in count");
  }
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    const int mat = m.material_of(f);
    if (mat < 0 || (mat > 0 && static_cast<std::size_t>(mat) >= m.materials.size())) {
      throw InputError("MeshColorSource: face " + std::to_string(f) +
                       " has a material index out of range");
    }
  }
}

}  // namespace

MeshColorSource::MeshColorSource(const Mesh& mesh) : impl_(std::make_unique<Impl>(mesh)) {
  check_source(mesh);
  namespace o3c = open3d::core;
  o3c::Tensor v({static_cast<std::int64_t>(mesh.positions.size()), 3}, o3c::Float32);
  float* vp = v.GetDataPtr<float>();
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    for (int k = 0; k < 3; ++k) vp[3 * i + static_cast<std::size_t>(k)] = mesh.positions[i][k];
  }
  o3c::Tensor t({static_cast<std::int64_t>(mesh.faces.size()), 3}, o3c::UInt32);
  auto* tp = t.GetDataPtr<std::uint32_t>();
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      tp[3 * f + static_cast<std::size_t>(k)] = static_cast<std::uint32_t>(mesh.faces[f][k]);
    }
  }
  impl_->scene.AddTriangles(v, t);
  // The first query commits the scene (not thread-safe); later ones only read it.
  o3c::Tensor q({1, 3}, o3c::Float32);
  q.Fill(0.0f);
  (void)impl_->scene.ComputeClosestPoints(q);
}

MeshColorSource::~MeshColorSource() = default;

void MeshColorSource::colors(std::span<const Eigen::Vector3f> points,
                             std::span<const Eigen::Vector3f> /*normals*/,
                             std::span<Eigen::Vector4f> out) const {
  if (points.empty()) return;
  namespace o3c = open3d::core;
  const Mesh& m = impl_->mesh;
  o3c::Tensor q({static_cast<std::int64_t>(points.size()), 3}, o3c::Float32);
  float* qp = q.GetDataPtr<float>();
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (int k = 0; k < 3; ++k) qp[3 * i + static_cast<std::size_t>(k)] = points[i][k];
  }
  // Inside the baker's parallel blocks, one thread per call: the caller's threads already fill
  // the cores.
  const auto result = impl_->scene.ComputeClosestPoints(q, omp_in_parallel() ? 1 : 0);
  const auto* ids = result.at("primitive_ids").GetDataPtr<std::uint32_t>();
  // Embree's convention (pinned by tests/geometry/uv_refit_test.cpp): point = (1 − b1 − b2)·P0 +
  // b1·P1 + b2·P2.
  const auto* bary = result.at("primitive_uvs").GetDataPtr<float>();
  static const Material kWhite{};
  for (std::size_t i = 0; i < points.size(); ++i) {
    const std::size_t f = ids[i];
    if (f >= m.faces.size()) {
      out[i] = Eigen::Vector4f::Zero();  // no surface at all (cannot happen with faces)
      continue;
    }
    const float b1 = bary[2 * i], b2 = bary[2 * i + 1];
    const float w[3] = {1.0f - b1 - b2, b1, b2};
    const int mat = m.material_of(f);
    const Material& material = static_cast<std::size_t>(mat) < m.materials.size()
                                   ? m.materials[static_cast<std::size_t>(mat)]
                                   : kWhite;
    Eigen::Vector4f c = material.base_color_factor;
    if (material.base_color_texture && m.has_uvs()) {
      const Eigen::Vector3i& uf = m.uv_faces[f];
      Eigen::Vector2f uv = Eigen::Vector2f::Zero();
      for (int k = 0; k < 3; ++k) uv += w[k] * m.uvs[static_cast<std::size_t>(uf[k])];
      c = c.cwiseProduct(
          sample_bilinear(*material.base_color_texture, uv, material.wrap_u, material.wrap_v));
    } else if (m.has_colors()) {
      const Eigen::Vector3i& pf = m.faces[f];
      Eigen::Vector3f rgb = Eigen::Vector3f::Zero();
      for (int k = 0; k < 3; ++k) rgb += w[k] * m.colors[static_cast<std::size_t>(pf[k])];
      c.head<3>() = c.head<3>().cwiseProduct(rgb);
    }
    c.w() = 1.0f;
    out[i] = c;
  }
}

}  // namespace e3d
