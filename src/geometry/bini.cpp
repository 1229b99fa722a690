#include "geometry/bini.hpp"

#include <omp.h>
#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseCore>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "core/error.hpp"

namespace e3d {
namespace {

using Index = std::int32_t;

// Below this many unknowns the loops run on one thread: an OpenMP barrier per loop costs more
// than the loop, badly so when the cores are shared with other work (spinning threads).
constexpr Index kParallelMin = 32768;

// The pixel-grid system: foreground pixels in row-major order, index i. Left and right
// neighbours are i − 1 and i + 1 when present (vectors are padded by one element at each end so
// that the stencil needs no branch); up and down are explicit (self when missing, with weight 0).
struct Grid {
  int height = 0;
  int width = 0;
  Index n = 0;
  std::vector<Index> pixel;  // i → y·W + x
  std::vector<Index> up, down;
  std::vector<std::uint8_t> has_left, has_right, has_up, has_down;
  std::vector<Index> component;  // 4-connected component label
};

void check_layer(const Image& image, const char* name, int height, int width) {
  if (image.height() != height || image.width() != width || image.channels() != 1) {
    throw InputError("integrate_bini: the " + std::string(name) + " is " +
                     std::to_string(image.height()) + "×" + std::to_string(image.width()) + "×" +
                     std::to_string(image.channels()) + ", expected " + std::to_string(height) +
                     "×" + std::to_string(width) + "×1 (the size of the normal map)");
  }
}

void check_positive(double value, const char* name) {
  if (!std::isfinite(value) || value <= 0.0) {
    throw InputError("integrate_bini: option " + std::string(name) + " = " + std::to_string(value) +
                     " must be positive and finite");
  }
}

double sigmoid(double t) { return 1.0 / (1.0 + std::exp(-t)); }

// Padded vector: data()[-1] and data()[n] exist and stay 0.
struct Padded {
  std::vector<double> storage;
  explicit Padded(Index n) : storage(static_cast<std::size_t>(n) + 2, 0.0) {}
  double* data() { return storage.data() + 1; }
  [[nodiscard]] const double* data() const { return storage.data() + 1; }
};

// The matrix entries are stored in single precision: the CG loops are bound by memory traffic,
// and rounding the weights (sigmoids in (0, 1)) to 24 bits changes the system by ~1e−7 relative,
// far below the 1e−3 CG tolerance. Vectors, targets and the energy stay in double.
struct System {
  // Edge to the right neighbour and to the one below: weight (and, in gr/gd, weighted target).
  std::vector<float> wr, wd;
  std::vector<double> gr, gd;
  // Copies of the left and up edge weights of each pixel (wl[i] = wr[i − 1], wu[i] = wd[up[i]]).
  std::vector<float> wl, wu;
  std::vector<double> diag, lambda;  // diag = Σ weights + λ, exactly (for the assembled matrix)
  std::vector<float> inv_diag;       // Jacobi preconditioner and smoother
  std::vector<float> lambda_f;       // λ for the matrix-free operator
};

// q = A p, returns p · q. Written as Σ_j w_ij (p_i − p_j) + λ_i p_i rather than with a stored
// diagonal, so that A keeps the graph Laplacian's exact null space (constants, where λ = 0) with
// single-precision weights: a rounded diagonal could make A slightly indefinite.
// Raw pointers to the operator's arrays, so that the stencil loops do not reload them through the
// vectors (the compiler cannot rule out that the written vector aliases them).
struct Stencil {
  const float* wr;
  const float* wl;
  const float* wd;
  const float* wu;
  const float* lam;
  const Index* up;
  const Index* down;
  Stencil(const Grid& g, const System& s)
      : wr(s.wr.data()),
        wl(s.wl.data()),
        wd(s.wd.data()),
        wu(s.wu.data()),
        lam(s.lambda_f.data()),
        up(g.up.data()),
        down(g.down.data()) {}
  // (A p)_i.
  [[nodiscard]] double at(const double* p, Index i) const {
    const double pi = p[i];
    return static_cast<double>(lam[i]) * pi + wr[i] * (pi - p[i + 1]) + wl[i] * (pi - p[i - 1]) +
           wd[i] * (pi - p[down[i]]) + wu[i] * (pi - p[up[i]]);
  }
};

double apply(const Grid& g, const System& s, const double* p, double* q, int nt) {
  const Index n = g.n;
  const Stencil a(g, s);
  double pq = 0.0;
#pragma omp parallel for schedule(static) reduction(+ : pq) if (n >= kParallelMin) num_threads(nt)
  for (Index i = 0; i < n; ++i) {
    const double v = a.at(p, i);
    q[i] = v;
    pq += p[i] * v;
  }
  return pq;
}

struct CgOutcome {
  int iterations = 0;
};

// Jacobi-preconditioned CG on A x = b from the given x. Stops at ‖r‖ ≤ tol · ‖b‖.
CgOutcome solve_cg(const Grid& g, const System& s, const std::vector<double>& b,
                   std::vector<double>& x, double tol, int max_iterations, int nt) {
  const Index n = g.n;
  Padded p(n);
  std::vector<double> r(static_cast<std::size_t>(n));
  std::vector<double> q(static_cast<std::size_t>(n));
  const float* inv = s.inv_diag.data();
  double* pp = p.data();

  // r = b − A x
  Padded xp(n);
  std::copy(x.begin(), x.end(), xp.data());
  apply(g, s, xp.data(), q.data(), nt);
  double bb = 0.0;
  double rr = 0.0;
  double rz = 0.0;
#pragma omp parallel for schedule(static) reduction(+ : bb, rr, rz) if (n >= kParallelMin) num_threads(nt)
  for (Index i = 0; i < n; ++i) {
    const double ri = b[static_cast<std::size_t>(i)] - q[static_cast<std::size_t>(i)];
    r[static_cast<std::size_t>(i)] = ri;
    const double zi = inv[i] * ri;
    pp[i] = zi;
    bb += b[static_cast<std::size_t>(i)] * b[static_cast<std::size_t>(i)];
    rr += ri * ri;
    rz += ri * zi;
  }
  if (!std::isfinite(rr) || !std::isfinite(bb)) {
    throw SolverError("integrate_bini: CG met non-finite values in the right-hand side or start");
  }
  const double threshold = tol * tol * bb;
  CgOutcome out;
  double* xd = x.data();
  double* rd = r.data();
  double* qd = q.data();
  while (rr > threshold && out.iterations < max_iterations) {
    const double pq = apply(g, s, pp, qd, nt);
    if (!(pq > 0.0) || !std::isfinite(pq)) {
      if (pq == 0.0) break;  // p in the null space: nothing left to reduce
      throw SolverError("integrate_bini: CG broke down (p·Ap = " + std::to_string(pq) + ") after " +
                        std::to_string(out.iterations) + " iterations");
    }
    const double alpha = rz / pq;
    double rr_new = 0.0;
    double rz_new = 0.0;
#pragma omp parallel for schedule(static) reduction(+ : rr_new, rz_new) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) {
      xd[i] += alpha * pp[i];
      const double ri = rd[i] - alpha * qd[i];
      rd[i] = ri;
      rr_new += ri * ri;
      rz_new += ri * inv[i] * ri;
    }
    const double beta = rz_new / rz;
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) pp[i] = inv[i] * rd[i] + beta * pp[i];
    rr = rr_new;
    rz = rz_new;
    ++out.iterations;
    if (!std::isfinite(rr)) {
      throw SolverError("integrate_bini: CG diverged (non-finite residual) after " +
                        std::to_string(out.iterations) + " iterations");
    }
    if (rz <= 0.0) break;
  }
  return out;
}

