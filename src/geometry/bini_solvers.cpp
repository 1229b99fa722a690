#include "geometry/bini_solvers.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "core/error.hpp"

namespace e3d::bini_detail {

int solve_cg(const Grid& g, const System& s, const std::vector<double>& b, double* x, double tol,
             int max_iterations, int nt) {
  const Index n = g.n;
  Padded p(n);
  std::vector<double> r(static_cast<std::size_t>(n));
  std::vector<double> q(static_cast<std::size_t>(n));
  const float* inv = s.inv_diag.data();
  double* pp = p.data();

  // r = b − A x
  apply(g, s, x, q.data(), nt);
  const auto start = block_sums<3>(n, nt, [&](Index i, std::array<double, 3>& acc) {
    const auto ui = static_cast<std::size_t>(i);
    const double ri = b[ui] - q[ui];
    r[ui] = ri;
    const double zi = inv[i] * ri;
    pp[i] = zi;
    acc[0] += b[ui] * b[ui];
    acc[1] += ri * ri;
    acc[2] += ri * zi;
  });
  const double bb = start[0];
  double rr = start[1];
  double rz = start[2];
  if (!std::isfinite(rr) || !std::isfinite(bb)) {
    throw SolverError("integrate_bini: CG met non-finite values in the right-hand side or start");
  }
  const double threshold = tol * tol * bb;
  int iterations = 0;
  double* xd = x;
  double* rd = r.data();
  double* qd = q.data();
  while (rr > threshold && iterations < max_iterations) {
    const double pq = apply(g, s, pp, qd, nt);
    if (!(pq > 0.0) || !std::isfinite(pq)) {
      if (pq == 0.0) break;  // p in the null space: nothing left to reduce
      throw SolverError("integrate_bini: CG broke down (p·Ap = " + std::to_string(pq) + ") after " +
                        std::to_string(iterations) + " iterations");
    }
    const double alpha = rz / pq;
    const auto sums = block_sums<2>(n, nt, [&](Index i, std::array<double, 2>& acc) {
      xd[i] += alpha * pp[i];
      const double ri = rd[i] - alpha * qd[i];
      rd[i] = ri;
      acc[0] += ri * ri;
      acc[1] += ri * inv[i] * ri;
    });
    const double rr_new = sums[0];
    const double rz_new = sums[1];
    const double beta = rz_new / rz;
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) pp[i] = inv[i] * rd[i] + beta * pp[i];
    rr = rr_new;
    rz = rz_new;
    ++iterations;
    if (!std::isfinite(rr)) {
      throw SolverError("integrate_bini: CG diverged (non-finite residual) after " +
                        std::to_string(iterations) + " iterations");
    }
    if (rz <= 0.0) break;
  }
  return iterations;
}

IcSolver::IcSolver(const Grid& g) : g_(g), a_(g.n, g.n) {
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

int IcSolver::solve(const System& s, const std::vector<double>& b, double* x, double tol,
                    int max_iterations) {
  // Column i holds rows up(i) < i − 1 < i < i + 1 < down(i), those present, in this order.
  double* v = a_.valuePtr();
  std::size_t k = 0;
  for (Index i = 0; i < g_.n; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    if (g_.has_up[ui]) v[k++] = -s.wd[static_cast<std::size_t>(g_.up[ui])];
    if (g_.has_left[ui]) v[k++] = -s.wr[ui - 1];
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
  Eigen::Map<Eigen::VectorXd> xm(x, g_.n);
  const Eigen::VectorXd guess = xm;
  xm = cg_.solveWithGuess(bm, guess);
  if (!xm.allFinite()) {
    throw SolverError("integrate_bini: CG (incomplete Cholesky) diverged");
  }
  return static_cast<int>(cg_.iterations());
}

}  // namespace e3d::bini_detail
