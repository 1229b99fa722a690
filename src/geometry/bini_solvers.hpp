#pragma once
// The Jacobi- and incomplete-Cholesky-preconditioned CG of integrate_bini
// (BiniPreconditioner::kJacobi, kIncompleteCholesky). Internal to geometry/bini.cpp; see
// bini_system.hpp. The default, multigrid, is in bini_multigrid.hpp.

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseCore>
#include <vector>

#include "geometry/bini_system.hpp"

namespace e3d::bini_detail {

// Jacobi-preconditioned CG on A x = b from the given x (n values, padded: x[−1] and x[n] exist and
// are 0), matrix-free. Stops at ‖r‖ ≤ tol · ‖b‖
// or after max_iterations; returns the iterations. Throws SolverError on a breakdown.
int solve_cg(const Grid& g, const System& s, const std::vector<double>& b, double* x, double tol,
             int max_iterations, int nt);

// The same system assembled as an Eigen sparse matrix (pattern built once, values rewritten per
// outer iteration) for CG preconditioned with incomplete Cholesky.
class IcSolver {
 public:
  explicit IcSolver(const Grid& g);
  // Returns the CG iterations; throws SolverError if the factorization fails or CG diverges.
  int solve(const System& s, const std::vector<double>& b, double* x, double tol,
            int max_iterations);

 private:
  const Grid& g_;
  Eigen::SparseMatrix<double> a_;
  Eigen::ConjugateGradient<
      Eigen::SparseMatrix<double>, Eigen::Lower | Eigen::Upper,
      Eigen::IncompleteCholesky<double, Eigen::Lower, Eigen::NaturalOrdering<int>>>
      cg_;
};

}  // namespace e3d::bini_detail
