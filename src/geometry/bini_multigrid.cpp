#include "geometry/bini_multigrid.hpp"

#include <omp.h>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "core/error.hpp"

namespace e3d::bini_detail {

struct MgSolver::Impl {
  Impl(const Grid& g, int threads) : g_(g), nt_(threads) {
    int h = (g.height + 1) / 2;
    int w = (g.width + 1) / 2;
    while (true) {
      levels_.emplace_back(h, w);
      if (std::min(h, w) <= 8) break;
      h = (h + 1) / 2;
      w = (w + 1) / 2;
    }
    cell_.resize(static_cast<std::size_t>(g.n));
    const int w1 = levels_[0].w;
    for (Index i = 0; i < g.n; ++i) {
      const int y = g.pixel[static_cast<std::size_t>(i)] / g.width;
      const int x = g.pixel[static_cast<std::size_t>(i)] % g.width;
      cell_[static_cast<std::size_t>(i)] = (y / 2) * w1 + x / 2;
      levels_[0].cover(y / 2, x / 2, x / 2 + 1);
    }
    for (std::size_t k = 1; k < levels_.size(); ++k) {
      const Level& f = levels_[k - 1];
      for (int y = 0; y < f.h; ++y) {
        const auto uy = static_cast<std::size_t>(y);
        if (f.lo[uy] < f.hi[uy]) levels_[k].cover(y / 2, f.lo[uy] / 2, (f.hi[uy] - 1) / 2 + 1);
      }
    }
  }

  // Builds the coarse operators from the fine system (call after the weights change).
  void setup(const System& s) {
    Level& l1 = levels_[0];
    l1.clear_operator();
    double* lam1 = l1.lam.data() + l1.pad;
    double* wr1 = l1.wr.data() + l1.pad;
    double* wd1 = l1.wd.data() + l1.pad;
    for (Index i = 0; i < g_.n; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      const Index c = cell_[ui];
      lam1[c] += s.lambda[ui];
      if (g_.has_right[ui] && cell_[ui + 1] != c) wr1[c] += s.wr[ui];
      if (g_.has_down[ui] && cell_[static_cast<std::size_t>(g_.down[ui])] != c) wd1[c] += s.wd[ui];
    }
    l1.finish();
    for (std::size_t k = 1; k < levels_.size(); ++k) {
      const Level& f = levels_[k - 1];
      Level& c = levels_[k];
      const double* flam = f.lam.data() + f.pad;
      const double* fwr = f.wr.data() + f.pad;
      const double* fwd = f.wd.data() + f.pad;
      double* clam = c.lam.data() + c.pad;
      double* cwr = c.wr.data() + c.pad;
      double* cwd = c.wd.data() + c.pad;
      // Gathered per coarse cell: λ of its (up to) 4 fine cells, the right edges of its right
      // column and the down edges of its bottom row (the edges that leave the aggregate).
      for (int cy = 0; cy < c.h; ++cy) {
        for (int cx = 0; cx < c.w; ++cx) {
          const int y0 = 2 * cy;
          const int x0 = 2 * cx;
          const bool has_x1 = x0 + 1 < f.w;
          const bool has_y1 = y0 + 1 < f.h;
          const std::ptrdiff_t f0 = static_cast<std::ptrdiff_t>(y0) * f.w + x0;
          const std::ptrdiff_t f1 = f0 + f.w;
          double lam = flam[f0];
          double wr = 0.0;
          double wd = 0.0;
          if (has_x1) {
            lam += flam[f0 + 1];
            wr += fwr[f0 + 1];
          }
          if (has_y1) {
            lam += flam[f1];
            wd += fwd[f1];
            if (has_x1) {
              lam += flam[f1 + 1];
              wr += fwr[f1 + 1];
              wd += fwd[f1 + 1];
            }
          }
          const std::ptrdiff_t ci = static_cast<std::ptrdiff_t>(cy) * c.w + cx;
          clam[ci] = lam;
          cwr[ci] = wr;
          cwd[ci] = wd;
        }
      }
      c.finish();
    }
  }

