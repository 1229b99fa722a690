#pragma once
// The multigrid preconditioner of integrate_bini (BiniPreconditioner::kMultigrid) and the CG that
// uses it. Internal to geometry/bini.cpp; see bini_system.hpp.

#include <cstddef>
#include <memory>
#include <vector>

#include "geometry/bini_system.hpp"
#include "geometry/grid_multigrid.hpp"

namespace e3d::bini_detail {

// Unsmoothed-aggregation multigrid on the pixel grid, as a CG preconditioner. Level 0 is the
// compact foreground system; level 1 aggregates its 2×2 pixels, and from there on the coarse
// levels are geometry/grid_multigrid.hpp's (dense grids; empty cells have diagonal 0 and stay 0).
// V-cycle: 1 damped-Jacobi sweep (ω = 0.8) before and after, 40 on the coarsest level;
// symmetric, so CG can use it.
// The vectors of solve_cg_mg, allocated once per integration rather than once per outer
// iteration (their page faults and zero fills were ~5% of a 512² solve).
struct CgWork {
  Padded p, work, r;
  std::vector<double> q, zv;
  explicit CgWork(Index n) : p(n), work(n), r(n), q(static_cast<std::size_t>(n)), zv(q) {}
};

class MgSolver {
 public:
  MgSolver(const Grid& g, int threads);
  ~MgSolver();
  MgSolver(const MgSolver&) = delete;
  MgSolver& operator=(const MgSolver&) = delete;
  // Builds the coarse operators from the fine system (call after the weights change).
  void setup(const System& s);
  // Damping of the Jacobi smoother.
  static constexpr double kOmega = grid_multigrid::kOmega;
  // z = M⁻¹ r (one V-cycle from zero); returns r · z. r padded; work is scratch.
  double precondition(const System& s, const double* r, double* z, Padded& work);
  CgWork& work() { return work_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  CgWork work_;
};

// CG preconditioned with the multigrid V-cycle, from the given x (padded, as solve_cg's), stopping
// at ‖b − A x‖ ≤ tol · ‖b‖ or after max_iterations; returns the iterations. Calls mg.setup(s). ax,
// when given, is A x for the given x (n values), so that the first residual needs no operator
// application.
int solve_cg_mg(const Grid& g, const System& s, MgSolver& mg, const std::vector<double>& b,
                double* x, double tol, int max_iterations, int nt, const double* ax = nullptr);

}  // namespace e3d::bini_detail