// The same system assembled as an Eigen sparse matrix (pattern built once, values rewritten per
// outer iteration) for CG preconditioned with incomplete Cholesky.
class IcSolver {
 public:
  explicit IcSolver(const Grid& g) : g_(g), a_(g.n, g.n) {
    std::vector<Eigen::Triplet<double>> t;
    t.reserve(static_cast<std::size_t>(g.n) * 5);
    for (Index i = 0; i < g.n; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      t.emplace_back(i, i, 1.0);
      if (g.has_right[ui]) {
        t.emplace_back(i, i + 1, -1.0);
        t.emplace_back(i + 1, i, -1.0);
      }
      if (g.has_down[ui]) {
        t.emplace_back(i, g.down[ui], -1.0);
        t.emplace_back(g.down[ui], i, -1.0);
      }
    }
    a_.setFromTriplets(t.begin(), t.end());
    a_.makeCompressed();
  }

  int solve(const System& s, const std::vector<double>& b, std::vector<double>& x, double tol,
            int max_iterations) {
    // Column i holds rows up(i) < i − 1 < i < i + 1 < down(i), those present, in this order.
    double* v = a_.valuePtr();
    std::size_t k = 0;
    for (Index i = 0; i < g_.n; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      if (g_.has_up[ui]) v[k++] = -s.wu[ui];
      if (g_.has_left[ui]) v[k++] = -s.wl[ui];
      v[k++] = s.diag[ui];
      if (g_.has_right[ui]) v[k++] = -s.wr[ui];
      if (g_.has_down[ui]) v[k++] = -s.wd[ui];
    }
    cg_.setTolerance(tol);
    cg_.setMaxIterations(max_iterations);
    cg_.compute(a_);
    if (cg_.info() != Eigen::Success) {
      throw SolverError("integrate_bini: the incomplete Cholesky factorization failed");
    }
    const Eigen::Map<const Eigen::VectorXd> bm(b.data(), g_.n);
    Eigen::Map<Eigen::VectorXd> xm(x.data(), g_.n);
    const Eigen::VectorXd guess = xm;
    xm = cg_.solveWithGuess(bm, guess);
    if (!xm.allFinite()) {
      throw SolverError("integrate_bini: CG (incomplete Cholesky) diverged");
    }
    return static_cast<int>(cg_.iterations());
  }

