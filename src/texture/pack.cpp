#include "texture/pack.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

#include "core/error.hpp"

namespace e3d {
namespace {

using Eigen::Vector2d;

// Empty column of a chart outline (a chart made of pieces can leave one).
constexpr int kNoRow = std::numeric_limits<int>::max() / 4;
// Pockets kept at most (the roomiest), so that scanning them stays cheap.
constexpr std::size_t kMaxPockets = 1024;
// Pockets tried per chart before it goes onto the skyline: up to 32, fewer for very many charts
// (whose pockets are small and mostly useless), so that a pass makes at most ~400k tries.
int pocket_tries(std::size_t charts) {
  return static_cast<int>(
      std::clamp<std::size_t>(400000 / std::max<std::size_t>(charts, 1), 2, 32));
}

double cross(const Vector2d& a, const Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

// Convex hull, counter-clockwise, without collinear points (Andrew's monotone chain).
std::vector<Vector2d> convex_hull(std::vector<Vector2d> p) {
  std::sort(p.begin(), p.end(), [](const Vector2d& a, const Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  p.erase(std::unique(p.begin(), p.end()), p.end());
  if (p.size() < 3) return p;
  std::vector<Vector2d> h(2 * p.size());
  std::size_t k = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && cross(h[k - 1] - h[k - 2], p[i] - h[k - 2]) <= 0) --k;
    h[k++] = p[i];
  }
  for (std::size_t i = p.size() - 1, t = k + 1; i-- > 0;) {
    while (k >= t && cross(h[k - 1] - h[k - 2], p[i] - h[k - 2]) <= 0) --k;
    h[k++] = p[i];
  }
  h.resize(k - 1);
  return h;
}

// Rotating calipers (Toussaint 1983) over a counter-clockwise convex polygon: for each edge, the
// extents along the edge and along its inward normal, with three antipodal pointers that only
// move forward, so the whole sweep is linear in the hull size.
OrientedRect calipers(const std::vector<Vector2d>& h) {
  const std::size_t m = h.size();
  OrientedRect best;
  double best_area = std::numeric_limits<double>::infinity();
  std::size_t right = 0, top = 0, left = 0;
  for (std::size_t i = 0; i < m; ++i) {
    const Vector2d e = (h[(i + 1) % m] - h[i]).normalized();
    const Vector2d n(-e.y(), e.x());
    auto along = [&](std::size_t j) { return e.dot(h[j % m] - h[i]); };
    auto up = [&](std::size_t j) { return n.dot(h[j % m] - h[i]); };
    if (i == 0) {
      for (std::size_t j = 1; j < m; ++j) {
        if (along(j) > along(right)) right = j;
        if (up(j) > up(top)) top = j;
        if (along(j) < along(left)) left = j;
      }
    } else {
      // Each pointer advances at most m steps over the whole sweep.
      for (std::size_t s = 0; s < m && along(right + 1) >= along(right); ++s)
        right = (right + 1) % m;
      for (std::size_t s = 0; s < m && up(top + 1) >= up(top); ++s) top = (top + 1) % m;
      for (std::size_t s = 0; s < m && along(left + 1) <= along(left); ++s) left = (left + 1) % m;
    }
    const double w = along(right) - along(left);
    const double ht = up(top);
    if (w * ht < best_area) {
      best_area = w * ht;
      best = {std::atan2(e.y(), e.x()), w, ht};
    }
  }
  return best;
}

// A chart ready for packing, independent of the density: its vertices in a frame where the
// minimum-area rectangle is axis-aligned and starts at the origin, in units of 3D length (the
// chart's UVs scaled by sqrt(surface area / UV area)).
struct Prepared {
  std::size_t first = 0, count = 0;  // range in Packer::local_
  double ex = 0.0, ey = 0.0;         // rectangle extents (3D length)
  bool present = false;              // has vertices (takes space in the atlas)
};

// Placement of one chart at one density: its texel box, where the chart sits inside it, and the
// box's rotation and position in the atlas.
struct Placement {
  int w = 1, h = 1;           // box in texels before rotation
  double dx = 0.5, dy = 0.5;  // chart offset inside the box (centred: a margin on all sides)
  int rot = 0;                // quarter turns counter-clockwise
  int x = 0, y = 0;           // atlas texel of the rotated box's corner
};

struct PassResult {
  bool fits = false;
  int used_height = 0;  // rows used above the bottom gutter (may exceed the atlas)
  std::vector<Placement> placements;
};

// Extent [lo, hi] along axis b = 1 - a of the part of a triangle (a closed set) inside the strip
// x0 <= p[a] <= x1: the convex clipped polygon's vertices are the triangle's corners inside the
// strip and the edges' crossings of its two sides. Returns false when the triangle misses it.
bool strip_range(const Vector2d* v, int a, double x0, double x1, double& lo, double& hi) {
  const int b = 1 - a;
  lo = std::numeric_limits<double>::infinity();
  hi = -lo;
  for (int k = 0; k < 3; ++k) {
    const Vector2d& p = v[k];
    const Vector2d& q = v[(k + 1) % 3];
    if (p[a] >= x0 && p[a] <= x1) {
      lo = std::min(lo, p[b]);
      hi = std::max(hi, p[b]);
    }
    if (p[a] != q[a]) {
      for (const double xs : {x0, x1}) {
        if ((xs - p[a]) * (xs - q[a]) <= 0.0) {
          const double t = (xs - p[a]) / (q[a] - p[a]);
          const double y = p[b] + t * (q[b] - p[b]);
          lo = std::min(lo, y);
          hi = std::max(hi, y);
        }
      }
    }
  }
  return lo <= hi;
}

class Packer {
 public:
  Packer(const std::vector<PackChart>& charts, const PackOptions& options)
      : charts_(charts), options_(options) {
    const int r = options.resolution;
    // Float32 UVs carry ~6e-8 relative error; the margin keeps every chart strictly inside the
    // texels it was packed into after that rounding.
    eps_ = std::max(1e-3, 4.0 * r * std::numeric_limits<float>::epsilon());
    threads_ = options.threads > 0 ? options.threads : omp_get_max_threads();
    prepare();
  }

  PackResult run();

 private:
  void prepare();
  PassResult pack(double density) const;
  void outlines(double density, std::vector<Placement>& place, std::vector<int>& offsets,
                std::vector<int>& col_lo, std::vector<int>& col_hi, std::vector<int>& row_lo,
                std::vector<int>& row_hi) const;
  PackResult finish(double density, const PassResult& pass) const;

  const std::vector<PackChart>& charts_;
  PackOptions options_;
  double eps_ = 1e-3;
  int threads_ = 1;
  std::vector<Prepared> prep_;
  std::vector<Vector2d> local_;
  std::vector<int> order_;  // packing order: largest first
  double total_area_ = 0.0;
  double max_extent_ = 0.0;
};

void Packer::prepare() {
  const std::size_t n = charts_.size();
  prep_.resize(n);
  std::vector<std::size_t> first(n + 1, 0);
  for (std::size_t c = 0; c < n; ++c) first[c + 1] = first[c] + charts_[c].uv.size();
  local_.resize(first[n]);

  // Validation first, serially, so that the message names the first bad chart.
  for (std::size_t c = 0; c < n; ++c) {
    const PackChart& ch = charts_[c];
    if (!std::isfinite(ch.surface_area) || ch.surface_area < 0.0) {
      throw InputError("pack_charts: chart " + std::to_string(c) + " has surface area " +
                       std::to_string(ch.surface_area) + "; it must be finite and >= 0");
    }
    for (std::size_t i = 0; i < ch.uv.size(); ++i) {
      if (!ch.uv[i].allFinite()) {
        throw InputError("pack_charts: chart " + std::to_string(c) + " vertex " +
                         std::to_string(i) + " has a non-finite coordinate");
      }
    }
    const auto nv = static_cast<long long>(ch.uv.size());
    for (std::size_t t = 0; t < ch.triangles.size(); ++t) {
      for (int k = 0; k < 3; ++k) {
        if (ch.triangles[t][k] < 0 || ch.triangles[t][k] >= nv) {
          throw InputError("pack_charts: chart " + std::to_string(c) + " triangle " +
                           std::to_string(t) + " has index " + std::to_string(ch.triangles[t][k]) +
                           " outside its " + std::to_string(nv) + " vertices");
        }
      }
    }
  }

#pragma omp parallel for schedule(dynamic, 64) num_threads(threads_)
  for (std::size_t c = 0; c < n; ++c) {
    const PackChart& ch = charts_[c];
    Prepared& p = prep_[c];
    p.first = first[c];
    p.count = ch.uv.size();
    p.present = !ch.uv.empty();
    if (!p.present) continue;
    double uv_area = 0.0;
    for (const auto& t : ch.triangles) {
      uv_area += 0.5 * std::abs(cross(ch.uv[t[1]] - ch.uv[t[0]], ch.uv[t[2]] - ch.uv[t[0]]));
    }
    Vector2d lo = ch.uv[0], hi = ch.uv[0];
    for (const auto& q : ch.uv) {
      lo = lo.cwiseMin(q);
      hi = hi.cwiseMax(q);
    }
    // Collinear within rounding (area below 1e-12 of the squared size) counts as zero area:
    // scaling such a sliver to its surface area would make it absurdly long.
    const double size2 = (hi - lo).squaredNorm();
    if (ch.surface_area <= 0.0 || !(uv_area > 1e-12 * size2) || !std::isfinite(uv_area)) {
      for (std::size_t i = 0; i < p.count; ++i) local_[p.first + i].setZero();
      continue;
    }
    const OrientedRect rect = min_area_rectangle(ch.uv);
    const double s = std::sqrt(ch.surface_area / uv_area);
    const double cs = std::cos(rect.angle), sn = std::sin(rect.angle);
    Vector2d mn = Vector2d::Constant(std::numeric_limits<double>::infinity());
    Vector2d mx = -mn;
    for (std::size_t i = 0; i < p.count; ++i) {
      // Rotate by −angle so that the rectangle's sides follow the axes.
      const Vector2d& q = ch.uv[i];
      const Vector2d r(s * (cs * q.x() + sn * q.y()), s * (-sn * q.x() + cs * q.y()));
      local_[p.first + i] = r;
      mn = mn.cwiseMin(r);
      mx = mx.cwiseMax(r);
    }
    for (std::size_t i = 0; i < p.count; ++i) local_[p.first + i] -= mn;
    p.ex = mx.x() - mn.x();
    p.ey = mx.y() - mn.y();
  }

  double box_area = 0.0;
  for (std::size_t c = 0; c < n; ++c) {
    if (prep_[c].ex > 0.0) total_area_ += charts_[c].surface_area;
    max_extent_ = std::max({max_extent_, prep_[c].ex, prep_[c].ey});
    box_area += prep_[c].ex * prep_[c].ey;
    if (prep_[c].present) order_.push_back(static_cast<int>(c));
  }
  if (!std::isfinite(total_area_) || !std::isfinite(max_extent_) || !std::isfinite(box_area)) {
    throw InputError(
        "pack_charts: the charts' surface areas or extents overflow double precision; scale the "
        "mesh to a reasonable size first");
  }
  // Largest first: by rectangle area, then longer side, then index (a deterministic order).
  auto key = [&](int a) { return prep_[a].ex * prep_[a].ey; };
  std::stable_sort(order_.begin(), order_.end(), [&](int a, int b) {
    const double aa = key(a), ab = key(b);
    if (aa != ab) return aa > ab;
    return std::max(prep_[a].ex, prep_[a].ey) > std::max(prep_[b].ex, prep_[b].ey);
  });
}

// Per chart at `density`: the texel box and the outline of the rasterized chart inside it —
// per column the lowest and highest touched row, per row the lowest and highest touched column
// (the latter give the outline after a quarter turn).
void Packer::outlines(double density, std::vector<Placement>& place, std::vector<int>& offsets,
                      std::vector<int>& col_lo, std::vector<int>& col_hi, std::vector<int>& row_lo,
                      std::vector<int>& row_hi) const {
  const std::size_t n = charts_.size();
  place.assign(n, Placement{});
  offsets.assign(2 * n + 1, 0);
  for (std::size_t c = 0; c < n; ++c) {
    const Prepared& p = prep_[c];
    Placement& pl = place[c];
    const double sx = density * p.ex, sy = density * p.ey;
    // Strictly larger than the chart plus twice the margin, so that a centred chart keeps more
    // than eps from every side of its box.
    pl.w = static_cast<int>(std::floor(sx + 2.0 * eps_)) + 1;
    pl.h = static_cast<int>(std::floor(sy + 2.0 * eps_)) + 1;
    pl.dx = 0.5 * (pl.w - sx);
    pl.dy = 0.5 * (pl.h - sy);
    offsets[2 * c + 1] = offsets[2 * c] + pl.w;
    offsets[2 * c + 2] = offsets[2 * c + 1] + pl.h;
  }
  const int total = offsets[2 * n];
  col_lo.assign(total, kNoRow);
  col_hi.assign(total, -1);
  row_lo.assign(total, kNoRow);
  row_hi.assign(total, -1);
  if (options_.shape == PackShape::kRectangle) {
    for (std::size_t c = 0; c < n; ++c) {
      for (int i = offsets[2 * c]; i < offsets[2 * c + 1]; ++i)
        col_lo[i] = 0, col_hi[i] = place[c].h - 1;
      for (int i = offsets[2 * c + 1]; i < offsets[2 * c + 2]; ++i)
        row_lo[i] = 0, row_hi[i] = place[c].w - 1;
    }
    return;
  }
  const double eps = eps_;
#pragma omp parallel for schedule(dynamic, 64) num_threads(threads_)
  for (std::size_t c = 0; c < n; ++c) {
    const Prepared& p = prep_[c];
    const Placement& pl = place[c];
    if (!p.present) continue;
    const PackChart& ch = charts_[c];
    auto at = [&](int i) {
      const Vector2d& q = local_[p.first + i];
      return Vector2d(density * q.x() + pl.dx, density * q.y() + pl.dy);
    };
    // Axis a = 0: columns (strips in x, rows in y); a = 1: rows.
    auto add = [&](const Vector2d* v, int a) {
      const int extent_a = a == 0 ? pl.w : pl.h;
      const int extent_b = a == 0 ? pl.h : pl.w;
      int* lo_out = a == 0 ? &col_lo[offsets[2 * c]] : &row_lo[offsets[2 * c + 1]];
      int* hi_out = a == 0 ? &col_hi[offsets[2 * c]] : &row_hi[offsets[2 * c + 1]];
      const double amin = std::min({v[0][a], v[1][a], v[2][a]});
      const double amax = std::max({v[0][a], v[1][a], v[2][a]});
      const int i0 = std::max(0, static_cast<int>(std::floor(amin - eps)));
      const int i1 = std::min(extent_a - 1, static_cast<int>(std::floor(amax + eps)));
      for (int i = i0; i <= i1; ++i) {
        double lo, hi;
        if (!strip_range(v, a, i - eps, i + 1 + eps, lo, hi)) continue;
        const int r0 = std::max(0, static_cast<int>(std::floor(lo - eps)));
        const int r1 = std::min(extent_b - 1, static_cast<int>(std::floor(hi + eps)));
        lo_out[i] = std::min(lo_out[i], r0);
        hi_out[i] = std::max(hi_out[i], r1);
      }
    };
    if (ch.triangles.empty() || p.ex == 0.0) {
      // Degenerate: every vertex is at the box centre (one texel).
      col_lo[offsets[2 * c]] = col_hi[offsets[2 * c]] = 0;
      row_lo[offsets[2 * c + 1]] = row_hi[offsets[2 * c + 1]] = 0;
      continue;
    }
    for (const auto& t : ch.triangles) {
      const Vector2d v[3] = {at(t[0]), at(t[1]), at(t[2])};
      add(v, 0);
      add(v, 1);
    }
    // Vertices that no triangle uses still get UVs inside the atlas; keep them in the footprint.
    std::vector<char> used(p.count, 0);
    for (const auto& t : ch.triangles) used[t[0]] = used[t[1]] = used[t[2]] = 1;
    for (std::size_t i = 0; i < p.count; ++i) {
      if (used[i]) continue;
      const Vector2d q = at(static_cast<int>(i));
      const Vector2d v[3] = {q, q, q};
      add(v, 0);
      add(v, 1);
    }
  }
}

// Minimum over a range of the skyline, as a segment tree, to find quickly the columns that lie
// low enough to improve on the best placement found so far.
class MinTree {
 public:
  explicit MinTree(const std::vector<int>& values) {
    size_ = 1;
    while (size_ < static_cast<int>(values.size())) size_ *= 2;
    tree_.assign(2 * size_, std::numeric_limits<int>::max());
    for (std::size_t i = 0; i < values.size(); ++i) tree_[size_ + i] = values[i];
    for (int i = size_ - 1; i >= 1; --i) tree_[i] = std::min(tree_[2 * i], tree_[2 * i + 1]);
  }
  void set_range(const std::vector<int>& values, int from, int to) {  // [from, to)
    for (int i = from; i < to; ++i) tree_[size_ + i] = values[i];
    for (int lo = (size_ + from) / 2, hi = (size_ + to - 1) / 2; lo >= 1; lo /= 2, hi /= 2) {
      for (int i = lo; i <= hi; ++i) tree_[i] = std::min(tree_[2 * i], tree_[2 * i + 1]);
    }
  }
  [[nodiscard]] int min_in(int from, int to) const {  // [from, to]
    int m = std::numeric_limits<int>::max();
    for (int lo = size_ + from, hi = size_ + to + 1; lo < hi; lo /= 2, hi /= 2) {
      if (lo & 1) m = std::min(m, tree_[lo++]);
      if (hi & 1) m = std::min(m, tree_[--hi]);
    }
    return m;
  }
  // First index in [from, to] with value < threshold, or -1: up from the leaf until a right
  // sibling holds such a value, then down to its leftmost one (logarithmic in the distance).
  [[nodiscard]] int first_below(int from, int to, int threshold) const {
    if (from > to) return -1;
    int i = size_ + from;
    if (tree_[i] >= threshold) {
      for (;;) {
        if (i == 1) return -1;
        if (i % 2 == 0 && tree_[i + 1] < threshold) {
          ++i;
          break;
        }
        i /= 2;
      }
      while (i < size_) {
        i *= 2;
        if (tree_[i] >= threshold) ++i;
      }
    }
    const int index = i - size_;
    return index <= to ? index : -1;
  }

 private:
  int size_ = 1;
  std::vector<int> tree_;
};

// Outline of chart c's box after `rot` quarter turns counter-clockwise (texel (i, j) of the box
// goes to (h-1-j, i), (w-1-i, h-1-j) or (j, w-1-i)): per column the lowest and highest row, kNoRow
// and -1 for an empty column.
struct Outline {
  int w = 0, h = 0;
  std::vector<int> bottom, top;
};

void orient(const Placement& pl, const int* clo, const int* chi, const int* rlo, const int* rhi,
            int rot, Outline& o) {
  o.w = rot % 2 == 0 ? pl.w : pl.h;
  o.h = rot % 2 == 0 ? pl.h : pl.w;
  o.bottom.resize(o.w);
  o.top.resize(o.w);
  for (int k = 0; k < o.w; ++k) {
    int lo, hi;
    switch (rot) {
      case 0:
        lo = clo[k], hi = chi[k];
        break;
      case 1:
        lo = rlo[pl.h - 1 - k], hi = rhi[pl.h - 1 - k];
        break;
      case 2:
        lo = chi[pl.w - 1 - k] < 0 ? kNoRow : pl.h - 1 - chi[pl.w - 1 - k];
        hi = clo[pl.w - 1 - k] == kNoRow ? -1 : pl.h - 1 - clo[pl.w - 1 - k];
        break;
      default:
        lo = rhi[k] < 0 ? kNoRow : pl.w - 1 - rhi[k];
        hi = rlo[k] == kNoRow ? -1 : pl.w - 1 - rlo[k];
        break;
    }
    o.bottom[k] = lo;
    o.top[k] = hi;
  }
}

// Highest row of the outline's gutter-dilated footprint in column x0 + k' for k' in [-g, w + g):
// the highest top within g columns, plus g; -1 where nothing is within reach.
int dilated_top(const Outline& o, int k, int g) {
  int reach = -1;
  for (int j = std::max(0, k - g); j <= std::min(o.w - 1, k + g); ++j)
    reach = std::max(reach, o.top[j]);
  return reach < 0 ? -1 : reach + g;
}

// Free space left under a chart placed on the skyline, between the skyline it rested on (floor:
// first free row, gutter of the charts below included) and its own outline (ceiling: last row a
// footprint may use, the chart's gutter kept). Smaller charts fill pockets like a skyline of
// their own, under the ceiling; without them the gaps under concave outlines would be lost.
struct Pocket {
  int x0 = 0;                    // first atlas column
  std::vector<int> floor, ceil;  // per column
  int tallest = 0;               // max over columns of ceil - floor + 1
  long long room = 0;            // free texels
  void refresh() {
    tallest = 0;
    room = 0;
    for (std::size_t i = 0; i < floor.size(); ++i) {
      tallest = std::max(tallest, ceil[i] - floor[i] + 1);
      room += std::max(0, ceil[i] - floor[i] + 1);
    }
  }
};

// Lowest row below `limit` at which outline o fits into pocket p with its left column at atlas
// column x, or -1. `hint` is the column that rejected the previous x: neighbouring positions
// mostly fail at the same place, so it is tried first, and updated.
int fit_in_pocket(const Pocket& p, const Outline& o, int x, int limit, int& hint) {
  const int* floor = &p.floor[x - p.x0];
  const int* ceil = &p.ceil[x - p.x0];
  // Room in a column is needed whatever the row.
  if (o.bottom[hint] != kNoRow && ceil[hint] - floor[hint] < o.top[hint] - o.bottom[hint]) {
    return -1;
  }
  int y = 0;
  for (int k = 0; k < o.w; ++k) {
    if (o.bottom[k] == kNoRow) continue;
    if (ceil[k] - floor[k] < o.top[k] - o.bottom[k]) {
      hint = k;
      return -1;
    }
    y = std::max(y, floor[k] - o.bottom[k]);
  }
  if (y >= limit) return -1;
  for (int k = 0; k < o.w; ++k) {
    if (o.bottom[k] != kNoRow && y + o.top[k] > ceil[k]) {
      hint = k;
      return -1;
    }
  }
  return y;
}

// Skyline packing of outlines (bottom-left: each chart where its top ends lowest, then leftmost)
// into a strip of the atlas width; sky[x] is the first row of column x that is free, with the
// gutter of every placed chart counted as taken. The strip is unbounded upwards so that a pass
// that does not fit still tells how much height it needed. Charts that fit into a pocket (see
// Pocket) go there first.
PassResult Packer::pack(double density) const {
  PassResult result;
  std::vector<int> offsets, col_lo, col_hi, row_lo, row_hi;
  outlines(density, result.placements, offsets, col_lo, col_hi, row_lo, row_hi);
  const int r = options_.resolution;
  const int g = options_.gutter;
  const int turns = options_.shape == PackShape::kRectangle ? 2 : 4;
  std::vector<int> sky(r, g);
  MinTree tree(sky);
  Outline o, chosen;
  int max_top = g;

  // Smallest box side and fewest texels among the charts still to come: pockets with less room
  // are dropped (the side test is a heuristic: an outline's columns can be shorter than its box).
  std::vector<long long> texels(charts_.size(), 0);
  for (const int c : order_) {
    for (int i = offsets[2 * c]; i < offsets[2 * c + 1]; ++i) {
      texels[c] += col_lo[i] == kNoRow ? 0 : col_hi[i] - col_lo[i] + 1;
    }
  }
  std::vector<int> smallest(order_.size() + 1, std::numeric_limits<int>::max());
  std::vector<long long> fewest(order_.size() + 1, std::numeric_limits<long long>::max());
  for (std::size_t i = order_.size(); i-- > 0;) {
    const Placement& pl = result.placements[order_[i]];
    smallest[i] = std::min(smallest[i + 1], std::min(pl.w, pl.h));
    fewest[i] = std::min(fewest[i + 1], texels[order_[i]]);
  }
  std::vector<Pocket> pockets;
  const int max_tries = pocket_tries(order_.size());
  auto useful = [&](const Pocket& p, std::size_t next) {
    return p.tallest >= smallest[next] && static_cast<int>(p.floor.size()) >= smallest[next] &&
           p.room >= fewest[next];
  };

  for (std::size_t n = 0; n < order_.size(); ++n) {
    const int c = order_[n];
    Placement& pl = result.placements[c];
    const int* clo = &col_lo[offsets[2 * c]];
    const int* chi = &col_hi[offsets[2 * c]];
    const int* rlo = &row_lo[offsets[2 * c + 1]];
    const int* rhi = &row_hi[offsets[2 * c + 1]];

    // Pockets first: the first one (oldest) that takes the chart, lowest row, then leftmost.
    // A few tries per chart bound the cost when there are many small pockets.
    bool placed = false;
    if (n % 64 == 0) {
      std::erase_if(pockets, [&](const Pocket& p) { return !useful(p, n); });
      if (pockets.size() > kMaxPockets) {
        // Keep the roomiest half (in their order), so that scanning the list stays cheap.
        std::vector<long long> rooms;
        for (const Pocket& p : pockets) rooms.push_back(p.room);
        std::nth_element(rooms.begin(), rooms.begin() + kMaxPockets / 2, rooms.end(),
                         std::greater<>());
        const long long keep = rooms[kMaxPockets / 2];
        std::erase_if(pockets, [&](const Pocket& p) { return p.room < keep; });
      }
    }
    int tries = 0;
    for (std::size_t pi = 0; pi < pockets.size() && !placed && tries < max_tries; ++pi) {
      Pocket& p = pockets[pi];
      const int pw = static_cast<int>(p.floor.size());
      if (p.tallest < std::min(pl.w, pl.h) || pw < std::min(pl.w, pl.h) || p.room < texels[c]) {
        continue;
      }
      ++tries;
      int best_y = std::numeric_limits<int>::max(), best_x = 0, best_rot = -1;
      for (int rot = 0; rot < turns; ++rot) {
        const int bw = rot % 2 == 0 ? pl.w : pl.h, bh = rot % 2 == 0 ? pl.h : pl.w;
        if (bw > pw || bh > p.tallest) continue;
        orient(pl, clo, chi, rlo, rhi, rot, o);
        int hint = 0;
        for (int x = p.x0; x + bw <= p.x0 + pw; ++x) {
          const int y = fit_in_pocket(p, o, x, best_y, hint);
          if (y >= 0 && y < best_y) best_y = y, best_x = x, best_rot = rot;
        }
      }
      if (best_rot < 0) continue;
      pl.rot = best_rot, pl.x = best_x, pl.y = best_y;
      orient(pl, clo, chi, rlo, rhi, best_rot, o);
      for (int k = -g; k < o.w + g; ++k) {
        const int col = best_x + k - p.x0;
        if (col < 0 || col >= pw) continue;
        const int reach = dilated_top(o, k, g);
        if (reach >= 0) p.floor[col] = std::max(p.floor[col], best_y + reach + 1);
      }
      p.refresh();
      placed = true;
    }
    if (placed) continue;

    double best_score = std::numeric_limits<double>::infinity();
    int best_rot = -1, best_x = 0, best_y = 0;
    for (int rot = 0; rot < turns; ++rot) {
      orient(pl, clo, chi, rlo, rhi, rot, o);
      const int bw = o.w, bh = o.h;
      if (bw > r - 2 * g) continue;
      const std::vector<int>& bottom = o.bottom;
      const int k0 =
          static_cast<int>(std::min_element(bottom.begin(), bottom.end()) - bottom.begin());
      // Rows the outline puts its bottom on, at column offset x: max over k of sky - bottom.
      // Neighbouring candidates are mostly held up by the same column: trying the previous
      // candidate's binding column first rejects most of them after one look.
      int binding = k0;
      auto rest = [&](int x, int limit) {
        int y = std::max(g, sky[x + binding] - bottom[binding]);
        for (int k = 0; k < bw && y < limit; ++k) {
          if (bottom[k] != kNoRow && sky[x + k] - bottom[k] > y) {
            y = sky[x + k] - bottom[k];
            binding = k;
          }
        }
        return y;
      };
      // A placement at row y ends at y + bh: y below this limit is needed to improve.
      auto limit_of = [&](double s) {
        return s >= static_cast<double>(std::numeric_limits<int>::max() / 2)
                   ? std::numeric_limits<int>::max()
                   : static_cast<int>(std::ceil(s - bh));
      };
      auto consider = [&](int x, int y) {
        const double s = y + bh;
        if (s < best_score) best_score = s, best_rot = rot, best_x = x, best_y = y;
      };
      const int x_min = g, x_max = r - g - bw;
      if (best_rot < 0) {
        // Seed with the lowest column, so that the search below visits few columns.
        const int low = tree.min_in(x_min + k0, x_max + k0);
        const int x = tree.first_below(x_min + k0, x_max + k0, low + 1) - k0;
        consider(x, rest(x, std::numeric_limits<int>::max()));
      }
      // Only columns where the lowest point of the outline can sit below the limit can improve:
      // a chart at x rests at least at sky[x + k0] (its bottom there is 0).
      for (int from = x_min + k0; from <= x_max + k0;) {
        const int limit = limit_of(best_score);
        const int col = tree.first_below(from, x_max + k0, limit);
        if (col < 0) break;
        const int x = col - k0;
        const int y = rest(x, limit);
        if (y < limit) {
          consider(x, y);
          from = col + 1;
          continue;
        }
        // Rejected: the binding column c holds every later candidate x' whose outline is low
        // enough there (bottom[c - x'] <= sky[c] - limit); skip those without another look.
        const int b = x + binding;
        int next = x + 1;
        while (next <= b && bottom[b - next] <= sky[b] - limit) ++next;
        from = next + k0;
      }
    }
    if (best_rot < 0) {  // wider than the atlas in every rotation: cannot fit
      result.used_height = 16 * r;
      return result;
    }
    pl.rot = best_rot;
    pl.x = best_x;
    pl.y = best_y;
    orient(pl, clo, chi, rlo, rhi, best_rot, chosen);
    max_top = std::max(max_top, best_y + chosen.h);
    if (max_top > 16 * r) {
      // Far too dense: say so without stacking further (and without overflowing the rows).
      result.used_height = max_top - g;
      return result;
    }

    // The gaps under the outline become one pocket. Columns without room stay in it as closed
    // columns (ceil < floor): two pockets side by side could take charts closer than the gutter.
    if (n + 1 < order_.size()) {
      Pocket p;
      int first = -1, last = -1;
      std::vector<int> floors(chosen.w), ceils(chosen.w);
      for (int k = 0; k < chosen.w; ++k) {
        int ceiling = std::numeric_limits<int>::max();
        for (int j = std::max(0, k - g); j <= std::min(chosen.w - 1, k + g); ++j) {
          if (chosen.bottom[j] != kNoRow) {
            ceiling = std::min(ceiling, best_y + chosen.bottom[j] - 1 - g);
          }
        }
        floors[k] = sky[best_x + k];
        // An empty column of the outline is no pocket: its rows above belong to the skyline.
        ceils[k] = chosen.bottom[k] == kNoRow ? floors[k] - 1 : ceiling;
        if (ceils[k] >= floors[k]) {
          if (first < 0) first = k;
          last = k;
        }
      }
      if (first >= 0) {
        p.x0 = best_x + first;
        p.floor.assign(floors.begin() + first, floors.begin() + last + 1);
        p.ceil.assign(ceils.begin() + first, ceils.begin() + last + 1);
        p.refresh();
        if (useful(p, n + 1)) pockets.push_back(std::move(p));
      }
    }

    // Raise the skyline over the chart and its gutter.
    const int from = std::max(0, best_x - g), to = std::min(r, best_x + chosen.w + g);
    for (int x = from; x < to; ++x) {
      const int reach = dilated_top(chosen, x - best_x, g);
      if (reach >= 0) sky[x] = std::max(sky[x], best_y + reach + 1);
    }
    tree.set_range(sky, from, to);
  }
  result.used_height = max_top - g;
  result.fits = max_top <= r - g;
  return result;
}

PackResult Packer::finish(double density, const PassResult& pass) const {
  PackResult out;
  const double r = options_.resolution;
  out.uv.resize(charts_.size());
  out.texels_per_unit = density;
  double area = 0.0;
  for (std::size_t c = 0; c < charts_.size(); ++c) {
    const Prepared& p = prep_[c];
    const Placement& pl = pass.placements[c];
    auto& uv = out.uv[c];
    uv.resize(p.count);
    for (std::size_t i = 0; i < p.count; ++i) {
      const Vector2d& q = local_[p.first + i];
      const double tx = density * q.x() + pl.dx, ty = density * q.y() + pl.dy;
      double x, y;
      switch (pl.rot) {
        case 0:
          x = tx, y = ty;
          break;
        case 1:
          x = pl.h - ty, y = tx;
          break;
        case 2:
          x = pl.w - tx, y = pl.h - ty;
          break;
        default:
          x = ty, y = pl.w - tx;
          break;
      }
      uv[i] =
          Eigen::Vector2f(static_cast<float>((pl.x + x) / r), static_cast<float>((pl.y + y) / r));
    }
    for (const auto& t : charts_[c].triangles) {
      const Eigen::Vector2d a = uv[t[0]].cast<double>(), b = uv[t[1]].cast<double>(),
                            d = uv[t[2]].cast<double>();
      area += 0.5 * std::abs(cross(b - a, d - a));
    }
  }
  out.packing_efficiency = area;
  return out;
}

// Density search: each pass packs at one density and reports the height it needed; the height
// grows with the square of the density, which gives the next guess, kept strictly inside the
// bracket [largest that fit, smallest that did not] so that the bracket shrinks every pass.
PackResult Packer::run() {
  const int r = options_.resolution;
  const int g = options_.gutter;
  const auto present = static_cast<long long>(order_.size());
  // At the smallest density every chart is one texel with a gutter: a grid of pitch g + 1.
  const long long per_row = (r - g) / (g + 1);
  if (present > per_row * per_row) {
    throw InputError("pack_charts: " + std::to_string(present) + " charts do not fit into a " +
                     std::to_string(r) + "² atlas with a gutter of " + std::to_string(g) +
                     " texels (at most " + std::to_string(per_row * per_row) +
                     "); raise the resolution, lower the gutter or merge charts");
  }
  if (present == 0 || max_extent_ == 0.0) {
    PackResult out = finish(1.0, pack(1.0));
    out.texels_per_unit = 0.0;
    out.passes = 1;
    return out;
  }
  const double avail = r - 2 * g;
  // No density can exceed the one at which the charts' area equals the atlas's, nor the one at
  // which the longest chart spans the atlas.
  double hi = std::min(
      total_area_ > 0.0 ? avail / std::sqrt(total_area_) : std::numeric_limits<double>::infinity(),
      (avail - 1.0 - 2.0 * eps_) / max_extent_);
  const double tiny = 0.5 * (1.0 - 2.0 * eps_) / max_extent_;  // every box one texel: fits
  hi = std::max(hi, tiny);
  // First guess: every chart's box with its rounding and gutter, (ex·d + 1 + g)(ey·d + 1 + g),
  // filling a typical 80% of the atlas — a quadratic in d.
  double a2 = 0.0, a1 = 0.0, a0 = 0.0;
  for (const int c : order_) {
    a2 += prep_[c].ex * prep_[c].ey;
    a1 += (prep_[c].ex + prep_[c].ey) * (1.0 + g);
    a0 += (1.0 + g) * (1.0 + g);
  }
  const double room = 0.8 * static_cast<double>(r - g) * (r - g) - a0;
  double d =
      a2 > 0.0 ? (-a1 + std::sqrt(a1 * a1 + 4.0 * a2 * std::max(room, 0.0))) / (2.0 * a2) : hi;
  d = std::clamp(d, tiny, hi);

  double lo = 0.0;
  bool hi_tested = false;
  PassResult best;
  double best_density = 0.0;
  int passes = 0;
  double prev_d = 0.0, prev_used = 0.0;
  constexpr int kMaxPasses = 28;
  constexpr double kTolerance = 1e-3;
  // Aim a little below the full height so that the guess tends to land on the fitting side.
  const double target = avail * (1.0 - 0.5 * kTolerance);
  while (passes < kMaxPasses) {
    PassResult pass = pack(d);
    ++passes;
    const bool ok = pass.fits;
    const double used = std::max(pass.used_height, 1);
    if (ok) {
      lo = d;
      best = std::move(pass);
      best_density = d;
      // Done when the upper bound itself fits, or when the height is used up to the tolerance.
      if (d >= hi || used >= avail * (1.0 - kTolerance)) break;
    } else {
      hi = d;
      hi_tested = true;
    }
    if (lo > 0.0 && hi_tested && hi <= lo * (1.0 + kTolerance)) break;
    // Height needed grows like d^p: p = 2 without gutters, less with them; measured from the last
    // two passes (secant in log-log), 2 before there are two.
    double p = 2.0;
    if (prev_d > 0.0 && prev_d != d && prev_used != used) {
      p = std::clamp(std::log(used / prev_used) / std::log(d / prev_d), 0.5, 3.0);
    }
    prev_d = d;
    prev_used = used;
    double next = d * std::pow(target / used, 1.0 / p);
    if (lo > 0.0 && hi_tested) {
      // Strictly inside the bracket, so that it shrinks by a quarter at least.
      next = std::clamp(next, lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo));
    } else if (lo > 0.0) {
      next = std::min(std::max(next, lo * (1.0 + kTolerance)), hi);
    } else {
      next = std::max(std::min(next, 0.995 * d), tiny);
    }
    d = next;
  }
  if (best.placements.empty()) {
    best = pack(tiny);
    best_density = tiny;
    ++passes;
    if (!best.fits) {
      throw SolverError("pack_charts: no packing found even at one texel per chart");
    }
  }
  PackResult out = finish(best_density, best);
  out.passes = passes;
  return out;
}

}  // namespace

OrientedRect min_area_rectangle(const std::vector<Eigen::Vector2d>& points) {
  const std::vector<Vector2d> h = convex_hull(points);
  if (h.empty()) return {};
  if (h.size() == 1) return {};
  if (h.size() == 2) {
    const Vector2d e = h[1] - h[0];
    return {std::atan2(e.y(), e.x()), e.norm(), 0.0};
  }
  return calipers(h);
}

PackResult pack_charts(const std::vector<PackChart>& charts, const PackOptions& options) {
  if (options.resolution < 1 || options.resolution > 65536) {
    throw InputError("pack_charts: resolution " + std::to_string(options.resolution) +
                     " is outside [1, 65536]");
  }
  if (options.gutter < 0 || 2 * options.gutter >= options.resolution) {
    throw InputError("pack_charts: gutter " + std::to_string(options.gutter) +
                     " must be >= 0 and leave room inside a " + std::to_string(options.resolution) +
                     "² atlas");
  }
  if (options.threads < 0) {
    throw InputError("pack_charts: threads must be >= 0 (0: all), got " +
                     std::to_string(options.threads));
  }
  Packer packer(charts, options);
  return packer.run();
}

}  // namespace e3d
