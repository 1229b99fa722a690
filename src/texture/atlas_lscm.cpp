// Cutting charts into disks and parameterizing them by LSCM (steps 5–6 of
// texture/atlas_charts.hpp), with the checks that send a chart back to be split.

#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <numeric>
#include <queue>
#include <utility>

#include "core/union_find.hpp"
#include "texture/atlas_charts_detail.hpp"

namespace e3d::atlas_detail {
namespace {

Eigen::Vector3d to_double(const Eigen::Vector3f& p) { return p.cast<double>(); }

// A chart's own mesh: its corners glued across its interior edges (step 5 of atlas_charts.hpp).
struct LocalChart {
  std::vector<int> faces;
  std::vector<Eigen::Vector3i> triangles;
  std::vector<int> vertex_position;
  std::vector<int> local_nbr;  // 3 per face: local face across that edge, or −1
  int euler = 0;
  bool connected = false;
};

LocalChart build_local_chart(const Context& ctx, std::vector<int> faces, int id) {
  LocalChart lc;
  lc.faces = std::move(faces);
  const int nf = static_cast<int>(lc.faces.size());
  for (int i = 0; i < nf; ++i) ctx.face_slot[lc.faces[i]] = i;
  UnionFind corners(static_cast<std::size_t>(3 * nf));  // glued corners: one set per vertex
  lc.local_nbr.assign(3 * nf, -1);
  int boundary = 0;
  for (int i = 0; i < nf; ++i) {
    const int f = lc.faces[i];
    for (int k = 0; k < 3; ++k) {
      const int h = ctx.nbr[3 * f + k];
      if (h < 0 || ctx.face_chart[h / 3] != id) {
        ++boundary;
        continue;
      }
      const int j = ctx.face_slot[h / 3], l = h % 3;
      lc.local_nbr[3 * i + k] = j;
      // Edge k of f runs a → b; edge l of the neighbour runs b → a.
      const int a_here = 3 * i + k, b_here = 3 * i + (k + 1) % 3;
      const int b_there = 3 * j + l, a_there = 3 * j + (l + 1) % 3;
      corners.unite(a_here, a_there);
      corners.unite(b_here, b_there);
    }
  }
  std::vector<int> vertex_of_root(3 * nf, -1);
  lc.triangles.resize(nf);
  for (int i = 0; i < nf; ++i) {
    for (int k = 0; k < 3; ++k) {
      const int root = corners.find(3 * i + k);
      if (vertex_of_root[root] < 0) {
        vertex_of_root[root] = static_cast<int>(lc.vertex_position.size());
        lc.vertex_position.push_back(ctx.mesh.faces[lc.faces[i]][k]);
      }
      lc.triangles[i][k] = vertex_of_root[root];
    }
  }
  const int vertices = static_cast<int>(lc.vertex_position.size());
  const int edges = (3 * nf - boundary) / 2 + boundary;
  lc.euler = vertices - edges + nf;

  std::vector<char> seen(nf, 0);
  std::vector<int> stack{0};
  seen[0] = 1;
  int reached = 1;
  while (!stack.empty()) {
    const int i = stack.back();
    stack.pop_back();
    for (int k = 0; k < 3; ++k) {
      const int j = lc.local_nbr[3 * i + k];
      if (j >= 0 && !seen[j]) {
        seen[j] = 1;
        ++reached;
        stack.push_back(j);
      }
    }
  }
  lc.connected = reached == nf;
  return lc;
}

// Splits a chart in two: regions grown at once from its two extreme faces along the world axis
// of its largest extent, each ordered by the distance along that axis to its seed, so the cut is
// near the plane halfway between them (straight cuts leave halves that pack like rectangles;
// cutting between the two most distant faces would cut a square along its diagonal). Both halves
// are connected when the chart is; a disconnected chart is split into the component of its first
// face and the rest.
std::array<std::vector<int>, 2> split_chart(const Context& ctx, const LocalChart& lc) {
  const int nf = static_cast<int>(lc.faces.size());
  const auto& centroid = ctx.geometry.centroid;
  std::vector<int> label(nf, -1);
  using Entry = std::pair<double, std::pair<int, int>>;  // cost, (face, part)
  std::priority_queue<Entry, std::vector<Entry>, std::greater<>> queue;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
  for (const int f : lc.faces) {
    lo = lo.cwiseMin(centroid[f]);
    hi = hi.cwiseMax(centroid[f]);
  }
  int axis = 0;
  (hi - lo).maxCoeff(&axis);
  const auto along = [&](int i) { return centroid[lc.faces[i]][axis]; };
  std::array<int, 2> seed{0, -1};
  if (lc.connected && nf > 1) {
    seed = {0, 1};
    for (int i = 0; i < nf; ++i) {
      if (along(i) < along(seed[0])) seed[0] = i;
      if (along(i) > along(seed[1])) seed[1] = i;
    }
    if (seed[0] == seed[1]) seed[1] = seed[0] == 0 ? 1 : 0;
  }
  for (int part = 0; part < 2; ++part) {
    if (seed[part] >= 0) queue.push({0.0, {seed[part], part}});
  }
  while (!queue.empty()) {
    const auto [cost, item] = queue.top();
    queue.pop();
    const auto [i, part] = item;
    if (label[i] >= 0) continue;
    label[i] = part;
    for (int k = 0; k < 3; ++k) {
      const int j = lc.local_nbr[3 * i + k];
      if (j < 0 || label[j] >= 0) continue;
      queue.push({std::abs(along(j) - along(seed[part])), {j, part}});
    }
  }
  std::array<std::vector<int>, 2> halves;
  for (int i = 0; i < nf; ++i) halves[label[i] == 0 ? 0 : 1].push_back(lc.faces[i]);
  return halves;
}

// LSCM energy of one triangle (Lévy, Petitjean, Ray, Maillot 2002, "Least squares conformal
// maps", section 3.2, equations 4–6): with the triangle in an orthonormal frame of its plane,
// counter-clockwise, vertex positions z_k = x_k + i y_k and W_k = z_{k+2} − z_{k+1}, the
// conformality residual of the piecewise-linear map to U_k = u_k + i v_k is Σ_k W_k U_k, and
// E_T = |Σ_k W_k U_k|² / d_T with d_T twice the area. Returns the 6×6 matrix of E_T as a quadratic
// form over (u_0, v_0, u_1, v_1, u_2, v_2), i.e. R^T R / d_T with R the real and imaginary rows.
Eigen::Matrix<double, 6, 6> lscm_energy_block(const std::array<Eigen::Vector2d, 3>& z,
                                              double twice_area) {
  Eigen::Matrix<double, 2, 6> rows;
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector2d w = z[(k + 2) % 3] - z[(k + 1) % 3];
    // (a + ib)(u + iv) = (au − bv) + i(bu + av).
    rows(0, 2 * k) = w.x();
    rows(0, 2 * k + 1) = -w.y();
    rows(1, 2 * k) = w.y();
    rows(1, 2 * k + 1) = w.x();
  }
  return rows.transpose() * rows / twice_area;
}

// The triangle's corners in an orthonormal frame of its plane: z_0 at the origin, z_1 on +x, z_2
// with y > 0 (counter-clockwise seen from the front).
std::array<Eigen::Vector2d, 3> planar_frame(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                                            const Eigen::Vector3d& p2) {
  const Eigen::Vector3d e1 = (p1 - p0).normalized();
  const Eigen::Vector3d e2 = (p1 - p0).cross(p2 - p0).normalized().cross(e1);
  const Eigen::Vector3d d = p2 - p0;
  return {Eigen::Vector2d::Zero(), Eigen::Vector2d((p1 - p0).norm(), 0.0),
          Eigen::Vector2d(d.dot(e1), d.dot(e2))};
}

std::array<Eigen::Vector3d, 3> corners(const Context& ctx, int face) {
  const Eigen::Vector3i& f = ctx.mesh.faces[face];
  return {to_double(ctx.mesh.positions[f[0]]), to_double(ctx.mesh.positions[f[1]]),
          to_double(ctx.mesh.positions[f[2]])};
}

// Solves LSCM for the chart; false when the solver fails or the result is not finite.
bool solve_lscm(const Context& ctx, const LocalChart& lc, std::vector<Eigen::Vector2d>& uv) {
  const int n = static_cast<int>(lc.vertex_position.size());
  const auto position = [&](int v) { return to_double(ctx.mesh.positions[lc.vertex_position[v]]); };
  uv.assign(n, Eigen::Vector2d::Zero());
  if (lc.faces.size() == 1) {
    const auto p = corners(ctx, lc.faces[0]);
    const auto z = planar_frame(p[0], p[1], p[2]);
    for (int k = 0; k < 3; ++k) uv[lc.triangles[0][k]] = z[k];
    return true;
  }
  // Two pins far apart: the vertex farthest from vertex 0, and the one farthest from that.
  const auto farthest = [&](int from) {
    int best = from;
    double best_d = -1.0;
    const Eigen::Vector3d p = position(from);
    for (int v = 0; v < n; ++v) {
      const double d = (position(v) - p).squaredNorm();
      if (d > best_d) {
        best = v;
        best_d = d;
      }
    }
    return best;
  };
  const int pin_a = farthest(0);
  const int pin_b = farthest(pin_a);
  if (pin_a == pin_b) return false;
  uv[pin_a] = Eigen::Vector2d::Zero();
  uv[pin_b] = Eigen::Vector2d((position(pin_b) - position(pin_a)).norm(), 0.0);

  std::vector<int> column(n, -1);
  int free = 0;
  for (int v = 0; v < n; ++v) {
    if (v != pin_a && v != pin_b) column[v] = free++;
  }
  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(lc.faces.size() * 36);
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(2 * free);
  for (std::size_t i = 0; i < lc.faces.size(); ++i) {
    const auto p = corners(ctx, lc.faces[i]);
    const auto block =
        lscm_energy_block(planar_frame(p[0], p[1], p[2]), 2.0 * ctx.geometry.area[lc.faces[i]]);
    for (int a = 0; a < 3; ++a) {
      const int va = lc.triangles[i][a];
      if (column[va] < 0) continue;
      for (int b = 0; b < 3; ++b) {
        const int vb = lc.triangles[i][b];
        for (int ca = 0; ca < 2; ++ca) {
          for (int cb = 0; cb < 2; ++cb) {
            const double value = block(2 * a + ca, 2 * b + cb);
            if (column[vb] >= 0) {
              triplets.emplace_back(2 * column[va] + ca, 2 * column[vb] + cb, value);
            } else {
              rhs[2 * column[va] + ca] -= value * uv[vb][cb];
            }
          }
        }
      }
    }
  }
  Eigen::SparseMatrix<double> normal(2 * free, 2 * free);
  normal.setFromTriplets(triplets.begin(), triplets.end());
  triplets = {};
  const Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(normal);
  if (solver.info() != Eigen::Success) return false;
  const Eigen::VectorXd x = solver.solve(rhs);
  if (solver.info() != Eigen::Success || !x.allFinite()) return false;
  for (int v = 0; v < n; ++v) {
    if (column[v] >= 0) uv[v] = Eigen::Vector2d(x[2 * column[v]], x[2 * column[v] + 1]);
  }
  return true;
}

double signed_area(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c) {
  const Eigen::Vector2d u = b - a, v = c - a;
  return 0.5 * (u.x() * v.y() - u.y() * v.x());
}

// Does the chart's boundary cross itself in the parameterization? For a flip-free map of a disk
// this is exactly the case where the chart folds over itself (a locally injective map whose
// boundary is a simple curve is injective), which flip and stretch tests cannot see: LSCM can
// spiral a long chart onto itself, and coplanar geometry that overlaps in 3D overlaps in any
// isometric map. Segments are bucketed in a uniform grid (about one segment per cell) and only
// segments sharing a cell are tested; segments that share a vertex never count.
bool boundary_self_intersects(const LocalChart& lc, const std::vector<Eigen::Vector2d>& uv) {
  std::vector<std::array<int, 2>> segments;
  for (std::size_t i = 0; i < lc.faces.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      if (lc.local_nbr[3 * i + k] < 0) {
        segments.push_back({lc.triangles[i][k], lc.triangles[i][(k + 1) % 3]});
      }
    }
  }
  if (segments.size() < 4) return false;
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(INFINITY), hi = -lo;
  for (const auto& s : segments) {
    for (const int v : s) {
      lo = lo.cwiseMin(uv[v]);
      hi = hi.cwiseMax(uv[v]);
    }
  }
  const double extent = (hi - lo).maxCoeff();
  if (!(extent > 0.0)) return false;
  const int grid =
      std::clamp(static_cast<int>(std::sqrt(static_cast<double>(segments.size()))), 1, 1024);
  const double cell = extent / grid * (1.0 + 1e-9);
  const int gx = std::max(1, static_cast<int>((hi.x() - lo.x()) / cell) + 1);
  const int gy = std::max(1, static_cast<int>((hi.y() - lo.y()) / cell) + 1);
  std::vector<std::vector<int>> buckets(static_cast<std::size_t>(gx) * gy);
  const auto cell_of = [&](double x, double origin, int cells) {
    return std::clamp(static_cast<int>((x - origin) / cell), 0, cells - 1);
  };
  for (std::size_t s = 0; s < segments.size(); ++s) {
    const Eigen::Vector2d& a = uv[segments[s][0]];
    const Eigen::Vector2d& b = uv[segments[s][1]];
    const int x0 = cell_of(std::min(a.x(), b.x()), lo.x(), gx);
    const int x1 = cell_of(std::max(a.x(), b.x()), lo.x(), gx);
    const int y0 = cell_of(std::min(a.y(), b.y()), lo.y(), gy);
    const int y1 = cell_of(std::max(a.y(), b.y()), lo.y(), gy);
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) buckets[static_cast<std::size_t>(y) * gx + x].push_back(s);
    }
  }
  const auto orient = [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                          const Eigen::Vector2d& c) {
    const double d = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
    return (d > 0.0) - (d < 0.0);
  };
  for (const auto& bucket : buckets) {
    for (std::size_t i = 0; i < bucket.size(); ++i) {
      const auto& s = segments[bucket[i]];
      for (std::size_t j = i + 1; j < bucket.size(); ++j) {
        const auto& t = segments[bucket[j]];
        if (s[0] == t[0] || s[0] == t[1] || s[1] == t[0] || s[1] == t[1]) continue;
        const Eigen::Vector2d &a = uv[s[0]], &b = uv[s[1]], &c = uv[t[0]], &d = uv[t[1]];
        // Proper crossings only: a boundary that merely touches itself covers no area twice.
        if (orient(a, b, c) * orient(a, b, d) < 0 && orient(c, d, a) * orient(c, d, b) < 0) {
          return true;
        }
      }
    }
  }
  return false;
}

}  // namespace