 private:
  const Grid& g_;
  Eigen::SparseMatrix<double> a_;
  Eigen::ConjugateGradient<
      Eigen::SparseMatrix<double>, Eigen::Lower | Eigen::Upper,
      Eigen::IncompleteCholesky<double, Eigen::Lower, Eigen::NaturalOrdering<int>>>
      cg_;
};

// Unsmoothed-aggregation multigrid on the pixel grid, as a CG preconditioner: level l + 1
// aggregates 2×2 cells of level l (piecewise-constant prolongation P), and its operator is the
// Galerkin P^T A P, which is again a weighted 4-neighbour graph Laplacian plus a diagonal: the
// edge weights crossing between two aggregates add up, those inside one cancel, λ adds up.
// Level 0 is the compact foreground system; coarser levels are dense grids (empty cells have
// diagonal 0 and stay 0). V-cycle: 1 damped-Jacobi sweep (ω = 0.8) before and after, 40 on the
// coarsest level; symmetric, so CG can use it.
class MgSolver {
 public:
  MgSolver(const Grid& g, int threads) : g_(g), nt_(threads) {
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
  // passes: pre-smoothing from zero (x = ω D⁻¹ r), its residual restricted to the level-1 cells,
  // the coarse correction, and the post-smoothing written straight into z.
  double precondition(const System& s, const double* r, double* z, Padded& work) {
    const Index n = g_.n;
    const float* inv = s.inv_diag.data();
    const Stencil a(g_, s);
    const Index* cell = cell_.data();
    const int nt = nt_;
    double* x = work.data();
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) x[i] = kOmega * inv[i] * r[i];
    Level& l1 = levels_[0];
    double* b1 = l1.b.data() + l1.pad;
    std::fill(l1.b.begin(), l1.b.end(), 0.0);
    for (Index i = 0; i < n; ++i) b1[cell[i]] += r[i] - a.at(x, i);
    cycle(0);
    const double* e1 = l1.x.data() + l1.pad;
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) x[i] += e1[cell[i]];
    double rz = 0.0;
#pragma omp parallel for schedule(static) reduction(+ : rz) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) {
      const double zi = x[i] + kOmega * inv[i] * (r[i] - a.at(x, i));
      z[i] = zi;
      rz += r[i] * zi;
    }
    return rz;
  }

 private:
  static constexpr int kCoarsestSweeps = 40;
  static constexpr double kOmega = 0.8;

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
    Level(int height, int width)
        : h(height),
          w(width),
          n(static_cast<std::size_t>(height) * static_cast<std::size_t>(width)),
          pad(width + 1) {
      const std::size_t size = n + 2 * static_cast<std::size_t>(pad);
      for (auto* v : {&wr, &wd, &lam, &diag, &inv, &x, &b, &r}) v->assign(size, 0.0);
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
    const std::ptrdiff_t cells = static_cast<std::ptrdiff_t>(l.n);
    for (std::ptrdiff_t i = 0; i < cells; ++i) {
      r[i] = b[i] - (d[i] * x[i] - wr[i] * x[i + 1] - wr[i - 1] * x[i - 1] - wd[i] * x[i + w] -
                     wd[i - w] * x[i - w]);
    }
  }

  // Damped Jacobi: x += ω D⁻¹ (b − A x), `sweeps` times.
  static void smooth(Level& l, int sweeps) {
    const double* inv = l.inv.data() + l.pad;
    const double* r = l.r.data() + l.pad;
    double* x = l.x.data() + l.pad;
    const std::ptrdiff_t cells = static_cast<std::ptrdiff_t>(l.n);
    for (int k = 0; k < sweeps; ++k) {
      residual(l);
      for (std::ptrdiff_t i = 0; i < cells; ++i) x[i] += kOmega * inv[i] * r[i];
    }
  }

  void cycle(std::size_t k) {
    Level& l = levels_[k];
    std::fill(l.x.begin(), l.x.end(), 0.0);
    if (k + 1 == levels_.size()) {
      smooth(l, kCoarsestSweeps);
      return;
    }
    smooth(l, 1);
    residual(l);
    Level& c = levels_[k + 1];
    // Restriction (Pᵀ): each coarse cell sums the residuals of its 2×2 fine cells.
    const double* r = l.r.data() + l.pad;
    double* cb = c.b.data() + c.pad;
    for (int cy = 0; cy < c.h; ++cy) {
      const std::ptrdiff_t f0 = static_cast<std::ptrdiff_t>(2 * cy) * l.w;
      const bool has_y1 = 2 * cy + 1 < l.h;
      double* row = cb + static_cast<std::ptrdiff_t>(cy) * c.w;
      for (int cx = 0; cx < c.w; ++cx) {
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
      for (int xx = 0; xx < l.w; ++xx) row[xx] += crow[xx / 2];
    }
    smooth(l, 1);
  }

  const Grid& g_;
  int nt_;                   // threads of the fine-level operator
  std::vector<Index> cell_;  // fine index → level-1 cell
  std::vector<Level> levels_;
};

