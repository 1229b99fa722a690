#include "texture/atlas_charts.hpp"

#include <omp.h>

#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <numbers>
#include <numeric>
#include <queue>
#include <string>
#include <utility>

#include "core/error.hpp"
#include "core/weld.hpp"
#include "texture/atlas_charts_detail.hpp"

namespace e3d::atlas_detail {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}
// Lloyd-style regrowth rounds after the first greedy pass.
constexpr int kLloydRounds = 2;

}  // namespace

void validate_atlas_input(const Mesh& mesh, const AtlasOptions& options) {
  if (options.resolution < 16 || options.resolution > 65536) {
    throw InputError("build_atlas: resolution " + std::to_string(options.resolution) +
                     " is out of range; use 16 to 65536 texels");
  }
  if (options.gutter < 0 || 4 * options.gutter >= options.resolution) {
    throw InputError("build_atlas: gutter " + std::to_string(options.gutter) +
                     " texels is out of range for resolution " +
                     std::to_string(options.resolution) + "; use 0 to resolution / 4");
  }
  if (!(options.max_normal_deviation_deg > 0.0 && options.max_normal_deviation_deg <= 180.0)) {
    throw InputError("build_atlas: max_normal_deviation_deg " +
                     std::to_string(options.max_normal_deviation_deg) +
                     " is out of range; use a value in (0, 180] degrees");
  }
  if (!(options.max_chart_stretch >= 1.0 && std::isfinite(options.max_chart_stretch))) {
    throw InputError("build_atlas: max_chart_stretch " + std::to_string(options.max_chart_stretch) +
                     " is out of range; L2 stretch is at least 1, use a finite value >= 1");
  }
  if (options.max_faces < 1) {
    throw InputError("build_atlas: max_faces " + std::to_string(options.max_faces) +
                     " must be at least 1");
  }
  if (options.threads < 0) {
    throw InputError("build_atlas: threads " + std::to_string(options.threads) +
                     " must be 0 (all) or positive");
  }
  if (mesh.faces.empty()) {
    throw InputError("build_atlas: the mesh has no faces; there is nothing to parameterize");
  }
  if (static_cast<std::int64_t>(mesh.faces.size()) > options.max_faces) {
    throw InputError("build_atlas: the mesh has " + std::to_string(mesh.faces.size()) +
                     " faces, more than max_faces = " + std::to_string(options.max_faces) +
                     "; decimate it first or raise AtlasOptions::max_faces");
  }
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    if (!mesh.positions[i].allFinite()) {
      throw InputError("build_atlas: position " + std::to_string(i) +
                       " is not finite; remove NaN/inf vertices before building an atlas");
    }
  }
  const auto n = static_cast<long long>(mesh.positions.size());
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int v = mesh.faces[f][k];
      if (v < 0 || v >= n) {
        throw InputError("build_atlas: face " + std::to_string(f) + " references vertex " +
                         std::to_string(v) + " but the mesh has " + std::to_string(n) +
                         " positions");
      }
    }
  }
}

ChartedMesh chart_and_parameterize(const Mesh& mesh, const AtlasOptions& options) {
  ChartedMesh result;
  const auto t_charts = Clock::now();
  result.welded = weld_positions(mesh).id;
  const int threads = options.threads > 0 ? options.threads : omp_get_max_threads();
  const FaceGeometry geometry = face_geometry(mesh, result.welded, threads);
  const std::vector<int> nbr = face_adjacency(geometry);
  // A hair of slack so that a 180° limit admits exactly opposite normals despite rounding.
  const double cos_max =
      std::cos(options.max_normal_deviation_deg * std::numbers::pi / 180.0) - 1e-12;
  auto [face_chart, count] = grow_charts(geometry, nbr, {}, cos_max);
  for (int round = 0; round < kLloydRounds; ++round) {
    std::tie(face_chart, count) =
        grow_charts(geometry, nbr, central_faces(geometry, face_chart, count), cos_max);
  }
  if (count == 0) {
    throw InputError(
        "build_atlas: every face of the mesh has zero area; there is no surface "
        "to parameterize");
  }
  std::vector<std::vector<int>> pending(count);
  for (std::size_t f = 0; f < face_chart.size(); ++f) {
    if (face_chart[f] >= 0) {
      pending[face_chart[f]].push_back(static_cast<int>(f));
    } else {
      result.degenerate_faces.push_back(static_cast<int>(f));
    }
  }
  std::vector<int> ids(count);
  std::iota(ids.begin(), ids.end(), 0);
  int next_id = count;
  result.seconds_charts = seconds_since(t_charts);

  const auto t_param = Clock::now();
  std::vector<int> face_slot(mesh.faces.size(), -1);
  const Context ctx{mesh, geometry, nbr, face_chart, face_slot, options.max_chart_stretch};
  while (!pending.empty()) {
    // Largest first, so that the big solves do not end up last on one thread.
    std::vector<int> order(pending.size());
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(),
              [&](int a, int b) { return pending[a].size() > pending[b].size(); });
    std::vector<Outcome> outcomes(pending.size());
    const auto jobs = static_cast<std::int64_t>(order.size());
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
    for (std::int64_t j = 0; j < jobs; ++j) {
      const int i = order[j];
      outcomes[i] = process_chart(ctx, std::move(pending[i]), ids[i]);
    }
    pending.clear();
    ids.clear();
    for (Outcome& out : outcomes) {
      if (out.done) {
        result.charts.push_back(std::move(out.chart));
        continue;
      }
      for (auto& half : out.halves) {
        if (half.empty()) continue;
        for (const int f : half) face_chart[f] = next_id;
        ids.push_back(next_id++);
        pending.push_back(std::move(half));
      }
    }
  }
  result.seconds_parameterize = seconds_since(t_param);
  return result;
}
}  // namespace e3d::atlas_detail