Outcome process_chart(const Context& ctx, std::vector<int> faces, int id) {
  Outcome out;
  LocalChart lc = build_local_chart(ctx, std::move(faces), id);
  if (!lc.connected || lc.euler != 1 || lc.faces.size() > kMaxChartFaces) {
    out.halves = split_chart(ctx, lc);
    return out;
  }
  std::vector<Eigen::Vector2d> uv;
  const bool solved = solve_lscm(ctx, lc, uv);
  bool flipped = false;
  StretchSum stretch;
  double area = 0.0;
  if (solved) {
    for (std::size_t i = 0; i < lc.faces.size(); ++i) {
      const auto p = corners(ctx, lc.faces[i]);
      const Eigen::Vector3i& t = lc.triangles[i];
      flipped = flipped || !(signed_area(uv[t[0]], uv[t[1]], uv[t[2]]) > 0.0);
      stretch.add(p[0], p[1], p[2], uv[t[0]], uv[t[1]], uv[t[2]]);
      area += ctx.geometry.area[lc.faces[i]];
    }
  }
  const double l2 = solved ? stretch.value() : INFINITY;
  if (lc.faces.size() > 1 &&
      (!solved || flipped || !(l2 <= ctx.max_stretch) || boundary_self_intersects(lc, uv))) {
    out.halves = split_chart(ctx, lc);
    return out;
  }
  out.done = true;
  out.chart.faces = std::move(lc.faces);
  out.chart.triangles = std::move(lc.triangles);
  out.chart.uv = std::move(uv);
  out.chart.vertex_position = std::move(lc.vertex_position);
  out.chart.surface_area = area;
  out.chart.l2_stretch = l2;
  return out;
}