// CG preconditioned with the multigrid V-cycle. Same stopping rule as solve_cg.
int solve_cg_mg(const Grid& g, const System& s, MgSolver& mg, const std::vector<double>& b,
                std::vector<double>& x, double tol, int max_iterations, int nt) {
  const Index n = g.n;
  const auto un = static_cast<std::size_t>(n);
  mg.setup(s);
  Padded p(n), work(n), xp(n);
  std::vector<double> r(un), q(un), zv(un);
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
  double rz = mg.precondition(s, r.data(), zv.data(), work);
  std::copy(zv.begin(), zv.end(), p.data());
  int it = 0;
  double* pp = p.data();
  double* xd = x.data();
  double* rd = r.data();
  const double* qd = q.data();
  const double* zd = zv.data();
  while (rr > threshold && it < max_iterations) {
    const double pq = apply(g, s, pp, q.data(), nt);
    if (!(pq > 0.0) || !std::isfinite(pq)) {
      if (pq == 0.0) break;
      throw SolverError("integrate_bini: CG (multigrid) broke down after " + std::to_string(it) +
                        " iterations");
    }
    const double alpha = rz / pq;
    rr = 0.0;
#pragma omp parallel for schedule(static) reduction(+ : rr) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) {
      xd[i] += alpha * pp[i];
      rd[i] -= alpha * qd[i];
      rr += rd[i] * rd[i];
    }
    ++it;
    if (!std::isfinite(rr)) {
      throw SolverError("integrate_bini: CG (multigrid) diverged after " + std::to_string(it) +
                        " iterations");
    }
    if (rr <= threshold) break;
    const double rz_new = mg.precondition(s, rd, zv.data(), work);
    const double beta = rz_new / rz;
    rz = rz_new;
    if (!(rz > 0.0)) break;
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) pp[i] = zd[i] + beta * pp[i];
  }
  return it;
}

}  // namespace