  // z = M⁻¹ r (one V-cycle from zero); returns r · z. The fine-level steps are fused into four
  // passes: pre-smoothing from zero (x = ω D⁻¹ r; skipped when `presmoothed`, i.e. the caller
  // wrote it into work while updating r), its residual restricted to the level-1 cells, the
  // coarse correction, and the post-smoothing written straight into z.
  double precondition(const System& s, const double* r, double* z, Padded& work, bool presmoothed) {
    const Index n = g_.n;
    const float* inv = s.inv_diag.data();
    const Stencil a(g_, s);
    const Index* cell = cell_.data();
    const int nt = nt_;
    double* x = work.data();
    if (!presmoothed) {
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
      for (Index i = 0; i < n; ++i) x[i] = kOmega * inv[i] * r[i];
    }
    Level& l1 = levels_[0];
    double* b1 = l1.b.data() + l1.pad;
    std::fill(l1.b.begin(), l1.b.end(), 0.0);
    for (Index i = 0; i < n; ++i) b1[cell[i]] += r[i] - a.at(x, i);
    cycle(0);
    const double* e1 = l1.x.data() + l1.pad;
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) x[i] += e1[cell[i]];
    return block_sums<1>(n, nt, [&](Index i, std::array<double, 1>& acc) {
      const double zi = x[i] + kOmega * inv[i] * (r[i] - a.at(x, i));
      z[i] = zi;
      acc[0] += r[i] * zi;
    })[0];
  }

  static constexpr int kCoarsestSweeps = 40;
  static constexpr double kOmega = MgSolver::kOmega;

  // A dense coarse grid. Every array holds h·w cells plus `pad` = w + 1 zeros before and after,
  // so that the 5-point stencil needs no bounds test: the right weight of the last column and
  // the down weight of the last row are 0 by construction (no edge leaves the grid), and the
  // neighbours outside the grid are padding zeros.
  struct Level {
    int h = 0;
    int w = 0;
    std::size_t n = 0;
    std::ptrdiff_t pad = 0;
    std::vector<double> wr, wd, lam, diag, inv, x, b, r;
    // Per row, the columns [lo, hi) that hold every cell with a fine pixel below it (lo = hi:
    // none). The cycle works on these spans only: at 512² the owl covers 41% of the image, and the
    // cells outside keep x = r = b = 0 (never written).
    std::vector<int> lo, hi;
    Level(int height, int width)
        : h(height),
          w(width),
          n(static_cast<std::size_t>(height) * static_cast<std::size_t>(width)),
          pad(width + 1),
          lo(static_cast<std::size_t>(height), width),
          hi(static_cast<std::size_t>(height), 0) {
      const std::size_t size = n + 2 * static_cast<std::size_t>(pad);
      for (auto* v : {&wr, &wd, &lam, &diag, &inv, &x, &b, &r}) v->assign(size, 0.0);
    }
    void cover(int y, int x0, int x1) {
      const auto uy = static_cast<std::size_t>(y);
      lo[uy] = std::min(lo[uy], x0);
      hi[uy] = std::max(hi[uy], x1);
    }
    // f(begin, end) for the cell index range of each row's span.
    template <typename F>
    void each_span(F&& f) const {
      for (int y = 0; y < h; ++y) {
        const auto uy = static_cast<std::size_t>(y);
        const std::ptrdiff_t row = static_cast<std::ptrdiff_t>(y) * w;
        if (lo[uy] < hi[uy]) f(row + lo[uy], row + hi[uy]);
      }
    }
    void clear_operator() {
      std::fill(wr.begin(), wr.end(), 0.0);
      std::fill(wd.begin(), wd.end(), 0.0);
      std::fill(lam.begin(), lam.end(), 0.0);
    }
    // Diagonal (Σ edge weights + λ) and its inverse (0 on empty cells).
    void finish() {
      const double* pwr = wr.data() + pad;
      const double* pwd = wd.data() + pad;
      const double* plam = lam.data() + pad;
      double* pd = diag.data() + pad;
      double* pinv = inv.data() + pad;
      const std::ptrdiff_t cells = static_cast<std::ptrdiff_t>(n);
      for (std::ptrdiff_t i = 0; i < cells; ++i) {
        const double d = pwr[i] + pwd[i] + plam[i] + pwr[i - 1] + pwd[i - w];
        pd[i] = d;
        pinv[i] = d > 0.0 ? 1.0 / d : 0.0;
      }
    }
  };

