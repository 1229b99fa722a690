#include "geometry/residual_integration.hpp"

#include <omp.h>
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "geometry/grid_multigrid.hpp"

namespace e3d {
namespace {

// Below this many cells a loop runs on one thread: an OpenMP barrier costs more than the loop.
constexpr std::ptrdiff_t kParallelMin = 32768;
// Reductions sum fixed blocks of this many elements, then the block sums in order, so that the
// result is the same for any thread count.
constexpr std::ptrdiff_t kBlock = 4096;
constexpr double kOmega = grid_multigrid::kOmega;  // damped Jacobi
// Coarse corrections are scaled by this factor: piecewise-constant prolongation (unsmoothed
// aggregation) underestimates smooth errors, and over-correcting is the known remedy. 1.5 halved
// the CG iterations (34 → 18) on a 500k-pixel disc with a smooth right-hand side, 1.3–1.7 alike;
// symmetric at every level, so the V-cycle stays a valid CG preconditioner. (integrate_bini keeps
// 1.0: there the factor made its outer reweighting oscillate; this solve has no outer loop.)
constexpr double kCoarseScale = 1.5;

bool single_channel_of(const Image& im, int h, int w) {
  return im.height() == h && im.width() == w && im.channels() == 1;
}

// Σ over [0, n) of f(begin, end) (the partial sum of one block), in fixed blocks.
template <typename F>
double block_sum(std::ptrdiff_t n, int nt, F&& f) {
  const std::ptrdiff_t blocks = (n + kBlock - 1) / kBlock;
  std::vector<double> part(static_cast<std::size_t>(blocks), 0.0);
#pragma omp parallel for schedule(static) num_threads(nt) if (n >= kParallelMin)
  for (std::ptrdiff_t k = 0; k < blocks; ++k) {
    part[static_cast<std::size_t>(k)] = f(k * kBlock, std::min(n, (k + 1) * kBlock));
  }
  double s = 0.0;
  for (const double v : part) s += v;
  return s;
}

// g's slope of a region pixel's normal; a zero or non-finite normal is the caller's error.
Eigen::Vector2d slope_at(const float* n, double min_z, int x, int y, const char* which) {
  const Eigen::Vector3d v(n[0], n[1], n[2]);
  const std::optional<Eigen::Vector2d> s = depth_slope(v, min_z);
  if (!s) {
    throw InputError(std::string("residual gradients: the ") + which + " normal at pixel (x " +
                     std::to_string(x) + ", y " + std::to_string(y) + ") is " +
                     (v.allFinite() ? "zero" : "not finite") +
                     "; every pixel of the change region needs a unit normal");
  }
  return *s;
}

// ---- Multigrid on the region's bounding box: the fine level here, level 1 and coarser in
// geometry/grid_multigrid.hpp (with the coarse corrections scaled by kCoarseScale, and the
// coarsest level, grounded by the Dirichlet cells or λ, solved exactly).

class Multigrid {
 public:
  // The fine grid: `active` (h0·w0 cells with a ring of inactive cells on every side), Dirichlet
  // zero on inactive cells, diagonal c = 4 + λ on active ones.
  // `active` points at cell 0 of h0·w0 cells with w0 + 1 readable cells before and after.
  Multigrid(const std::uint8_t* active, const double* diag, const double* ground, int h0, int w0,
            int nt)
      : active_(active),
        diag_(diag),
        h0_(h0),
        w0_(w0),
        nt_(nt),
        grids_((h0 + 1) / 2, (w0 + 1) / 2,
               grid_multigrid::CoarseOptions{.coarse_scale = kCoarseScale,
                                             .coarsest = grid_multigrid::Coarsest::kCholesky,
                                             .threads = nt}) {
    build_level1(ground);
    grids_.build();
  }

