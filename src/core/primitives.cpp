#include "core/primitives.hpp"

#include <cmath>
#include <map>
#include <utility>

#include "core/error.hpp"

namespace e3d {

Mesh make_icosphere(int subdivisions, float radius) {
  if (subdivisions < 0 || subdivisions > 9) throw InputError("icosphere subdivisions must be 0..9");
  const float t = (1.0f + std::sqrt(5.0f)) / 2.0f;
  Mesh m;
  m.positions = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                 {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  m.faces = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
             {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
             {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (auto& p : m.positions) p.normalize();
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> midpoint;
    auto mid = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      if (auto it = midpoint.find(key); it != midpoint.end()) return it->second;
      const Eigen::Vector3f p =
          (m.positions[static_cast<std::size_t>(a)] + m.positions[static_cast<std::size_t>(b)])
              .normalized();
      m.positions.push_back(p);
      const int id = static_cast<int>(m.positions.size()) - 1;
      midpoint.emplace(key, id);
      return id;
    };
    std::vector<Eigen::Vector3i> faces;
    faces.reserve(m.faces.size() * 4);
    for (const auto& f : m.faces) {
      const int ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
      faces.push_back({f[0], ab, ca});
      faces.push_back({f[1], bc, ab});
      faces.push_back({f[2], ca, bc});
      faces.push_back({ab, bc, ca});
    }
    m.faces = std::move(faces);
  }
  m.normals = m.positions;  // unit vectors before scaling
  m.normal_faces = m.faces;
  for (auto& p : m.positions) p *= radius;
  m.materials.push_back(Material{.name = "default"});
  return m;
}

Mesh make_cube(float size) {
  const float h = 0.5f * size;
  Mesh m;
  // Each side: outward normal n, and two in-plane axes (u, v) with u × v = n.
  const Eigen::Vector3f sides[6][3] = {
      {{1, 0, 0}, {0, 0, -1}, {0, 1, 0}}, {{-1, 0, 0}, {0, 0, 1}, {0, 1, 0}},
      {{0, 1, 0}, {1, 0, 0}, {0, 0, -1}}, {{0, -1, 0}, {1, 0, 0}, {0, 0, 1}},
      {{0, 0, 1}, {1, 0, 0}, {0, 1, 0}},  {{0, 0, -1}, {-1, 0, 0}, {0, 1, 0}}};
  for (const auto& side : sides) {
    const Eigen::Vector3f& n = side[0];
    const Eigen::Vector3f& u = side[1];
    const Eigen::Vector3f& v = side[2];
    const int base = static_cast<int>(m.positions.size());
    const Eigen::Vector3f c = h * n;
    m.positions.push_back(c - h * u + h * v);
    m.positions.push_back(c - h * u - h * v);
    m.positions.push_back(c + h * u - h * v);
    m.positions.push_back(c + h * u + h * v);
    m.uvs.insert(m.uvs.end(), {{0, 0}, {0, 1}, {1, 1}, {1, 0}});
    m.normals.push_back(n);
    const int ni = static_cast<int>(m.normals.size()) - 1;
    m.faces.push_back({base, base + 1, base + 2});
    m.faces.push_back({base, base + 2, base + 3});
    m.uv_faces.push_back({base, base + 1, base + 2});
    m.uv_faces.push_back({base, base + 2, base + 3});
    m.normal_faces.push_back({ni, ni, ni});
    m.normal_faces.push_back({ni, ni, ni});
  }
  m.materials.push_back(Material{.name = "default"});
  return m;
}

Mesh make_quad(float half, int n) {
  if (n < 1) throw InputError("quad subdivisions must be at least 1");
  Mesh m;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      const float u = static_cast<float>(i) / static_cast<float>(n);
      const float v = static_cast<float>(j) / static_cast<float>(n);
      m.positions.push_back({-half + 2 * half * u, half - 2 * half * v, 0.0f});
      m.uvs.push_back({u, v});
    }
  }
  auto id = [n](int i, int j) { return j * (n + 1) + i; };
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      // Counter-clockwise seen from +Z (x right, y up; j grows downward).
      m.faces.push_back({id(i, j), id(i, j + 1), id(i + 1, j + 1)});
      m.faces.push_back({id(i, j), id(i + 1, j + 1), id(i + 1, j)});
    }
  }
  m.uv_faces = m.faces;
  m.normals = {{0, 0, 1}};
  m.normal_faces.assign(m.faces.size(), Eigen::Vector3i(0, 0, 0));
  m.materials.push_back(Material{.name = "default"});
  return m;
}

}  // namespace e3d
