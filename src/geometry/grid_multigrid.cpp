#include "geometry/grid_multigrid.hpp"

#include <algorithm>
#include <cstddef>
#include <utility>
#include <vector>

#include "core/error.hpp"

namespace e3d::grid_multigrid {
namespace {

constexpr std::size_t kCoarsestCells = 64;

// The threads for a loop over level l's rows: one below kParallelCells cells (an OpenMP region
// costs more than such a loop).
int threads_for(const Level& l, int threads) { return l.n >= kParallelCells ? threads : 1; }

// The smoother's row kernels. Built for AVX2 and for the baseline, picked at load time (without
// FMA both round alike: the same bytes); functions of their own because the OpenMP loop bodies
// below are outlined and would not be cloned. w is the row stride; every cell of [begin, end) and
// its four neighbours exist (padding).

// The first damped-Jacobi sweep from x = 0 on [begin, end): x = ω D⁻¹ b, and its residual
// r = b − A x, written to r_out[i − begin]; the neighbours' x are computed the same way, so the
// pass needs no x of its own but the one it writes.
__attribute__((target_clones("avx2", "default"))) void presmooth_span(
    const double* wr, const double* wd, const double* d, const double* inv, const double* b,
    double* x, double* r_out, std::ptrdiff_t w, std::ptrdiff_t begin, std::ptrdiff_t end) {
  double* r = r_out - begin;
  for (std::ptrdiff_t i = begin; i < end; ++i) {
    const double xi = kOmega * inv[i] * b[i];
    const double xr = kOmega * inv[i + 1] * b[i + 1];
    const double xl = kOmega * inv[i - 1] * b[i - 1];
    const double xd = kOmega * inv[i + w] * b[i + w];
    const double xu = kOmega * inv[i - w] * b[i - w];
    x[i] = xi;
    r[i] = b[i] - (d[i] * xi - wr[i] * xr - wr[i - 1] * xl - wd[i] * xd - wd[i - w] * xu);
  }
}

// One damped-Jacobi sweep on [begin, end): xn = x + ω D⁻¹ (b − A x).
__attribute__((target_clones("avx2", "default"))) void jacobi_span(
    const double* wr, const double* wd, const double* d, const double* inv, const double* b,
    const double* x, double* xn, std::ptrdiff_t w, std::ptrdiff_t begin, std::ptrdiff_t end) {
  for (std::ptrdiff_t i = begin; i < end; ++i) {
    xn[i] = x[i] + kOmega * inv[i] *
                       (b[i] - (d[i] * x[i] - wr[i] * x[i + 1] - wr[i - 1] * x[i - 1] -
                                wd[i] * x[i + w] - wd[i - w] * x[i - w]));
  }
}

// The first damped-Jacobi sweep from x = 0 (x = ω D⁻¹ b): no zero fill, no residual pass. The
// cells outside the spans are never written, so they stay 0.
void smooth_from_zero(Level& l, int nt) {
  const double* inv = l.at(l.inv);
  const double* b = l.at(l.b);
  double* x = l.at(l.x);
#pragma omp parallel for schedule(static, kRowChunk) num_threads(nt) if (nt > 1)
  for (int y = 0; y < l.h; ++y) {
    const auto uy = static_cast<std::size_t>(y);
    const std::ptrdiff_t row = static_cast<std::ptrdiff_t>(y) * l.w;
    for (std::ptrdiff_t i = row + l.lo[uy]; i < row + l.hi[uy]; ++i) x[i] = kOmega * inv[i] * b[i];
  }
}

// Damped Jacobi: x += ω D⁻¹ (b − A x), `sweeps` times. Each sweep writes the new x into r's
// storage (only on the spans, like x: outside them both stay 0) and swaps the two.
void smooth(Level& l, int sweeps, int nt) {
  for (int k = 0; k < sweeps; ++k) {
    const double* wr = l.at(l.wr);
    const double* wd = l.at(l.wd);
    const double* d = l.at(l.diag);
    const double* inv = l.at(l.inv);
    const double* b = l.at(l.b);
    const double* x = l.at(l.x);
    double* xn = l.at(l.r);
    const std::ptrdiff_t w = l.w;
#pragma omp parallel for schedule(static, kRowChunk) num_threads(nt) if (nt > 1)
    for (int y = 0; y < l.h; ++y) {
      const auto uy = static_cast<std::size_t>(y);
      const std::ptrdiff_t row = static_cast<std::ptrdiff_t>(y) * w;
      jacobi_span(wr, wd, d, inv, b, x, xn, w, row + l.lo[uy], row + l.hi[uy]);
    }
    std::swap(l.x, l.r);
  }
}

// The pre-smoothing from x = 0 (x = ω D⁻¹ b on l's spans) and the restriction (Pᵀ) of its
// residual into c.b: each coarse cell of c's spans sums the residuals of its 2×2 fine cells, in
// the order (0, 0), (0, 1), (1, 0), (1, 1), fine cells outside l's spans counting 0. By coarse
// rows; each thread keeps its two fine rows' residuals in a scratch of its own.
void presmooth_and_restrict(Level& l, Level& c, int nt) {
  const double* wr = l.at(l.wr);
  const double* wd = l.at(l.wd);
  const double* d = l.at(l.diag);
  const double* inv = l.at(l.inv);
  const double* b = l.at(l.b);
  double* x = l.at(l.x);
  double* cb = c.at(c.b);
  const std::ptrdiff_t w = l.w;
#pragma omp parallel num_threads(nt) if (nt > 1)
  {
    std::vector<double> rows(2 * static_cast<std::size_t>(w));
#pragma omp for schedule(static, kRowChunk)
    for (int cy = 0; cy < c.h; ++cy) {
      const auto ucy = static_cast<std::size_t>(cy);
      if (c.lo[ucy] >= c.hi[ucy]) continue;
      const int x0 = 2 * c.lo[ucy];
      const int x1 = std::min(l.w, 2 * c.hi[ucy]);
      for (int dy = 0; dy < 2 && 2 * cy + dy < l.h; ++dy) {
        const int y = 2 * cy + dy;
        const auto uy = static_cast<std::size_t>(y);
        double* r = rows.data() + static_cast<std::size_t>(dy) * static_cast<std::size_t>(w);
        std::fill(r + x0, r + x1, 0.0);
        if (l.lo[uy] < l.hi[uy]) {
          const std::ptrdiff_t row = static_cast<std::ptrdiff_t>(y) * w;
          presmooth_span(wr, wd, d, inv, b, x, r + l.lo[uy], w, row + l.lo[uy], row + l.hi[uy]);
        }
      }
      for (int cx = c.lo[ucy]; cx < c.hi[ucy]; ++cx) {
        double v = 0.0;
        for (int dy = 0; dy < 2 && 2 * cy + dy < l.h; ++dy) {
          const double* r =
              rows.data() + static_cast<std::size_t>(dy) * static_cast<std::size_t>(w);
          for (int dx = 0; dx < 2 && 2 * cx + dx < l.w; ++dx) v += r[2 * cx + dx];
        }
        cb[static_cast<std::ptrdiff_t>(cy) * c.w + cx] = v;
      }
    }
  }
}

// The Galerkin operator of c from f: per coarse cell the ground of its (up to) 4 fine cells, the
// right edges of its right column and the down edges of its bottom row (the edges that leave the
// aggregate; those inside it cancel).
void build_coarse(const Level& f, Level& c, int nt) {
  const double* fg = f.at(f.ground);
  const double* fwr = f.at(f.wr);
  const double* fwd = f.at(f.wd);
  double* cg = c.at(c.ground);
  double* cwr = c.at(c.wr);
  double* cwd = c.at(c.wd);
#pragma omp parallel for schedule(static, kRowChunk) num_threads(nt) if (nt > 1)
  for (int cy = 0; cy < c.h; ++cy) {
    for (int cx = 0; cx < c.w; ++cx) {
      const int y0 = 2 * cy;
      const int x0 = 2 * cx;
      const bool has_x1 = x0 + 1 < f.w;
      const bool has_y1 = y0 + 1 < f.h;
      const std::ptrdiff_t f0 = static_cast<std::ptrdiff_t>(y0) * f.w + x0;
      const std::ptrdiff_t f1 = f0 + f.w;
      double g = fg[f0];
      double wr = 0.0;
      double wd = 0.0;
      if (has_x1) {
        g += fg[f0 + 1];
        wr += fwr[f0 + 1];
      }
      if (has_y1) {
        g += fg[f1];
        wd += fwd[f1];
        if (has_x1) {
          g += fg[f1 + 1];
          wr += fwr[f1 + 1];
          wd += fwd[f1 + 1];
        }
      }
      const std::ptrdiff_t ci = static_cast<std::ptrdiff_t>(cy) * c.w + cx;
      cg[ci] = g;
      cwr[ci] = wr;
      cwd[ci] = wd;
    }
  }
  std::fill(c.lo.begin(), c.lo.end(), c.w);
  std::fill(c.hi.begin(), c.hi.end(), 0);
  for (int y = 0; y < f.h; ++y) {
    const auto uy = static_cast<std::size_t>(y);
    if (f.lo[uy] < f.hi[uy]) c.cover(y / 2, f.lo[uy] / 2, (f.hi[uy] - 1) / 2 + 1);
  }
}

// Diagonal (Σ edge weights + ground) and its inverse (0 on empty cells).
void finish(Level& l, int nt) {
  const double* wr = l.at(l.wr);
  const double* wd = l.at(l.wd);
  const double* g = l.at(l.ground);
  double* d = l.at(l.diag);
  double* inv = l.at(l.inv);
  const auto cells = static_cast<std::ptrdiff_t>(l.n);
#pragma omp parallel for schedule(static) num_threads(nt) if (nt > 1)
  for (std::ptrdiff_t i = 0; i < cells; ++i) {
    const double v = wr[i] + wd[i] + g[i] + wr[i - 1] + wd[i - l.w];
    d[i] = v;
    inv[i] = v > 0.0 ? 1.0 / v : 0.0;
  }
}

}  // namespace

Level::Level(int height, int width)
    : h(height),
      w(width),
      n(static_cast<std::size_t>(height) * static_cast<std::size_t>(width)),
      pad(width + 1),
      lo(static_cast<std::size_t>(height), width),
      hi(static_cast<std::size_t>(height), 0) {
  const std::size_t size = n + 2 * static_cast<std::size_t>(pad);
  for (auto* v : {&wr, &wd, &ground, &diag, &inv, &x, &b, &r}) v->assign(size, 0.0);
}

void Level::cover(int y, int x0, int x1) {
  const auto uy = static_cast<std::size_t>(y);
  lo[uy] = std::min(lo[uy], x0);
  hi[uy] = std::max(hi[uy], x1);
}

void Level::clear_operator() {
  std::fill(wr.begin(), wr.end(), 0.0);
  std::fill(wd.begin(), wd.end(), 0.0);
  std::fill(ground.begin(), ground.end(), 0.0);
}

CoarseGrids::CoarseGrids(int h1, int w1, const CoarseOptions& options) : options_(options) {
  int h = h1;
  int w = w1;
  while (true) {
    levels_.emplace_back(h, w);
    if (static_cast<std::size_t>(h) * static_cast<std::size_t>(w) <= kCoarsestCells) break;
    h = (h + 1) / 2;
    w = (w + 1) / 2;
  }
}

void CoarseGrids::build() {
  // Each cell from its own inputs: the same bytes whatever the thread count.
  for (std::size_t k = 1; k < levels_.size(); ++k) {
    build_coarse(levels_[k - 1], levels_[k], threads_for(levels_[k - 1], options_.threads));
  }
  for (Level& l : levels_) finish(l, threads_for(l, options_.threads));
  if (options_.coarsest == Coarsest::kCholesky) factor_coarsest();
}

void CoarseGrids::factor_coarsest() {
  Level& l = levels_.back();
  const double* d = l.at(l.diag);
  coarse_cells_.clear();
  const auto cells = static_cast<std::ptrdiff_t>(l.n);
  for (std::ptrdiff_t i = 0; i < cells; ++i) {
    if (d[i] > 0.0) coarse_cells_.push_back(i);
  }
  const auto k = static_cast<Eigen::Index>(coarse_cells_.size());
  if (k == 0) return;
  std::vector<Eigen::Index> slot(l.n, -1);
  for (Eigen::Index j = 0; j < k; ++j) slot[static_cast<std::size_t>(coarse_cells_[j])] = j;
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(k, k);
  const double* wr = l.at(l.wr);
  const double* wd = l.at(l.wd);
  for (Eigen::Index j = 0; j < k; ++j) {
    const std::ptrdiff_t i = coarse_cells_[static_cast<std::size_t>(j)];
    a(j, j) = d[i];
    const auto link = [&](std::ptrdiff_t other, double weight) {
      if (weight == 0.0 || other >= cells) return;
      const Eigen::Index o = slot[static_cast<std::size_t>(other)];
      a(j, o) -= weight;
      a(o, j) -= weight;
    };
    link(i + 1, wr[i]);
    link(i + l.w, wd[i]);
  }
  coarse_llt_.compute(a);
  if (coarse_llt_.info() != Eigen::Success) {
    throw SolverError("multigrid: the coarsest level's matrix is not positive definite");
  }
}

void CoarseGrids::cycle(std::size_t k) {
  Level& l = levels_[k];
  const int nt = threads_for(l, options_.threads);
  if (k + 1 == levels_.size()) {
    if (options_.coarsest == Coarsest::kJacobiSweeps) {
      smooth_from_zero(l, nt);
      smooth(l, options_.coarsest_sweeps - 1, nt);
      return;
    }
    const double* b = l.at(l.b);
    double* x = l.at(l.x);
    if (coarse_cells_.empty()) return;
    Eigen::VectorXd rhs(static_cast<Eigen::Index>(coarse_cells_.size()));
    for (std::size_t j = 0; j < coarse_cells_.size(); ++j) {
      rhs[static_cast<Eigen::Index>(j)] = b[coarse_cells_[j]];
    }
    const Eigen::VectorXd sol = coarse_llt_.solve(rhs);
    for (std::size_t j = 0; j < coarse_cells_.size(); ++j) {
      x[coarse_cells_[j]] = sol[static_cast<Eigen::Index>(j)];
    }
    return;
  }
  Level& c = levels_[k + 1];
  presmooth_and_restrict(l, c, nt);
  cycle(k + 1);
  // Prolongation (P): piecewise constant, scaled, onto the non-empty cells.
  const double* cxv = c.at(c.x);
  const double* inv = l.at(l.inv);
  double* x = l.at(l.x);
  const double scale = options_.coarse_scale;
#pragma omp parallel for schedule(static, kRowChunk) num_threads(nt) if (nt > 1)
  for (int y = 0; y < l.h; ++y) {
    const auto uy = static_cast<std::size_t>(y);
    const std::ptrdiff_t row = static_cast<std::ptrdiff_t>(y) * l.w;
    const double* crow = cxv + static_cast<std::ptrdiff_t>(y / 2) * c.w;
    for (int xx = l.lo[uy]; xx < l.hi[uy]; ++xx) {
      if (inv[row + xx] > 0.0) x[row + xx] += scale * crow[xx / 2];
    }
  }
  smooth(l, 1, nt);
}

}  // namespace e3d::grid_multigrid
