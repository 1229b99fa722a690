// Chart segmentation of the UV atlas (steps 3–4 of texture/atlas_charts.hpp): per-face
// geometry, face adjacency across manifold edges, greedy and Lloyd-style chart growth.

#include <algorithm>
#include <cstdint>
#include <queue>
#include <utility>

#include "texture/atlas_charts_detail.hpp"

namespace e3d::atlas_detail {
namespace {

// How much the normal deviation (1 − cos) inflates the growth cost over the plain distance to the
// seed: higher favours planar charts over round ones.
constexpr double kNormalCostWeight = 4.0;

Eigen::Vector3d to_double(const Eigen::Vector3f& p) { return p.cast<double>(); }

}  // namespace

FaceGeometry face_geometry(const Mesh& mesh, const std::vector<int>& welded, int threads) {
  const auto n = static_cast<std::int64_t>(mesh.faces.size());
  FaceGeometry g;
  g.welded_faces.resize(n);
  g.normal.resize(n);
  g.centroid.resize(n);
  g.area.resize(n);
  g.degenerate.resize(n);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (std::int64_t f = 0; f < n; ++f) {
    const Eigen::Vector3i& face = mesh.faces[f];
    const Eigen::Vector3i w(welded[face[0]], welded[face[1]], welded[face[2]]);
    g.welded_faces[f] = w;
    const Eigen::Vector3d p0 = to_double(mesh.positions[face[0]]);
    const Eigen::Vector3d p1 = to_double(mesh.positions[face[1]]);
    const Eigen::Vector3d p2 = to_double(mesh.positions[face[2]]);
    const Eigen::Vector3d cross = (p1 - p0).cross(p2 - p0);
    const double area = 0.5 * cross.norm();
    const double longest =
        std::max({(p1 - p0).squaredNorm(), (p2 - p1).squaredNorm(), (p0 - p2).squaredNorm()});
    const bool degenerate =
        w[0] == w[1] || w[1] == w[2] || w[2] == w[0] || !(area > kDegenerateAreaRatio * longest);
    g.degenerate[f] = degenerate ? 1 : 0;
    g.area[f] = degenerate ? 0.0 : area;
    g.normal[f] = degenerate ? Eigen::Vector3d::Zero() : Eigen::Vector3d(cross / (2.0 * area));
    g.centroid[f] = (p0 + p1 + p2) / 3.0;
  }
  return g;
}

// nbr[3f + k]: the half-edge 3g + l on the other side of edge k of face f (from corner k to
// k + 1), or −1 where the edge is a border, non-manifold (not exactly two faces) or joins two
// faces of opposite orientation. Degenerate faces have no neighbours and are nobody's.
std::vector<int> face_adjacency(const FaceGeometry& g) {
  struct HalfEdge {
    std::uint64_t key;
    int half_edge;
  };
  const std::size_t n = g.welded_faces.size();
  std::vector<HalfEdge> half_edges;
  half_edges.reserve(3 * n);
  for (std::size_t f = 0; f < n; ++f) {
    if (g.degenerate[f]) continue;
    for (int k = 0; k < 3; ++k) {
      const auto a = static_cast<std::uint32_t>(g.welded_faces[f][k]);
      const auto b = static_cast<std::uint32_t>(g.welded_faces[f][(k + 1) % 3]);
      const std::uint64_t key = (static_cast<std::uint64_t>(std::min(a, b)) << 32) | std::max(a, b);
      half_edges.push_back({key, static_cast<int>(3 * f + k)});
    }
  }
  std::sort(half_edges.begin(), half_edges.end(), [](const HalfEdge& x, const HalfEdge& y) {
    return x.key != y.key ? x.key < y.key : x.half_edge < y.half_edge;
  });
  std::vector<int> nbr(3 * n, -1);
  for (std::size_t i = 0; i < half_edges.size();) {
    std::size_t j = i + 1;
    while (j < half_edges.size() && half_edges[j].key == half_edges[i].key) ++j;
    if (j - i == 2) {
      const int h0 = half_edges[i].half_edge, h1 = half_edges[i + 1].half_edge;
      const int f0 = h0 / 3, k0 = h0 % 3, f1 = h1 / 3, k1 = h1 % 3;
      // Opposite directions: the start of one half-edge is the end of the other.
      if (g.welded_faces[f0][k0] == g.welded_faces[f1][(k1 + 1) % 3]) {
        nbr[h0] = h1;
        nbr[h1] = h0;
      }
    }
    i = j;
  }
  return nbr;
}

// Greedy chart growth over the face adjacency (step 4 of atlas_charts.hpp). All seeds grow at
// once from one priority queue; non-degenerate faces no seed reached start new charts, one at a
// time in face order. Returns the chart of every face (−1 for degenerate ones) and the count.
std::pair<std::vector<int>, int> grow_charts(const FaceGeometry& g, const std::vector<int>& nbr,
                                             const std::vector<int>& seeds, double cos_max) {
  const std::size_t n = g.area.size();
  std::vector<int> chart(n, -1);
  struct ChartState {
    Eigen::Vector3d normal_sum;
    Eigen::Vector3d seed_centroid;
  };
  std::vector<ChartState> state;
  struct Entry {
    double cost;
    int face;
    int chart;
    bool operator<(const Entry& other) const { return cost > other.cost; }  // min-heap
  };
  std::priority_queue<Entry> queue;

  const auto push_neighbours = [&](int f, int c) {
    const Eigen::Vector3d mean = state[c].normal_sum.normalized();
    for (int k = 0; k < 3; ++k) {
      const int h = nbr[3 * f + k];
      if (h < 0) continue;
      const int next = h / 3;
      if (chart[next] >= 0) continue;
      const double cosine = g.normal[next].dot(mean);
      if (cosine < cos_max) continue;
      const double cost = (g.centroid[next] - state[c].seed_centroid).norm() *
                          (1.0 + kNormalCostWeight * (1.0 - cosine));
      queue.push({cost, next, c});
    }
  };
  const auto add = [&](int f, int c) {
    chart[f] = c;
    state[c].normal_sum += g.area[f] * g.normal[f];
    push_neighbours(f, c);
  };
  const auto drain = [&]() {
    while (!queue.empty()) {
      const Entry e = queue.top();
      queue.pop();
      if (chart[e.face] >= 0) continue;
      // The mean normal moved since the face was queued: test it again.
      if (g.normal[e.face].dot(state[e.chart].normal_sum.normalized()) < cos_max) continue;
      add(e.face, e.chart);
    }
  };
  const auto start = [&](int f) {
    const int c = static_cast<int>(state.size());
    state.push_back({Eigen::Vector3d::Zero(), g.centroid[f]});
    add(f, c);
  };
  for (const int s : seeds) {
    if (chart[s] < 0 && !g.degenerate[s]) start(s);
  }
  drain();
  for (std::size_t f = 0; f < n; ++f) {
    if (chart[f] >= 0 || g.degenerate[f]) continue;
    start(static_cast<int>(f));
    drain();
  }
  return {std::move(chart), static_cast<int>(state.size())};
}

// Per chart, the face nearest to the chart's area-weighted centroid: the next round's seeds.
std::vector<int> central_faces(const FaceGeometry& g, const std::vector<int>& chart, int count) {
  std::vector<Eigen::Vector3d> sum(count, Eigen::Vector3d::Zero());
  std::vector<double> weight(count, 0.0);
  for (std::size_t f = 0; f < chart.size(); ++f) {
    if (chart[f] < 0) continue;
    sum[chart[f]] += g.area[f] * g.centroid[f];
    weight[chart[f]] += g.area[f];
  }
  std::vector<int> best(count, -1);
  std::vector<double> best_distance(count, 0.0);
  for (std::size_t f = 0; f < chart.size(); ++f) {
    const int c = chart[f];
    if (c < 0) continue;
    const double d = (g.centroid[f] - sum[c] / weight[c]).squaredNorm();
    if (best[c] < 0 || d < best_distance[c]) {
      best[c] = static_cast<int>(f);
      best_distance[c] = d;
    }
  }
  return best;
}

}  // namespace e3d::atlas_detail
