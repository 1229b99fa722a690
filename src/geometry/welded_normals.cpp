#include "geometry/welded_normals.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.hpp"

namespace e3d {
namespace {

// Corner normals closer than this (cosine, about 0.8°) belong to one smooth group.
constexpr double kSameNormal = 0.9999;

Eigen::Vector3d cross_of(const Mesh& m, const Eigen::Vector3i& t) {
  const Eigen::Vector3d a = m.positions[static_cast<std::size_t>(t[0])].cast<double>();
  const Eigen::Vector3d b = m.positions[static_cast<std::size_t>(t[1])].cast<double>();
  const Eigen::Vector3d c = m.positions[static_cast<std::size_t>(t[2])].cast<double>();
  return (b - a).cross(c - a);
}

void check(const Mesh& m, const Weld& weld, const char* what) {
  if (weld.id.size() != m.positions.size()) {
    throw InputError(std::string(what) + ": the weld has " + std::to_string(weld.id.size()) +
                     " entries for " + std::to_string(m.positions.size()) + " positions");
  }
}

}  // namespace

void recompute_corner_normals(Mesh& m, const Weld& weld, std::span<const std::uint8_t> dirty) {
  check(m, weld, "recompute_corner_normals");
  if (dirty.size() != static_cast<std::size_t>(weld.count)) {
    throw InputError("recompute_corner_normals: " + std::to_string(dirty.size()) + " flags for " +
                     std::to_string(weld.count) + " welded vertices");
  }
  if (!m.has_normals()) return;
  struct CornerRef {
    int welded;
    int face;
    int k;
  };
  std::vector<CornerRef> corners;
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int w = weld.id[static_cast<std::size_t>(m.faces[f][k])];
      if (dirty[static_cast<std::size_t>(w)]) corners.push_back({w, static_cast<int>(f), k});
    }
  }
  // By vertex, then face order: the grouping below is then deterministic.
  std::stable_sort(corners.begin(), corners.end(),
                   [](const CornerRef& a, const CornerRef& b) { return a.welded < b.welded; });
  std::vector<int> uses(m.normals.size(), 0);
  for (const auto& t : m.normal_faces) {
    for (int k = 0; k < 3; ++k) ++uses[static_cast<std::size_t>(t[k])];
  }
  const auto old_normal = [&](const CornerRef& c) {
    return m
        .normals[static_cast<std::size_t>(m.normal_faces[static_cast<std::size_t>(c.face)][c.k])]
        .cast<double>();
  };
  struct Group {
    Eigen::Vector3d old_value;
    Eigen::Vector3d sum;
    std::vector<int> members;  // indices into corners
  };
  struct Write {
    std::vector<int> members;
    Eigen::Vector3f value;
  };
  std::vector<Write> writes;
  std::vector<Group> groups;
  for (std::size_t s = 0; s < corners.size();) {
    std::size_t e = s;
    while (e < corners.size() && corners[e].welded == corners[s].welded) ++e;
    groups.clear();
    for (std::size_t i = s; i < e; ++i) {
      const Eigen::Vector3d n = old_normal(corners[i]);
      Group* g = nullptr;
      for (Group& candidate : groups) {
        if (candidate.old_value.dot(n) > kSameNormal * candidate.old_value.norm() * n.norm()) {
          g = &candidate;
          break;
        }
      }
      if (g == nullptr) g = &groups.emplace_back(Group{n, Eigen::Vector3d::Zero(), {}});
      g->sum += cross_of(m, m.faces[static_cast<std::size_t>(corners[i].face)]);
      g->members.push_back(static_cast<int>(i));
    }
    for (Group& g : groups) {
      const double len = g.sum.norm();
      if (len > 0.0 && std::isfinite(len)) {
        writes.push_back({std::move(g.members), (g.sum / len).cast<float>()});
      }
    }
    s = e;
  }
  // All groups are formed from the old values before any is written.
  std::vector<int> in_group;
  for (const Write& w : writes) {
    in_group.clear();
    for (const int i : w.members) {
      const CornerRef& c = corners[static_cast<std::size_t>(i)];
      in_group.push_back(m.normal_faces[static_cast<std::size_t>(c.face)][c.k]);
    }
    std::sort(in_group.begin(), in_group.end());
    int fresh = -1;
    for (std::size_t a = 0; a < in_group.size();) {
      std::size_t b = a;
      while (b < in_group.size() && in_group[b] == in_group[a]) ++b;
      const int index = in_group[a];
      if (static_cast<int>(b - a) == uses[static_cast<std::size_t>(index)]) {
        m.normals[static_cast<std::size_t>(index)] = w.value;
      } else {
        if (fresh < 0) {
          fresh = static_cast<int>(m.normals.size());
          m.normals.push_back(w.value);
        }
        for (const int i : w.members) {
          const CornerRef& c = corners[static_cast<std::size_t>(i)];
          int& slot = m.normal_faces[static_cast<std::size_t>(c.face)][c.k];
          if (slot == index) slot = fresh;
        }
      }
      a = b;
    }
  }
}

std::vector<Eigen::Vector3f> welded_shading_normals(const Mesh& mesh, const Weld& weld) {
  check(mesh, weld, "welded_shading_normals");
  std::vector<Eigen::Vector3d> per_position;
  if (!mesh.has_normals()) {
    per_position.assign(mesh.positions.size(), Eigen::Vector3d::Zero());
    for (const auto& t : mesh.faces) {
      const Eigen::Vector3d n = cross_of(mesh, t);
      for (int k = 0; k < 3; ++k) per_position[static_cast<std::size_t>(t[k])] += n;
    }
  }
  const auto nw = static_cast<std::size_t>(weld.count);
  std::vector<Eigen::Vector3d> first(nw, Eigen::Vector3d::Zero());
  std::vector<std::uint8_t> kind(nw, 0);  // 0 unseen, 1 smooth so far, 2 crease
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const auto p = static_cast<std::size_t>(mesh.faces[f][k]);
      const Eigen::Vector3d n =
          mesh.has_normals()
              ? mesh.normals[static_cast<std::size_t>(mesh.normal_faces[f][k])].cast<double>()
              : per_position[p];
      const double len = n.norm();
      const auto v = static_cast<std::size_t>(weld.id[p]);
      if (!(len > 0.0) || !std::isfinite(len)) {
        kind[v] = 2;
      } else if (kind[v] == 0) {
        first[v] = n / len;
        kind[v] = 1;
      } else if (kind[v] == 1 && !(first[v].dot(n / len) > kSameNormal)) {
        kind[v] = 2;
      }
    }
  }
  std::vector<Eigen::Vector3f> out(nw, Eigen::Vector3f::Zero());
  for (std::size_t v = 0; v < nw; ++v) {
    if (kind[v] == 1) out[v] = first[v].cast<float>();
  }
  return out;
}

}  // namespace e3d