  // z = M⁻¹ r for the fine grid (padded vectors of h0·w0 cells, zero on inactive cells); returns
  // r · z. Pre-smoothing from zero, restriction of its residual, coarse correction, post-smoothing.
  double precondition(const double* r, double* z, double* work) {
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(h0_) * w0_;
    const std::uint8_t* m = active_;
    const double* d = diag_;
    double* x = work;
#pragma omp parallel for schedule(static) num_threads(nt_) if (n >= kParallelMin)
    for (std::ptrdiff_t i = 0; i < n; ++i) x[i] = m[i] ? kOmega / d[i] * r[i] : 0.0;
    grid_multigrid::Level& l1 = grids_.first();
    double* b1 = l1.at(l1.b);
    const int w1 = l1.w;
#pragma omp parallel for schedule(static) num_threads(nt_) if (n >= kParallelMin)
    for (int cy = 0; cy < l1.h; ++cy) {
      for (int cx = 0; cx < w1; ++cx) {
        double v = 0.0;
        for (int dy = 0; dy < 2; ++dy) {
          const int y = 2 * cy + dy;
          if (y >= h0_) continue;
          for (int dx = 0; dx < 2; ++dx) {
            const int xx = 2 * cx + dx;
            if (xx >= w0_) continue;
            const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(y) * w0_ + xx;
            if (m[i]) v += r[i] - apply_at(x, i);
          }
        }
        b1[static_cast<std::ptrdiff_t>(cy) * w1 + cx] = v;
      }
    }
    grids_.cycle();
    const double* e1 = l1.at(l1.x);
#pragma omp parallel for schedule(static) num_threads(nt_) if (n >= kParallelMin)
    for (int y = 0; y < h0_; ++y) {
      const double* crow = e1 + static_cast<std::ptrdiff_t>(y / 2) * w1;
      for (int xx = 0; xx < w0_; ++xx) {
        const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(y) * w0_ + xx;
        if (m[i]) x[i] += kCoarseScale * crow[xx / 2];
      }
    }
    return block_sum(n, nt_, [&](std::ptrdiff_t b, std::ptrdiff_t e) {
      double acc = 0.0;
      for (std::ptrdiff_t i = b; i < e; ++i) {
        const double zi = m[i] ? x[i] + kOmega / d[i] * (r[i] - apply_at(x, i)) : 0.0;
        z[i] = zi;
        acc += r[i] * zi;
      }
      return acc;
    });
  }

  // (A p)_i on the fine grid; p is zero on inactive cells.
  [[nodiscard]] double apply_at(const double* p, std::ptrdiff_t i) const {
    return diag_[i] * p[i] - (p[i - 1] + p[i + 1] + p[i - w0_] + p[i + w0_]);
  }

 private:
  // Level 1 from the fine grid: a coarse edge weight sums the fine active–active edges leaving
  // the 2×2 aggregate to the right (down); ground sums the fine cells' ground (their prior weight,
  // plus their Dirichlet edges with the fixed boundary).
  void build_level1(const double* fine_ground) {
    grid_multigrid::Level& l = grids_.first();
    const std::uint8_t* m = active_;
    double* wr = l.at(l.wr);
    double* wd = l.at(l.wd);
    double* g = l.at(l.ground);
    for (int y = 0; y < h0_; ++y) {
      for (int x = 0; x < w0_; ++x) {
        const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(y) * w0_ + x;
        if (!m[i]) continue;
        const std::ptrdiff_t c = static_cast<std::ptrdiff_t>(y / 2) * l.w + x / 2;
        l.cover(y / 2, x / 2, x / 2 + 1);
        g[c] += fine_ground[i];
        if (x % 2 == 1 && m[i + 1]) wr[c] += 1.0;
        if (y % 2 == 1 && m[i + w0_]) wd[c] += 1.0;
      }
    }
  }

  const std::uint8_t* active_;
  const double* diag_;
  int h0_;
  int w0_;
  int nt_;
  grid_multigrid::CoarseGrids grids_;
};

// Padded vector: data()[-pad .. n + pad) exists and the padding stays 0.
struct Padded {
  std::vector<double> storage;
  std::ptrdiff_t pad;
  Padded(std::ptrdiff_t n, std::ptrdiff_t padding)
      : storage(static_cast<std::size_t>(n + 2 * padding), 0.0), pad(padding) {}
  double* data() { return storage.data() + pad; }
};

}  // namespace

std::optional<Eigen::Vector2d> depth_slope(const Eigen::Vector3d& normal, double min_normal_z) {
  const double len = normal.norm();
  if (!std::isfinite(len) || len < 1e-6) return std::nullopt;
  const double z = std::max(normal.z() / len, min_normal_z);
  return Eigen::Vector2d((normal.x() / len) / z, -(normal.y() / len) / z);
}

double residual_slope(double target, double null, ResidualRule rule) {
  if (rule == ResidualRule::kDifference) return target - null;
  const double grown = std::max(0.0, std::abs(target) - std::abs(null));
  return target < 0.0 ? -grown : grown;
}

ResidualGradients residual_gradients(const Image& target_normals, const Image& null_normals,
                                     const Image& region, double min_normal_z, ResidualRule rule) {
  const int h = target_normals.height();
  const int w = target_normals.width();
  if (target_normals.empty() || target_normals.channels() != 3 || null_normals.height() != h ||
      null_normals.width() != w || null_normals.channels() != 3 ||
      !single_channel_of(region, h, w)) {
    throw InputError(
        "residual gradients: the target and null normals must be H×W×3 and the region H×W×1 of "
        "one size");
  }
  if (!(min_normal_z > 0.0 && min_normal_z <= 1.0)) {
    throw InputError("residual gradients: min_normal_z must lie in (0, 1]");
  }
  ResidualGradients g{Image(h, w, 1, 0.0f), Image(h, w, 1, 0.0f)};
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (!(region.at(y, x) > 0.5f)) continue;
      const Eigen::Vector2d t = slope_at(target_normals.pixel(y, x), min_normal_z, x, y, "target");
      const Eigen::Vector2d n = slope_at(null_normals.pixel(y, x), min_normal_z, x, y, "null");
      g.u.at(y, x) = static_cast<float>(residual_slope(t.x(), n.x(), rule));
      g.v.at(y, x) = static_cast<float>(residual_slope(t.y(), n.y(), rule));
    }
  }
  return g;
}

