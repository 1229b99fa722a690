#pragma once
// Checks shared by the simplification tests (tests/geometry) and the degradation tests on real
// assets (tests/eval): wedges, UV charts and cracks compared by value, so that meshes with
// different index numbering can be compared.

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <map>
#include <numeric>
#include <set>
#include <utility>
#include <vector>

#include "core/mesh.hpp"

namespace e3d::test {

using Vec3 = std::array<float, 3>;
using Vec2 = std::array<float, 2>;

inline Vec3 key3(const Eigen::Vector3f& p) { return {p.x(), p.y(), p.z()}; }
inline Vec2 key2(const Eigen::Vector2f& p) { return {p.x(), p.y()}; }

// Every (position, uv) value pair the mesh's face corners use: its wedges, by value, so that two
// meshes with different index numbering can be compared.
inline std::set<std::pair<Vec3, Vec2>> wedge_values(const Mesh& m) {
  std::set<std::pair<Vec3, Vec2>> out;
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      out.insert({key3(m.positions[static_cast<std::size_t>(m.faces[f][k])]),
                  key2(m.uvs[static_cast<std::size_t>(m.uv_faces[f][k])])});
    }
  }
  return out;
}

// Edges used by exactly one face once positions are welded by their coordinates: the open
// boundary, plus every crack a seam-breaking collapse would open.
inline std::vector<std::pair<Vec3, Vec3>> welded_boundary(const Mesh& m) {
  std::map<std::pair<Vec3, Vec3>, int> count;
  for (const auto& f : m.faces) {
    for (int k = 0; k < 3; ++k) {
      Vec3 a = key3(m.positions[static_cast<std::size_t>(f[k])]);
      Vec3 b = key3(m.positions[static_cast<std::size_t>(f[(k + 1) % 3])]);
      if (b < a) std::swap(a, b);
      ++count[{a, b}];
    }
  }
  std::vector<std::pair<Vec3, Vec3>> out;
  for (const auto& [e, n] : count) {
    if (n == 1) out.push_back(e);
  }
  return out;
}

// Chart (connected component through shared UV indices) of every UV value of `m`. Fixtures use
// distinct UV values in distinct charts so that outputs can be mapped back by value.
inline std::map<Vec2, int> uv_chart_of_value(const Mesh& m) {
  std::vector<int> parent(m.uvs.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int i) {
    while (parent[static_cast<std::size_t>(i)] != i) {
      i = parent[static_cast<std::size_t>(i)] =
          parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(i)])];
    }
    return i;
  };
  for (const auto& f : m.uv_faces) {
    parent[static_cast<std::size_t>(find(f[1]))] = find(f[0]);
    parent[static_cast<std::size_t>(find(f[2]))] = find(f[0]);
  }
  std::set<int> used;
  for (const auto& f : m.uv_faces) used.insert({f[0], f[1], f[2]});
  std::map<Vec2, int> out;
  for (const int i : used) {
    const auto [it, inserted] = out.emplace(key2(m.uvs[static_cast<std::size_t>(i)]), find(i));
    EXPECT_TRUE(inserted || it->second == find(i)) << "fixture has one UV value in two charts";
  }
  return out;
}

// The chart of each output face; −1 where its corners lie in different input charts (a face
// stretched across a seam) or a UV is not one of the input's.
inline std::vector<int> face_charts(const Mesh& out, const std::map<Vec2, int>& chart_of) {
  std::vector<int> charts;
  for (const auto& f : out.uv_faces) {
    int c = -2;
    for (int k = 0; k < 3; ++k) {
      const auto it = chart_of.find(key2(out.uvs[static_cast<std::size_t>(f[k])]));
      const int ck = it == chart_of.end() ? -1 : it->second;
      c = (c == -2 || c == ck) ? ck : -1;
    }
    charts.push_back(c);
  }
  return charts;
}

// Every UV of `out` is a UV value of `in`, and every (position, UV) pair of a corner of `out` is
// one of `in`'s: no corner takes a texel its position never had.
inline void expect_wedges_of_input(const Mesh& in, const Mesh& out) {
  const auto input_wedges = wedge_values(in);
  std::set<Vec2> input_uvs;
  for (const auto& uv : in.uvs) input_uvs.insert(key2(uv));
  for (const auto& uv : out.uvs) EXPECT_TRUE(input_uvs.count(key2(uv))) << "UV not of the input";
  std::size_t foreign = 0;
  for (const auto& w : wedge_values(out)) foreign += input_wedges.count(w) == 0 ? 1 : 0;
  EXPECT_EQ(foreign, 0u) << "output corners pair a position with a UV it never had";
}

// simplify_mesh's UV refit moves UV values and nothing else: `refit` (refit_uvs on) and `plain`
// (the same call with refit_uvs off) have equal positions, faces, uv_faces (so every UV index keeps
// its chart), normals, colours and materials, and as many UVs. Returns the largest UV change.
inline float expect_only_uv_values_differ(const Mesh& refit, const Mesh& plain) {
  EXPECT_EQ(refit.positions, plain.positions);
  EXPECT_EQ(refit.faces, plain.faces);
  EXPECT_EQ(refit.uv_faces, plain.uv_faces);
  EXPECT_EQ(refit.normals, plain.normals);
  EXPECT_EQ(refit.normal_faces, plain.normal_faces);
  EXPECT_EQ(refit.colors, plain.colors);
  EXPECT_EQ(refit.face_materials, plain.face_materials);
  EXPECT_EQ(refit.materials.size(), plain.materials.size());
  EXPECT_EQ(refit.uvs.size(), plain.uvs.size());
  float change = 0.0f;
  for (std::size_t i = 0; i < std::min(refit.uvs.size(), plain.uvs.size()); ++i) {
    EXPECT_TRUE(refit.uvs[i].allFinite());
    change = std::max(change, (refit.uvs[i] - plain.uvs[i]).cwiseAbs().maxCoeff());
  }
  return change;
}

}  // namespace e3d::test