  // r = b − A x on a coarse level.
  static void residual(Level& l) {
    const double* wr = l.wr.data() + l.pad;
    const double* wd = l.wd.data() + l.pad;
    const double* d = l.diag.data() + l.pad;
    const double* x = l.x.data() + l.pad;
    const double* b = l.b.data() + l.pad;
    double* r = l.r.data() + l.pad;
    const std::ptrdiff_t w = l.w;
    l.each_span([&](std::ptrdiff_t begin, std::ptrdiff_t end) {
      for (std::ptrdiff_t i = begin; i < end; ++i) {
        r[i] = b[i] - (d[i] * x[i] - wr[i] * x[i + 1] - wr[i - 1] * x[i - 1] - wd[i] * x[i + w] -
                       wd[i - w] * x[i - w]);
      }
    });
  }

  // The first damped-Jacobi sweep from x = 0 (x = ω D⁻¹ b): no zero fill, no residual pass. The
  // padding of x is never written, so it stays 0.
  static void smooth_from_zero(Level& l) {
    const double* inv = l.inv.data() + l.pad;
    const double* b = l.b.data() + l.pad;
    double* x = l.x.data() + l.pad;
    l.each_span([&](std::ptrdiff_t begin, std::ptrdiff_t end) {
      for (std::ptrdiff_t i = begin; i < end; ++i) x[i] = kOmega * inv[i] * b[i];
    });
  }

  // Damped Jacobi: x += ω D⁻¹ (b − A x), `sweeps` times.
  static void smooth(Level& l, int sweeps) {
    const double* inv = l.inv.data() + l.pad;
    const double* r = l.r.data() + l.pad;
    double* x = l.x.data() + l.pad;
    for (int k = 0; k < sweeps; ++k) {
      residual(l);
      l.each_span([&](std::ptrdiff_t begin, std::ptrdiff_t end) {
        for (std::ptrdiff_t i = begin; i < end; ++i) x[i] += kOmega * inv[i] * r[i];
      });
    }
  }

  void cycle(std::size_t k) {
    Level& l = levels_[k];
    smooth_from_zero(l);
    if (k + 1 == levels_.size()) {
      smooth(l, kCoarsestSweeps - 1);
      return;
    }
    residual(l);
    Level& c = levels_[k + 1];
    // Restriction (Pᵀ): each coarse cell sums the residuals of its 2×2 fine cells.
    const double* r = l.r.data() + l.pad;
    double* cb = c.b.data() + c.pad;
    for (int cy = 0; cy < c.h; ++cy) {
      const std::ptrdiff_t f0 = static_cast<std::ptrdiff_t>(2 * cy) * l.w;
      const bool has_y1 = 2 * cy + 1 < l.h;
      double* row = cb + static_cast<std::ptrdiff_t>(cy) * c.w;
      const auto ucy = static_cast<std::size_t>(cy);
      for (int cx = c.lo[ucy]; cx < c.hi[ucy]; ++cx) {
        const std::ptrdiff_t fi = f0 + 2 * cx;
        const bool has_x1 = 2 * cx + 1 < l.w;
        double v = r[fi] + (has_x1 ? r[fi + 1] : 0.0);
        if (has_y1) v += r[fi + l.w] + (has_x1 ? r[fi + l.w + 1] : 0.0);
        row[cx] = v;
      }
    }
    cycle(k + 1);
    // Prolongation (P): piecewise constant.
    const double* cx_ = c.x.data() + c.pad;
    double* x = l.x.data() + l.pad;
    for (int y = 0; y < l.h; ++y) {
      const double* crow = cx_ + static_cast<std::ptrdiff_t>(y / 2) * c.w;
      double* row = x + static_cast<std::ptrdiff_t>(y) * l.w;
      const auto uy = static_cast<std::size_t>(y);
      for (int xx = l.lo[uy]; xx < l.hi[uy]; ++xx) row[xx] += crow[xx / 2];
    }
    smooth(l, 1);
  }

