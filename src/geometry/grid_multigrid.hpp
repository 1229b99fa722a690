#pragma once
// The coarse levels of the unsmoothed-aggregation multigrid that both pixel-grid solvers use as
// their CG preconditioner: integrate_bini (geometry/bini_multigrid.cpp, the bilateral weights of
// the compact foreground) and integrate_residual (geometry/residual_integration.cpp, the
// Laplacian on the change region's bounding box). Each solver keeps its own fine level, and with
// it the restriction to level 1 and the prolongation back; everything from level 1 down is here.
// Not part of the library's interface.
//
// Level l + 1 aggregates 2×2 cells of level l (piecewise-constant prolongation P); its operator
// is the Galerkin PᵀAP, again a weighted 4-neighbour graph Laplacian plus a "ground" diagonal: the
// edges between two aggregates add up, those inside one cancel, the ground (λ, anchor weights,
// edges to fixed Dirichlet cells) adds up. Levels halve until one has at most 64 cells. V-cycle:
// one damped-Jacobi sweep (ω = 0.8) before (from zero, fused with the restriction of its
// residual: no residual array is written) and after the coarse correction, which is scaled by
// coarse_scale; the coarsest level gets coarsest_sweeps Jacobi sweeps or, where its matrix is
// positive definite (every component grounded), an exact dense Cholesky solve.

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cstddef>
#include <vector>

namespace e3d::grid_multigrid {

constexpr double kOmega = 0.8;  // damping of the Jacobi smoother, fine level included

// A dense coarse grid. Every array holds h·w cells plus `pad` = w + 1 zeros before and after, so
// that the 5-point stencil needs no bounds test: the right weight of the last column and the down
// weight of the last row are 0 by construction (no edge leaves the grid), and the neighbours
// outside the grid are padding zeros.
struct Level {
  int h = 0;
  int w = 0;
  std::size_t n = 0;
  std::ptrdiff_t pad = 0;
  // r is the Jacobi sweeps' second buffer: a sweep writes the new x there and swaps the two (read
  // x through at(x) after a cycle, not through a pointer taken before it).
  std::vector<double> wr, wd, ground, diag, inv, x, b, r;
  // Per row, the columns [lo, hi) that hold every cell with a fine cell below it (lo = hi: none).
  // The cycle works on these spans only: the cells outside keep x = r = b = 0 (never written).
  // At 512² Cao et al.'s owl covers 41% of the image.
  std::vector<int> lo, hi;
  Level(int height, int width);
  double* at(std::vector<double>& v) { return v.data() + pad; }
  [[nodiscard]] const double* at(const std::vector<double>& v) const { return v.data() + pad; }
  // Marks the cells [x0, x1) of row y as covered.
  void cover(int y, int x0, int x1);
  // Zeroes wr, wd and ground (before a caller accumulates level 1's operator again).
  void clear_operator();
};

enum class Coarsest {
  kJacobiSweeps,  // any operator, singular ones (ungrounded components) included
  kCholesky,      // exact; needs every component of the coarsest level grounded
};

struct CoarseOptions {
  double coarse_scale = 1.0;  // factor on each coarse correction (the same at every level)
  Coarsest coarsest = Coarsest::kJacobiSweeps;
  int coarsest_sweeps = 40;
  // Threads of the cycle's loops on levels of at least kParallelCells cells. Every loop writes
  // each cell from its own inputs only (Jacobi, residual, the restriction's fixed 2×2 sums), so
  // the result does not depend on the count.
  int threads = 1;
};

constexpr std::size_t kParallelCells = 8192;
// Rows per thread chunk, interleaved: a foreground covers its rows unevenly, halves would not
// balance. (Also the chunk of integrate_bini's restriction to level 1.)
constexpr int kRowChunk = 8;

class CoarseGrids {
 public:
  // Level 1 is h1×w1; the coarser ones follow.
  CoarseGrids(int h1, int w1, const CoarseOptions& options);
  Level& first() { return levels_.front(); }
  // After the caller wrote level 1's wr, wd, ground and its spans: the coarser operators and
  // spans, every level's diagonal, and with kCholesky the coarsest level's factorization. Throws
  // SolverError when that level is not positive definite.
  void build();
  // One V-cycle from x = 0 on level 1: reads first().b, writes first().x.
  void cycle() { cycle(0); }

 private:
  void cycle(std::size_t k);
  void factor_coarsest();
  CoarseOptions options_;
  std::vector<Level> levels_;
  std::vector<std::ptrdiff_t> coarse_cells_;  // kCholesky: the coarsest level's non-empty cells
  Eigen::LLT<Eigen::MatrixXd> coarse_llt_;
};

}  // namespace e3d::grid_multigrid