void StretchSum::add(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                     const Eigen::Vector3d& p2, const Eigen::Vector2d& q0,
                     const Eigen::Vector2d& q1, const Eigen::Vector2d& q2) {
  const double a3 = 0.5 * (p1 - p0).cross(p2 - p0).norm();
  if (!(a3 > 0.0)) return;
  // Sander et al. 2001, section 3: S_s and S_t from the signed parametric area A.
  const double a2 =
      0.5 * ((q1.x() - q0.x()) * (q2.y() - q0.y()) - (q2.x() - q0.x()) * (q1.y() - q0.y()));
  area_3d += a3;
  area_2d += std::abs(a2);
  if (a2 == 0.0) {
    weighted = INFINITY;
    return;
  }
  const Eigen::Vector3d ss =
      (p0 * (q1.y() - q2.y()) + p1 * (q2.y() - q0.y()) + p2 * (q0.y() - q1.y())) / (2.0 * a2);
  const Eigen::Vector3d st =
      (p0 * (q2.x() - q1.x()) + p1 * (q0.x() - q2.x()) + p2 * (q1.x() - q0.x())) / (2.0 * a2);
  weighted += a3 * 0.5 * (ss.squaredNorm() + st.squaredNorm());
}

double StretchSum::value() const {
  if (!(area_3d > 0.0)) return 1.0;
  return std::sqrt(weighted / area_3d) * std::sqrt(area_2d / area_3d);
}
}  // namespace e3d::atlas_detail
