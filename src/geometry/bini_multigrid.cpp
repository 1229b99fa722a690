#include "geometry/bini_multigrid.hpp"

#include <omp.h>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "geometry/grid_multigrid.hpp"

namespace e3d::bini_detail {

struct MgSolver::Impl {
  // Level 1 aggregates 2×2 pixels of the image grid; the coarse levels and the V-cycle below it
  // are grid_multigrid's (no coarse-correction scaling: with one, the outer reweighting of
  // integrate_bini oscillated, see bench/RESULTS.md "bini"; Jacobi sweeps on the coarsest level,
  // whose matrix is singular where a component has no prior).
  Impl(const Grid& g, int threads)
      : g_(g),
        nt_(threads),
        grids_((g.height + 1) / 2, (g.width + 1) / 2,
               grid_multigrid::CoarseOptions{.threads = threads}) {
    cell_.resize(static_cast<std::size_t>(g.n));
    grid_multigrid::Level& l1 = grids_.first();
    row_begin_.assign(static_cast<std::size_t>(l1.h) + 1, g.n);
    for (Index i = g.n - 1; i >= 0; --i) {
      const int y = g.pixel[static_cast<std::size_t>(i)] / g.width;
      const int x = g.pixel[static_cast<std::size_t>(i)] % g.width;
      cell_[static_cast<std::size_t>(i)] = (y / 2) * l1.w + x / 2;
      l1.cover(y / 2, x / 2, x / 2 + 1);
      row_begin_[static_cast<std::size_t>(y / 2)] = i;
    }
    // Rows without a pixel begin where the next row does.
    for (std::size_t cy = row_begin_.size() - 1; cy-- > 0;) {
      row_begin_[cy] = std::min(row_begin_[cy], row_begin_[cy + 1]);
    }
    row_segment_.resize(row_begin_.size());
    Index widest = 0;
    for (std::size_t cy = 0; cy < row_begin_.size(); ++cy) {
      row_segment_[cy] = segment_of(g, row_begin_[cy]);
      if (cy + 1 < row_begin_.size())
        widest = std::max(widest, row_begin_[cy + 1] - row_begin_[cy]);
    }
    scratch_.assign(static_cast<std::size_t>(std::max(1, threads)),
                    std::vector<double>(static_cast<std::size_t>(widest)));
  }

  // Builds the coarse operators from the fine system (call after the weights change): level 1
  // sums λ over its 2×2 pixels and the fine edges that leave them. By level-1 rows, as the
  // restriction: each row of cells is cleared and summed from its own pixels in index order, so
  // the sums do not depend on the thread count.
  void setup(const System& s) {
    grid_multigrid::Level& l1 = grids_.first();
    double* g1 = l1.at(l1.ground);
    double* wr1 = l1.at(l1.wr);
    double* wd1 = l1.at(l1.wd);
    const Index* cell = cell_.data();
    const Index* rb = row_begin_.data();
    const std::uint8_t* right = g_.has_right.data();
    const std::uint8_t* down_ok = g_.has_down.data();
    const Index* down = g_.down.data();
    const double* lam = s.lambda.data();
    const float* wr = s.wr.data();
    const float* wd = s.wd.data();
    const int rows = l1.h;
    const std::ptrdiff_t w1 = l1.w;
#pragma omp parallel for schedule(static, grid_multigrid::kRowChunk) if (g_.n >= kParallelMin) \
    num_threads(nt_)
    for (int cy = 0; cy < rows; ++cy) {
      const std::ptrdiff_t row = static_cast<std::ptrdiff_t>(cy) * w1;
      std::fill(g1 + row, g1 + row + w1, 0.0);
      std::fill(wr1 + row, wr1 + row + w1, 0.0);
      std::fill(wd1 + row, wd1 + row + w1, 0.0);
      for (Index i = rb[cy]; i < rb[cy + 1]; ++i) {
        const Index c = cell[i];
        g1[c] += lam[i];
        if (right[i] && cell[i + 1] != c) wr1[c] += wr[i];
        if (down_ok[i] && cell[down[i]] != c) wd1[c] += wd[i];
      }
    }
    grids_.build();
  }