BiniResult integrate_bini(const BiniInput& input, const BiniOptions& options) {
  check_positive(options.pixel_size, "pixel_size");
  check_positive(options.k, "k");
  check_positive(options.cg_tolerance, "cg_tolerance");
  check_positive(options.outer_tolerance, "outer_tolerance");
  check_positive(options.min_normal_z, "min_normal_z");
  if (options.min_normal_z > 1.0) {
    throw InputError("integrate_bini: option min_normal_z must not exceed 1");
  }
  if (options.max_outer_iterations < 1 || options.max_cg_iterations < 1) {
    throw InputError("integrate_bini: max_outer_iterations and max_cg_iterations must be ≥ 1");
  }
  if (!std::isfinite(options.lambda1) || options.lambda1 < 0.0 || !std::isfinite(options.lambda2) ||
      options.lambda2 < 0.0) {
    throw InputError("integrate_bini: λ1 and λ2 must be finite and ≥ 0");
  }
  const Image& normals = input.normals;
  if (normals.empty() || normals.channels() != 3) {
    throw InputError("integrate_bini: the normal map must be a non-empty H×W×3 image");
  }
  const int height = normals.height();
  const int width = normals.width();
  check_layer(input.mask, "foreground mask", height, width);
  const bool has_prior = !input.prior_depth.empty();
  if (has_prior) check_layer(input.prior_depth, "prior depth", height, width);
  if (!input.prior_mask.empty()) {
    if (!has_prior)
      throw InputError("integrate_bini: a prior mask was given without a prior depth");
    check_layer(input.prior_mask, "prior mask", height, width);
  }
  if (!input.kept_mask.empty()) {
    if (!has_prior) throw InputError("integrate_bini: a kept mask was given without a prior depth");
    check_layer(input.kept_mask, "kept mask", height, width);
  }

  // ---- Grid: foreground pixels, neighbours, components.
  Grid g;
  g.height = height;
  g.width = width;
  const std::size_t npix = static_cast<std::size_t>(height) * static_cast<std::size_t>(width);
  std::vector<Index> index_of(npix, -1);
  for (std::size_t p = 0; p < npix; ++p) {
    if (input.mask.data()[p] > 0.5f) {
      index_of[p] = static_cast<Index>(g.pixel.size());
      g.pixel.push_back(static_cast<Index>(p));
    }
  }
  g.n = static_cast<Index>(g.pixel.size());
  if (g.n == 0) {
    throw InputError("integrate_bini: the foreground mask has no pixel (all background)");
  }
  const Index n = g.n;
  const auto un = static_cast<std::size_t>(n);
  const int nt = options.threads > 0 ? options.threads : omp_get_max_threads();
  g.up.resize(un);
  g.down.resize(un);
  g.has_left.resize(un);
  g.has_right.resize(un);
  g.has_up.resize(un);
  g.has_down.resize(un);
  for (Index i = 0; i < n; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    const int y = g.pixel[ui] / width;
    const int x = g.pixel[ui] % width;
    const auto at = [&](int yy, int xx) {
      return index_of[static_cast<std::size_t>(yy) * static_cast<std::size_t>(width) +
                      static_cast<std::size_t>(xx)];
    };
    g.has_left[ui] = x > 0 && at(y, x - 1) >= 0;
    g.has_right[ui] = x + 1 < width && at(y, x + 1) >= 0;
    const Index u = y > 0 ? at(y - 1, x) : -1;
    const Index d = y + 1 < height ? at(y + 1, x) : -1;
    g.has_up[ui] = u >= 0;
    g.has_down[ui] = d >= 0;
    g.up[ui] = u >= 0 ? u : i;
    g.down[ui] = d >= 0 ? d : i;
  }
  g.component.assign(un, -1);
  Index components = 0;
  {
    std::vector<Index> stack;
    for (Index s = 0; s < n; ++s) {
      if (g.component[static_cast<std::size_t>(s)] >= 0) continue;
      g.component[static_cast<std::size_t>(s)] = components;
      stack.push_back(s);
      while (!stack.empty()) {
        const Index i = stack.back();
        stack.pop_back();
        const auto ui = static_cast<std::size_t>(i);
        const Index nb[4] = {g.has_left[ui] ? i - 1 : -1, g.has_right[ui] ? i + 1 : -1,
                             g.has_up[ui] ? g.up[ui] : -1, g.has_down[ui] ? g.down[ui] : -1};
        for (const Index j : nb) {
          if (j >= 0 && g.component[static_cast<std::size_t>(j)] < 0) {
            g.component[static_cast<std::size_t>(j)] = components;
            stack.push_back(j);
          }
        }
      }
      ++components;
    }
  }

  // ---- Per-pixel targets (pixel units) and prior. The one place where world units come in.
  std::vector<double> gu(un), gv(un), prior(un, 0.0), sq(un, 1.0);
  System s;
  s.lambda.assign(un, 0.0);
  for (Index i = 0; i < n; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    const auto p = static_cast<std::size_t>(g.pixel[ui]);
    const float* nv = normals.data().data() + 3 * p;
    const double nx = nv[0];
    const double ny = nv[1];
    const double nz = nv[2];
    const double len = std::sqrt(nx * nx + ny * ny + nz * nz);
    if (!std::isfinite(len) || len < 1e-6) {
      const int y = static_cast<int>(p) / width;
      const int x = static_cast<int>(p) % width;
      throw InputError("integrate_bini: the normal at pixel (x " + std::to_string(x) + ", y " +
                       std::to_string(y) + ") is " + (std::isfinite(len) ? "zero" : "not finite") +
                       "; every foreground pixel needs a unit normal");
    }
    const double z = std::max(nz / len, options.min_normal_z);
    gu[ui] = (nx / len) / z;
    gv[ui] = -(ny / len) / z;
    if (options.scale_by_normal_z) sq[ui] = z * z;
    if (has_prior) {
      const float d = input.prior_depth.data()[p];
      const bool valid =
          std::isfinite(d) && (input.prior_mask.empty() || input.prior_mask.data()[p] > 0.5f);
      if (valid) {
        prior[ui] = static_cast<double>(d) / options.pixel_size;
        double lam = options.lambda1;
        if (!input.kept_mask.empty() && input.kept_mask.data()[p] > 0.5f) lam += options.lambda2;
        s.lambda[ui] = lam;
      }
    }
  }
  // The prior enters relative to its mean (added back at the end): the energy does not change,
  // but ‖b‖, and with it what the relative CG tolerance means, no longer depends on how far the
  // surface is from the camera.
  double prior_shift = 0.0;
  {
    double sum = 0.0;
    double count = 0.0;
    for (std::size_t i = 0; i < un; ++i) {
      if (s.lambda[i] > 0.0) {
        sum += prior[i];
        count += 1.0;
      }
    }
    if (count > 0.0) prior_shift = sum / count;
    for (std::size_t i = 0; i < un; ++i) {
      if (s.lambda[i] > 0.0) prior[i] -= prior_shift;
    }
  }
  // Components without any prior weight get the mean-zero gauge at the end.
  std::vector<std::uint8_t> anchored(static_cast<std::size_t>(components), 0);
  for (Index i = 0; i < n; ++i) {
    if (s.lambda[static_cast<std::size_t>(i)] > 0.0) {
      anchored[static_cast<std::size_t>(g.component[static_cast<std::size_t>(i)])] = 1;
    }
  }

  // ---- Weights, system, energy.
  std::vector<double> wu_w(un, 0.5), wv_w(un, 0.5);
  s.wr.assign(un, 0.0f);
  s.gr.assign(un, 0.0);
  s.wd.assign(un, 0.0f);
  s.gd.assign(un, 0.0);
  s.wl.assign(un, 0.0f);
  s.wu.assign(un, 0.0f);
  s.diag.assign(un, 0.0);
  s.inv_diag.assign(un, 0.0f);
  s.lambda_f.resize(un);
  for (std::size_t i = 0; i < un; ++i) s.lambda_f[i] = static_cast<float>(s.lambda[i]);
  std::vector<double> b(un, 0.0);

  const auto build = [&] {
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      if (g.has_right[ui]) {
        const double a = wu_w[ui] * sq[ui];
        const double c = (1.0 - wu_w[ui + 1]) * sq[ui + 1];
        s.wr[ui] = static_cast<float>(a + c);
        s.gr[ui] = a * gu[ui] + c * gu[ui + 1];
      } else {
        s.wr[ui] = 0.0f;
        s.gr[ui] = 0.0;
      }
      if (g.has_down[ui]) {
        const auto j = static_cast<std::size_t>(g.down[ui]);
        const double a = wv_w[ui] * sq[ui];
        const double c = (1.0 - wv_w[j]) * sq[j];
        s.wd[ui] = static_cast<float>(a + c);
        s.gd[ui] = a * gv[ui] + c * gv[j];
      } else {
        s.wd[ui] = 0.0f;
        s.gd[ui] = 0.0;
      }
    }
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      const double wl = g.has_left[ui] ? s.wr[ui - 1] : 0.0;
      const double gl = g.has_left[ui] ? s.gr[ui - 1] : 0.0;
      const auto u = static_cast<std::size_t>(g.up[ui]);
      const double wu = g.has_up[ui] ? s.wd[u] : 0.0;
      const double gup = g.has_up[ui] ? s.gd[u] : 0.0;
      s.wl[ui] = static_cast<float>(wl);
      s.wu[ui] = static_cast<float>(wu);
      const double d = static_cast<double>(s.wr[ui]) + wl + s.wd[ui] + wu + s.lambda[ui];
      s.diag[ui] = d;
      s.inv_diag[ui] = d > 0.0 ? static_cast<float>(1.0 / d) : 0.0f;
      b[ui] = s.lambda[ui] * prior[ui] + gl - s.gr[ui] + gup - s.gd[ui];
    }
  };

  std::vector<double> z(un, 0.0);
  if (has_prior) {
    for (std::size_t i = 0; i < un; ++i) {
      if (s.lambda[i] > 0.0) z[i] = prior[i];
    }
  }

  const auto energy = [&] {
    double e = 0.0;
#pragma omp parallel for schedule(static) reduction(+ : e) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      double t = 0.0;
      if (g.has_right[ui]) {
        const double r = z[ui + 1] - z[ui] - gu[ui];
        t += wu_w[ui] * r * r;
      }
      if (g.has_left[ui]) {
        const double r = z[ui] - z[ui - 1] - gu[ui];
        t += (1.0 - wu_w[ui]) * r * r;
      }
      if (g.has_down[ui]) {
        const double r = z[static_cast<std::size_t>(g.down[ui])] - z[ui] - gv[ui];
        t += wv_w[ui] * r * r;
      }
      if (g.has_up[ui]) {
        const double r = z[ui] - z[static_cast<std::size_t>(g.up[ui])] - gv[ui];
        t += (1.0 - wv_w[ui]) * r * r;
      }
      const double dz = z[ui] - prior[ui];
      e += sq[ui] * t + s.lambda[ui] * dz * dz;
    }
    return e;
  };

  const auto update_weights = [&] {
    const double k = options.k;
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      const double fu = g.has_right[ui] ? z[ui + 1] - z[ui] : 0.0;
      const double bu = g.has_left[ui] ? z[ui] - z[ui - 1] : 0.0;
      const double fv = g.has_down[ui] ? z[static_cast<std::size_t>(g.down[ui])] - z[ui] : 0.0;
      const double bv = g.has_up[ui] ? z[ui] - z[static_cast<std::size_t>(g.up[ui])] : 0.0;
      wu_w[ui] = sigmoid(k * sq[ui] * (bu * bu - fu * fu));
      wv_w[ui] = sigmoid(k * sq[ui] * (bv * bv - fv * fv));
    }
  };

  BiniResult result;
  result.unknowns = static_cast<int>(n);
  double e_prev = energy();
  result.energy.push_back(e_prev);
  double last_change = std::numeric_limits<double>::infinity();
  std::unique_ptr<IcSolver> ic;
  std::unique_ptr<MgSolver> mg;
  if (options.preconditioner == BiniPreconditioner::kIncompleteCholesky) {
    ic = std::make_unique<IcSolver>(g);
  } else if (options.preconditioner == BiniPreconditioner::kMultigrid) {
    mg = std::make_unique<MgSolver>(g, nt);
  }
  for (int it = 1; it <= options.max_outer_iterations; ++it) {
    build();
    CgOutcome cg;
    if (ic) {
      cg.iterations = ic->solve(s, b, z, options.cg_tolerance, options.max_cg_iterations);
    } else if (mg) {
      cg.iterations =
          solve_cg_mg(g, s, *mg, b, z, options.cg_tolerance, options.max_cg_iterations, nt);
    } else {
      cg = solve_cg(g, s, b, z, options.cg_tolerance, options.max_cg_iterations, nt);
    }
    result.cg_iterations += cg.iterations;
    update_weights();
    const double e = energy();
    if (!std::isfinite(e)) {
      throw SolverError("integrate_bini: the energy became non-finite at outer iteration " +
                        std::to_string(it));
    }
    result.energy.push_back(e);
    result.outer_iterations = it;
    if (options.progress) options.progress(it, e, cg.iterations);
    const double change = std::abs(e - e_prev);
    last_change = e_prev > 0.0 ? change / e_prev : (change > 0.0 ? 1.0 : 0.0);
    e_prev = e;
    if (last_change < options.outer_tolerance) {
      result.converged = true;
      break;
    }
  }
  if (!result.converged && options.throw_on_max_iterations) {
    throw SolverError(
        "integrate_bini: no convergence after " + std::to_string(result.outer_iterations) +
        " outer iterations (" + std::to_string(result.cg_iterations) +
        " CG iterations); last relative energy change " + std::to_string(last_change) +
        " > tolerance " + std::to_string(options.outer_tolerance));
  }

  // ---- Gauge: mean zero on components without a prior.
  {
    std::vector<double> sum(static_cast<std::size_t>(components), 0.0);
    std::vector<double> count(static_cast<std::size_t>(components), 0.0);
    for (std::size_t i = 0; i < un; ++i) {
      const auto c = static_cast<std::size_t>(g.component[i]);
      sum[c] += z[i];
      count[c] += 1.0;
    }
    for (std::size_t i = 0; i < un; ++i) {
      const auto c = static_cast<std::size_t>(g.component[i]);
      z[i] = anchored[c] ? z[i] + prior_shift : z[i] - sum[c] / count[c];
    }
  }

  // ---- Output: the one place where pixel units go back to world units.
  result.depth = Image(height, width, 1, std::numeric_limits<float>::infinity());
  result.w_u = Image(height, width, 1, 0.5f);
  result.w_v = Image(height, width, 1, 0.5f);
  for (std::size_t i = 0; i < un; ++i) {
    const auto p = static_cast<std::size_t>(g.pixel[i]);
    result.depth.data()[p] = static_cast<float>(z[i] * options.pixel_size);
    result.w_u.data()[p] = static_cast<float>(wu_w[i]);
    result.w_v.data()[p] = static_cast<float>(wv_w[i]);
  }
  return result;
}

}  // namespace e3d
