#include "core/mesh.hpp"

#include <limits>

namespace e3d {

const char* to_string(WrapMode mode) {
  switch (mode) {
    case WrapMode::kRepeat:
      return "repeat";
    case WrapMode::kClamp:
      return "clamp";
    case WrapMode::kMirror:
      return "mirror";
  }
  return "?";
}

Bounds bounding_box(const Mesh& mesh) {
  Bounds b;
  b.min.setConstant(std::numeric_limits<float>::infinity());
  b.max.setConstant(-std::numeric_limits<float>::infinity());
  auto grow = [&](const Eigen::Vector3f& p) {
    b.min = b.min.cwiseMin(p);
    b.max = b.max.cwiseMax(p);
  };
  if (mesh.faces.empty()) {
    for (const auto& p : mesh.positions) grow(p);
  } else {
    for (const auto& f : mesh.faces) {
      for (int k = 0; k < 3; ++k) grow(mesh.positions[static_cast<std::size_t>(f[k])]);
    }
  }
  if (!(b.min.array() <= b.max.array()).all()) return Bounds{};
  return b;
}

Eigen::Vector3f face_normal(const Mesh& mesh, std::size_t f) {
  const Eigen::Vector3i& t = mesh.faces[f];
  const Eigen::Vector3f& a = mesh.positions[static_cast<std::size_t>(t[0])];
  const Eigen::Vector3f& b = mesh.positions[static_cast<std::size_t>(t[1])];
  const Eigen::Vector3f& c = mesh.positions[static_cast<std::size_t>(t[2])];
  const Eigen::Vector3f n = (b - a).cross(c - a);
  const float len = n.norm();
  return len > 0.0f ? Eigen::Vector3f(n / len) : Eigen::Vector3f::Zero();
}

double face_area(const Mesh& mesh, std::size_t f) {
  const Eigen::Vector3i& t = mesh.faces[f];
  const Eigen::Vector3d a = mesh.positions[static_cast<std::size_t>(t[0])].cast<double>();
  const Eigen::Vector3d b = mesh.positions[static_cast<std::size_t>(t[1])].cast<double>();
  const Eigen::Vector3d c = mesh.positions[static_cast<std::size_t>(t[2])].cast<double>();
  return 0.5 * (b - a).cross(c - a).norm();
}

void compute_vertex_normals(Mesh& mesh) {
  std::vector<Eigen::Vector3d> acc(mesh.positions.size(), Eigen::Vector3d::Zero());
  for (const auto& t : mesh.faces) {
    const Eigen::Vector3d a = mesh.positions[static_cast<std::size_t>(t[0])].cast<double>();
    const Eigen::Vector3d b = mesh.positions[static_cast<std::size_t>(t[1])].cast<double>();
    const Eigen::Vector3d c = mesh.positions[static_cast<std::size_t>(t[2])].cast<double>();
    const Eigen::Vector3d n = (b - a).cross(c - a);  // length = 2 × area: area weighting
    for (int k = 0; k < 3; ++k) acc[static_cast<std::size_t>(t[k])] += n;
  }
  mesh.normals.resize(acc.size());
  for (std::size_t i = 0; i < acc.size(); ++i) {
    const double len = acc[i].norm();
    mesh.normals[i] = len > 0.0 ? Eigen::Vector3f((acc[i] / len).cast<float>())
                                : Eigen::Vector3f(0.0f, 0.0f, 1.0f);
  }
  mesh.normal_faces = mesh.faces;
}

}  // namespace e3d
