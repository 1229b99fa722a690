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
#include "texture/pack_detail.hpp"

namespace e3d {
namespace pack_detail {
namespace {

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

}  // namespace

Packer::Packer(const std::vector<PackChart>& charts, const PackOptions& options)
    : charts_(charts), options_(options) {
  const int r = options.resolution;
  // Float32 UVs carry ~6e-8 relative error; the margin keeps every chart strictly inside the
  // texels it was packed into after that rounding.
  eps_ = std::max(1e-3, 4.0 * r * std::numeric_limits<float>::epsilon());
  threads_ = options.threads > 0 ? options.threads : omp_get_max_threads();
  prepare();
}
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

}  // namespace pack_detail

OrientedRect min_area_rectangle(const std::vector<Eigen::Vector2d>& points) {
  const std::vector<Eigen::Vector2d> h = pack_detail::convex_hull(points);
  if (h.empty()) return {};
  if (h.size() == 1) return {};
  if (h.size() == 2) {
    const Eigen::Vector2d e = h[1] - h[0];
    return {std::atan2(e.y(), e.x()), e.norm(), 0.0};
  }
  return pack_detail::calipers(h);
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
  pack_detail::Packer packer(charts, options);
  return packer.run();
}
}  // namespace e3d
