#include "texture/atlas.hpp"

#include <algorithm>
#include <chrono>
#include <string>

#include "core/error.hpp"
#include "texture/atlas_charts.hpp"
#include "texture/pack.hpp"

namespace e3d {

Atlas build_atlas(const Mesh& mesh, const AtlasOptions& options) {
  atlas_detail::validate_atlas_input(mesh, options);
  const atlas_detail::ChartedMesh charted = atlas_detail::chart_and_parameterize(mesh, options);
  const auto& charts = charted.charts;

  const auto t_pack = std::chrono::steady_clock::now();
  std::vector<PackChart> pack_input(charts.size());
  for (std::size_t c = 0; c < charts.size(); ++c) {
    // LSCM's y is up (the chart as seen from the front); the atlas's v is down, so mirror here
    // for charts that appear upright and unmirrored in the texture image.
    pack_input[c].uv.reserve(charts[c].uv.size());
    for (const Eigen::Vector2d& q : charts[c].uv) pack_input[c].uv.emplace_back(q.x(), -q.y());
    pack_input[c].triangles = charts[c].triangles;
    pack_input[c].surface_area = charts[c].surface_area;
  }
  PackOptions pack_options;
  pack_options.resolution = options.resolution;
  pack_options.gutter = options.gutter;
  pack_options.threads = options.threads;
  const PackResult packed = pack_charts(pack_input, pack_options);
  if (packed.uv.size() != charts.size()) {
    throw SolverError("build_atlas: pack_charts returned " + std::to_string(packed.uv.size()) +
                      " charts for " + std::to_string(charts.size()));
  }

  Atlas atlas;
  const std::size_t nf = mesh.faces.size();
  atlas.face_chart.assign(nf, -1);
  atlas.uv_faces.assign(nf, Eigen::Vector3i::Zero());
  std::vector<int> offset(charts.size());
  for (std::size_t c = 0; c < charts.size(); ++c) {
    if (packed.uv[c].size() != charts[c].uv.size()) {
      throw SolverError("build_atlas: pack_charts changed the vertex count of chart " +
                        std::to_string(c));
    }
    offset[c] = static_cast<int>(atlas.uvs.size());
    for (const Eigen::Vector2f& q : packed.uv[c]) {
      atlas.uvs.emplace_back(std::clamp(q.x(), 0.0f, 1.0f), std::clamp(q.y(), 0.0f, 1.0f));
    }
    for (std::size_t i = 0; i < charts[c].faces.size(); ++i) {
      const int f = charts[c].faces[i];
      atlas.face_chart[f] = static_cast<int>(c);
      atlas.uv_faces[f] = charts[c].triangles[i].array() + offset[c];
    }
  }

  // Zero-area faces collapse onto one UV vertex of a chart that holds one of their corners (any
  // chart where none does), so their UV triangle has zero area and lies inside that chart.
  if (!charted.degenerate_faces.empty()) {
    const int welded_count = *std::max_element(charted.welded.begin(), charted.welded.end()) + 1;
    std::vector<int> owner_uv(welded_count, -1), owner_chart(welded_count, -1);
    for (std::size_t c = 0; c < charts.size(); ++c) {
      for (std::size_t v = 0; v < charts[c].vertex_position.size(); ++v) {
        const int w = charted.welded[charts[c].vertex_position[v]];
        if (owner_uv[w] < 0) {
          owner_uv[w] = offset[c] + static_cast<int>(v);
          owner_chart[w] = static_cast<int>(c);
        }
      }
    }
    for (const int f : charted.degenerate_faces) {
      int uv = 0, chart = 0;
      for (int k = 0; k < 3; ++k) {
        const int w = charted.welded[mesh.faces[f][k]];
        if (owner_uv[w] >= 0) {
          uv = owner_uv[w];
          chart = owner_chart[w];
          break;
        }
      }
      atlas.uv_faces[f] = Eigen::Vector3i::Constant(uv);
      atlas.face_chart[f] = chart;
    }
  }
  atlas.stats.seconds_pack =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_pack).count();

  atlas.stats.charts = static_cast<int>(charts.size());
  atlas.stats.packing_efficiency = packed.packing_efficiency;
  atlas.stats.seconds_charts = charted.seconds_charts;
  atlas.stats.seconds_parameterize = charted.seconds_parameterize;
  atlas_detail::StretchSum stretch;
  for (const auto& chart : charts) {
    for (const int f : chart.faces) {
      const Eigen::Vector3i& face = mesh.faces[f];
      const Eigen::Vector3i& t = atlas.uv_faces[f];
      const Eigen::Vector2d q0 = atlas.uvs[t[0]].cast<double>();
      const Eigen::Vector2d q1 = atlas.uvs[t[1]].cast<double>();
      const Eigen::Vector2d q2 = atlas.uvs[t[2]].cast<double>();
      // v is down: a face that keeps its front-side orientation has a negative cross product.
      const Eigen::Vector2d a = q1 - q0, b = q2 - q0;
      if (!(a.x() * b.y() - a.y() * b.x() < 0.0)) ++atlas.stats.flipped_triangles;
      stretch.add(mesh.positions[face[0]].cast<double>(), mesh.positions[face[1]].cast<double>(),
                  mesh.positions[face[2]].cast<double>(), q0, q1, q2);
    }
  }
  atlas.stats.l2_stretch = stretch.value();
  return atlas;
}

Mesh with_atlas(const Mesh& mesh, const Atlas& atlas) {
  if (atlas.uv_faces.size() != mesh.faces.size()) {
    throw InputError("with_atlas: the atlas has " + std::to_string(atlas.uv_faces.size()) +
                     " UV faces but the mesh has " + std::to_string(mesh.faces.size()) +
                     " faces; build the atlas from this mesh");
  }
  const auto n = static_cast<long long>(atlas.uvs.size());
  for (std::size_t f = 0; f < atlas.uv_faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      if (atlas.uv_faces[f][k] < 0 || atlas.uv_faces[f][k] >= n) {
        throw InputError("with_atlas: UV face " + std::to_string(f) + " references UV " +
                         std::to_string(atlas.uv_faces[f][k]) + " but the atlas has " +
                         std::to_string(n));
      }
    }
  }
  Mesh out = mesh;
  out.uvs = atlas.uvs;
  out.uv_faces = atlas.uv_faces;
  return out;
}

}  // namespace e3d
