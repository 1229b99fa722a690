#pragma once
// Our own UV atlas (DESIGN.md section 7; issue 5): charts grown over the face adjacency by normal
// deviation, each cut to a topological disk, parameterized with LSCM (Lévy et al. 2002), and
// packed into one square atlas with a gutter. No packaged library does this on Debian 12.
//
// Output UVs follow the Mesh convention (core/mesh.hpp: glTF's, v down, (0, 0) the top-left
// corner of texel (0, 0)), all inside [0, 1], per-chart vertices (a vertex on a chart border has
// one UV per chart it belongs to), and no two charts overlap — with `gutter` texels between
// charts at `resolution`.
//
// How (details in texture/atlas_charts.hpp): positions welded when bit-identical; charts grown
// over edges shared by exactly two consistently oriented faces (non-manifold edges are chart
// borders), then regrown twice from their central faces; each chart cut until it is a disk
// (Euler characteristic 1) and kept under 50,000 faces; LSCM per chart in parallel, a chart with
// a flip or L2 stretch above max_chart_stretch split in two and redone; pack_charts
// (texture/pack.hpp) places them. Charts are mirrored once so that, in the v-down atlas, they
// appear as seen from the front of their faces: a face's UV triangle (u, v) has a negative
// signed area (u1 − u0)(v2 − v0) − (u2 − u0)(v1 − v0); AtlasStats::flipped_triangles counts the
// faces with positive area where that fails.

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/mesh.hpp"

namespace e3d {

struct AtlasOptions {
  int resolution = 4096;  // atlas size the gutter and texel density refer to (square)
  int gutter = 4;         // texels between charts (and to the border)
  // Chart growth: a face joins a chart while the angle between its normal and the chart's mean
  // normal is at most this (degrees).
  double max_normal_deviation_deg = 60.0;
  // Parameterizations with a flipped triangle or an L2 stretch above this are split and redone.
  double max_chart_stretch = 2.0;
  // Meshes above this many faces are refused (InputError with the number in the message).
  std::int64_t max_faces = 5'000'000;
  int threads = 0;  // OpenMP threads (0: all)
};

struct AtlasStats {
  int charts = 0;
  double packing_efficiency = 0.0;  // chart area in texels / atlas area, in [0, 1]
  double l2_stretch = 0.0;          // Sander et al. 2001 L2 stretch over the whole mesh (1: none)
  int flipped_triangles = 0;        // in the final UVs (0 expected)
  double seconds_charts = 0.0, seconds_parameterize = 0.0, seconds_pack = 0.0;
};

struct Atlas {
  std::vector<Eigen::Vector2f> uvs;       // in [0, 1]², v down
  std::vector<Eigen::Vector3i> uv_faces;  // one per mesh face, into uvs
  std::vector<int> face_chart;            // chart index of every face
  AtlasStats stats;
};

// Builds an atlas for every face of `mesh` (positions and faces; existing UVs are ignored).
// Zero-area faces get a UV triangle of zero area inside their chart. Throws InputError for a mesh
// without faces, with non-finite positions or out-of-range indices, or with more than max_faces
// faces; for options out of range.
[[nodiscard]] Atlas build_atlas(const Mesh& mesh, const AtlasOptions& options = {});

// A copy of `mesh` with the atlas as its UVs (uvs, uv_faces) — materials untouched.
[[nodiscard]] Mesh with_atlas(const Mesh& mesh, const Atlas& atlas);

}  // namespace e3d