  const Grid& g_;
  int nt_;                   // threads of the fine-level operator
  std::vector<Index> cell_;  // fine index → level-1 cell
  std::vector<Level> levels_;
};

MgSolver::MgSolver(const Grid& g, int threads)
    : impl_(std::make_unique<Impl>(g, threads)), work_(g.n) {}
MgSolver::~MgSolver() = default;
void MgSolver::setup(const System& s) { impl_->setup(s); }
double MgSolver::precondition(const System& s, const double* r, double* z, Padded& work,
                              bool presmoothed) {
  return impl_->precondition(s, r, z, work, presmoothed);
}

// CG preconditioned with the multigrid V-cycle. Same stopping rule as solve_cg.
int solve_cg_mg(const Grid& g, const System& s, MgSolver& mg, const std::vector<double>& b,
                std::vector<double>& x, double tol, int max_iterations, int nt) {
  const Index n = g.n;
  const auto un = static_cast<std::size_t>(n);
  mg.setup(s);
  CgWork& cw = mg.work();
  Padded& p = cw.p;
  Padded& work = cw.work;
  Padded& xp = cw.xp;
  std::vector<double>& r = cw.r;
  std::vector<double>& q = cw.q;
  std::vector<double>& zv = cw.zv;
  std::copy(x.begin(), x.end(), xp.data());
  apply(g, s, xp.data(), q.data(), nt);
  double bb = 0.0;
  double rr = 0.0;
  for (std::size_t i = 0; i < un; ++i) {
    r[i] = b[i] - q[i];
    bb += b[i] * b[i];
    rr += r[i] * r[i];
  }
  if (!std::isfinite(rr) || !std::isfinite(bb)) {
    throw SolverError("integrate_bini: CG met non-finite values in the right-hand side or start");
  }
  const double threshold = tol * tol * bb;
  if (rr <= threshold) return 0;
  double rz = mg.precondition(s, r.data(), zv.data(), work, false);
  std::copy(zv.begin(), zv.end(), p.data());
  int it = 0;
  double* pp = p.data();
  double* xd = x.data();
  double* rd = r.data();
  const double* qd = q.data();
  const double* zd = zv.data();
  const float* inv = s.inv_diag.data();
  while (rr > threshold && it < max_iterations) {
    const double pq = apply(g, s, pp, q.data(), nt);
    if (!(pq > 0.0) || !std::isfinite(pq)) {
      if (pq == 0.0) break;
      throw SolverError("integrate_bini: CG (multigrid) broke down after " + std::to_string(it) +
                        " iterations");
    }
    const double alpha = rz / pq;
    // With the V-cycle's pre-smoothing of the new r (one pass fewer; wasted on the last
    // iteration only).
    double* w0 = work.data();
    rr = block_sums<1>(n, nt, [&](Index i, std::array<double, 1>& acc) {
      xd[i] += alpha * pp[i];
      rd[i] -= alpha * qd[i];
      acc[0] += rd[i] * rd[i];
      w0[i] = MgSolver::kOmega * inv[i] * rd[i];
    })[0];
    ++it;
    if (!std::isfinite(rr)) {
      throw SolverError("integrate_bini: CG (multigrid) diverged after " + std::to_string(it) +
                        " iterations");
    }
    if (rr <= threshold) break;
    const double rz_new = mg.precondition(s, rd, zv.data(), work, true);
    const double beta = rz_new / rz;
    rz = rz_new;
    if (!(rz > 0.0)) break;
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) pp[i] = zd[i] + beta * pp[i];
  }
  return it;
}
}  // namespace e3d::bini_detail