ResidualSolveResult integrate_residual(const ResidualGradients& g, const Image& region,
                                       const ResidualSolveOptions& options,
                                       const Image* anchor_weight) {
  const int h = region.height();
  const int w = region.width();
  if (region.empty() || region.channels() != 1 || !single_channel_of(g.u, h, w) ||
      !single_channel_of(g.v, h, w)) {
    throw InputError("integrate_residual: g.u, g.v and the region must be H×W×1 of one size");
  }
  if (options.free_boundary && !(options.lambda > 0.0)) {
    throw InputError(
        "integrate_residual: a free boundary needs λ > 0 (otherwise a part of the region without "
        "an anchor leaves Δz's constant undetermined)");
  }
  if (anchor_weight != nullptr && !single_channel_of(*anchor_weight, h, w)) {
    throw InputError("integrate_residual: the anchor weights must be H×W×1 of the region's size");
  }
  if (!std::isfinite(options.lambda) || options.lambda < 0.0 ||
      !(options.cg_tolerance > 0.0 && std::isfinite(options.cg_tolerance)) ||
      options.max_cg_iterations < 1) {
    throw InputError(
        "integrate_residual: λ must be ≥ 0, cg_tolerance positive and finite, "
        "max_cg_iterations ≥ 1");
  }
  ResidualSolveResult result;
  result.delta = Image(h, w, 1, 0.0f);

  int y0 = h, y1 = -1, x0 = w, x1 = -1;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (region.at(y, x) > 0.5f) {
        y0 = std::min(y0, y);
        y1 = std::max(y1, y);
        x0 = std::min(x0, x);
        x1 = std::max(x1, x);
        ++result.unknowns;
      }
    }
  }
  if (result.unknowns == 0) return result;

  // The box with a ring of inactive cells: cell (yy, xx) is pixel (y0 − 1 + yy, x0 − 1 + xx).
  const int bh = y1 - y0 + 3;
  const int bw = x1 - x0 + 3;
  const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(bh) * bw;
  const std::ptrdiff_t pad = bw + 1;
  std::vector<std::uint8_t> active_storage(static_cast<std::size_t>(n + 2 * pad), 0);
  std::uint8_t* active = active_storage.data() + pad;
  std::vector<double> gu(static_cast<std::size_t>(n), 0.0), gv(static_cast<std::size_t>(n), 0.0);
  for (int yy = 1; yy + 1 < bh; ++yy) {
    for (int xx = 1; xx + 1 < bw; ++xx) {
      const int y = y0 - 1 + yy;
      const int x = x0 - 1 + xx;
      const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(yy) * bw + xx;
      if (!(region.at(y, x) > 0.5f)) continue;
      active[i] = 1;
      const double u = g.u.at(y, x);
      const double v = g.v.at(y, x);
      if (!std::isfinite(u) || !std::isfinite(v)) {
        throw InputError("integrate_residual: non-finite residual gradient at pixel (x " +
                         std::to_string(x) + ", y " + std::to_string(y) + ")");
      }
      gu[static_cast<std::size_t>(i)] = u;
      gv[static_cast<std::size_t>(i)] = v;
    }
  }
  // b = −Dᵀ t: each edge i → j with target t_ij adds −t_ij to b_i and +t_ij to b_j. Edges of the
  // ring cells reach into the box only (their outer neighbours are inactive with g = 0).
  Padded b(n, pad);
  double* bd = b.data();
  for (int yy = 0; yy < bh; ++yy) {
    for (int xx = 0; xx < bw; ++xx) {
      const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(yy) * bw + xx;
      const auto ui = static_cast<std::size_t>(i);
      // A free boundary keeps only the edges inside R; a fixed one also those to Δz = 0 outside.
      const auto edge = [&](std::ptrdiff_t j) {
        return options.free_boundary ? active[i] && active[j] : active[i] || active[j];
      };
      if (xx + 1 < bw && edge(i + 1)) {
        const double t = 0.5 * (gu[ui] + gu[ui + 1]);
        bd[i] -= t;
        bd[i + 1] += t;
      }
      if (yy + 1 < bh && edge(i + bw)) {
        const double t = 0.5 * (gv[ui] + gv[ui + static_cast<std::size_t>(bw)]);
        bd[i] -= t;
        bd[i + bw] += t;
      }
    }
  }
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    if (!active[i]) bd[i] = 0.0;  // Dirichlet cells are not unknowns
  }

  const int nt = options.threads > 0 ? options.threads : omp_get_max_threads();
  const double bb = block_sum(n, nt, [&](std::ptrdiff_t s, std::ptrdiff_t e) {
    double acc = 0.0;
    for (std::ptrdiff_t i = s; i < e; ++i) acc += bd[i] * bd[i];
    return acc;
  });
  if (!std::isfinite(bb)) throw SolverError("integrate_residual: non-finite right-hand side");
  if (bb == 0.0) return result;  // Δz = 0 exactly: "no change" is bit-exact

  // The operator's diagonal per cell: its edges (all four with the fixed boundary, those inside R
  // with the free one), λ and its anchor weight; the ground is what of it is not an edge inside R.
  std::vector<double> diag(static_cast<std::size_t>(n), 0.0), ground(static_cast<std::size_t>(n));
  for (int yy = 1; yy + 1 < bh; ++yy) {
    for (int xx = 1; xx + 1 < bw; ++xx) {
      const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(yy) * bw + xx;
      if (!active[i]) continue;
      const int links = active[i - 1] + active[i + 1] + active[i - bw] + active[i + bw];
      double a = options.lambda;
      if (anchor_weight != nullptr) {
        const double v = anchor_weight->at(y0 - 1 + yy, x0 - 1 + xx);
        if (!(v >= 0.0) || !std::isfinite(v)) {
          throw InputError("integrate_residual: anchor weights must be finite and ≥ 0");
        }
        a += v;
      }
      const double gi = a + (options.free_boundary ? 0.0 : 4.0 - links);
      ground[static_cast<std::size_t>(i)] = gi;
      diag[static_cast<std::size_t>(i)] = links + gi;
    }
  }

  // PCG from x = 0.
  Multigrid mg(active, diag.data(), ground.data(), bh, bw, nt);
  Padded p(n, pad), work(n, pad);
  std::vector<double> x(static_cast<std::size_t>(n), 0.0), r(bd, bd + n),
      q(static_cast<std::size_t>(n)), z(static_cast<std::size_t>(n));
  double* pp = p.data();
  double* xd = x.data();
  double* rd = r.data();
  double* qd = q.data();
  double* zd = z.data();
  double rz = mg.precondition(rd, zd, work.data());
  std::copy(z.begin(), z.end(), pp);
  const double threshold = options.cg_tolerance * options.cg_tolerance * bb;
  double rr = bb;
  int it = 0;
  while (rr > threshold && it < options.max_cg_iterations) {
    const double pq = block_sum(n, nt, [&](std::ptrdiff_t s, std::ptrdiff_t e) {
      double acc = 0.0;
      for (std::ptrdiff_t i = s; i < e; ++i) {
        const double v = active[i] ? mg.apply_at(pp, i) : 0.0;
        qd[i] = v;
        acc += pp[i] * v;
      }
      return acc;
    });
    if (!(pq > 0.0) || !std::isfinite(pq)) {
      if (pq == 0.0) break;
      throw SolverError("integrate_residual: CG broke down after " + std::to_string(it) +
                        " iterations (p·Ap = " + std::to_string(pq) + ")");
    }
    const double alpha = rz / pq;
    rr = block_sum(n, nt, [&](std::ptrdiff_t s, std::ptrdiff_t e) {
      double acc = 0.0;
      for (std::ptrdiff_t i = s; i < e; ++i) {
        xd[i] += alpha * pp[i];
        rd[i] -= alpha * qd[i];
        acc += rd[i] * rd[i];
      }
      return acc;
    });
    ++it;
    if (!std::isfinite(rr)) {
      throw SolverError("integrate_residual: CG diverged after " + std::to_string(it) +
                        " iterations");
    }
    if (rr <= threshold) break;
    const double rz_new = mg.precondition(rd, zd, work.data());
    if (!(rz_new > 0.0)) break;
    const double beta = rz_new / rz;
    rz = rz_new;
#pragma omp parallel for schedule(static) num_threads(nt) if (n >= kParallelMin)
    for (std::ptrdiff_t i = 0; i < n; ++i) pp[i] = zd[i] + beta * pp[i];
  }
  result.cg_iterations = it;
  result.relative_residual = std::sqrt(rr / bb);
  for (int yy = 1; yy + 1 < bh; ++yy) {
    for (int xx = 1; xx + 1 < bw; ++xx) {
      const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(yy) * bw + xx;
      if (active[i]) {
        result.delta.at(y0 - 1 + yy, x0 - 1 + xx) = static_cast<float>(xd[i]);
      }
    }
  }
  return result;
}

}  // namespace e3d