  // z = M⁻¹ r (one V-cycle from zero); returns r · z. The fine-level steps are fused into three
  // passes: the restriction to the level-1 cells of the pre-smoothing's residual r − A x, with
  // x = ω D⁻¹ r computed where it is read (stencil_scaled); after the coarse correction, x = ω D⁻¹
  // r plus the prolonged correction; the post-smoothing written straight into z. r is padded.
  double precondition(const System& s, const double* r, double* z, Padded& work) {
    const Index n = g_.n;
    const float* inv = s.inv_diag.data();
    const Index* cell = cell_.data();
    const int nt = nt_;
    double* x = work.data();
    grid_multigrid::Level& l1 = grids_.first();
    double* b1 = l1.at(l1.b);
    // The restriction of the residual, by level-1 rows: each row of cells is cleared and summed
    // from its own pixels in index order, whatever the thread count (the padding stays 0). Each
    // thread computes its rows' A x into its own scratch.
    const Index* rb = row_begin_.data();
    const std::size_t* rs = row_segment_.data();
    const int rows = l1.h;
#pragma omp parallel if (n >= kParallelMin) num_threads(nt)
    {
      double* ax = scratch_[static_cast<std::size_t>(omp_get_thread_num())].data();
#pragma omp for schedule(static, grid_multigrid::kRowChunk)
      for (int cy = 0; cy < rows; ++cy) {
        const Index begin = rb[cy];
        const Index end = rb[cy + 1];
        std::fill(b1 + static_cast<std::ptrdiff_t>(cy) * l1.w,
                  b1 + static_cast<std::ptrdiff_t>(cy + 1) * l1.w, 0.0);
        stencil_scaled(g_, s, r, kOmega, ax, begin, end, rs[cy]);
        for (Index i = begin; i < end; ++i) b1[cell[i]] += r[i] - ax[i - begin];
      }
    }
    grids_.cycle();
    const double* e1 = l1.at(l1.x);
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) x[i] = kOmega * inv[i] * r[i] + e1[cell[i]];
    return block_sums_ranged<1>(
        n, nt, [&](Index begin, Index end, double* ax, std::array<double, 1>& acc) {
          stencil(g_, s, x, ax, begin, end, segment_of(g_, begin));
          acc[0] = smooth_span(x, r, inv, ax, z, kOmega, begin, end);
        })[0];
  }

  static constexpr double kOmega = MgSolver::kOmega;

  const Grid& g_;
  int nt_;                                // threads of the fine-level operator
  std::vector<Index> cell_;               // fine index → level-1 cell
  std::vector<Index> row_begin_;          // first fine index of each level-1 row (h1 + 1 entries)
  std::vector<std::size_t> row_segment_;  // the segment that holds each row_begin_
  std::vector<std::vector<double>> scratch_;  // per thread: A x of one level-1 row's pixels
  grid_multigrid::CoarseGrids grids_;
};

MgSolver::MgSolver(const Grid& g, int threads)
    : impl_(std::make_unique<Impl>(g, threads)), work_(g.n) {}
MgSolver::~MgSolver() = default;
void MgSolver::setup(const System& s) { impl_->setup(s); }
double MgSolver::precondition(const System& s, const double* r, double* z, Padded& work) {
  return impl_->precondition(s, r, z, work);
}

// CG preconditioned with the multigrid V-cycle. Same stopping rule as solve_cg.
int solve_cg_mg(const Grid& g, const System& s, MgSolver& mg, const std::vector<double>& b,
                double* x, double tol, int max_iterations, int nt, const double* ax) {
  const Index n = g.n;
  mg.setup(s);
  CgWork& cw = mg.work();
  Padded& p = cw.p;
  Padded& work = cw.work;
  Padded& rp = cw.r;
  double* rd = rp.data();
  std::vector<double>& q = cw.q;
  std::vector<double>& zv = cw.zv;
  if (ax == nullptr) {
    apply(g, s, x, q.data(), nt);
    ax = q.data();
  }
  const auto start = block_sums<2>(n, nt, [&](Index i, std::array<double, 2>& acc) {
    const auto ui = static_cast<std::size_t>(i);
    rd[i] = b[ui] - ax[i];
    acc[0] += b[ui] * b[ui];
    acc[1] += rd[i] * rd[i];
  });
  const double bb = start[0];
  double rr = start[1];
  if (!std::isfinite(rr) || !std::isfinite(bb)) {
    throw SolverError("integrate_bini: CG met non-finite values in the right-hand side or start");
  }
  const double threshold = tol * tol * bb;
  if (rr <= threshold) return 0;
  double rz = mg.precondition(s, rd, zv.data(), work);
  int it = 0;
  double* pp = p.data();
  {
    const double* z0 = zv.data();
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) pp[i] = z0[i];
  }
  double* xd = x;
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
    rr = block_sums_ranged<1>(n, nt,
                              [&](Index begin, Index end, double*, std::array<double, 1>& acc) {
                                acc[0] = cg_update_span(xd, pp, rd, qd, begin, end, alpha);
                              })[0];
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
}  // namespace e3d::bini_detail
