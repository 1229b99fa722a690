#include "geometry/grid_multigrid.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstddef>
#include <random>
#include <vector>

namespace e3d::grid_multigrid {
namespace {

// Level 1 of an h×w grid with random edge weights in [0.1, 1] (none leaving the grid) and a
// ground of `ground` on every cell; all cells covered.
void fill_level1(Level& l, double ground, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> weight(0.1, 1.0);
  l.clear_operator();
  for (int y = 0; y < l.h; ++y) {
    l.cover(y, 0, l.w);
    for (int x = 0; x < l.w; ++x) {
      const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(y) * l.w + x;
      l.at(l.ground)[i] = ground;
      if (x + 1 < l.w) l.at(l.wr)[i] = weight(rng);
      if (y + 1 < l.h) l.at(l.wd)[i] = weight(rng);
    }
  }
}

// The level's matrix, assembled densely from its arrays (an independent reading of the stencil).
Eigen::MatrixXd dense(const Level& l) {
  const auto n = static_cast<Eigen::Index>(l.n);
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    a(i, i) += l.at(l.ground)[i];
    const auto link = [&](Eigen::Index j, double w) {
      a(i, i) += w;
      a(j, j) += w;
      a(i, j) -= w;
      a(j, i) -= w;
    };
    if (l.at(l.wr)[i] != 0.0) link(i + 1, l.at(l.wr)[i]);
    if (l.at(l.wd)[i] != 0.0) link(i + l.w, l.at(l.wd)[i]);
  }
  return a;
}

// M b: one V-cycle on level 1 with right-hand side b.
Eigen::VectorXd apply_cycle(CoarseGrids& grids, const Eigen::VectorXd& b) {
  Level& l = grids.first();
  for (Eigen::Index i = 0; i < b.size(); ++i) l.at(l.b)[i] = b[i];
  grids.cycle();
  Eigen::VectorXd x(b.size());
  for (Eigen::Index i = 0; i < b.size(); ++i) x[i] = l.at(l.x)[i];
  return x;
}

// Preconditioned CG for a x = b from 0 to a relative residual of 1e−8; returns the iterations.
template <typename M>
int pcg(const Eigen::MatrixXd& a, const Eigen::VectorXd& b, M&& precondition, Eigen::VectorXd& x) {
  x = Eigen::VectorXd::Zero(b.size());
  Eigen::VectorXd r = b;
  Eigen::VectorXd z = precondition(r);
  Eigen::VectorXd p = z;
  double rz = r.dot(z);
  int it = 0;
  while (r.norm() > 1e-8 * b.norm() && it < 5000) {
    const Eigen::VectorXd q = a * p;
    const double alpha = rz / p.dot(q);
    x += alpha * p;
    r -= alpha * q;
    z = precondition(r);
    const double rz_new = r.dot(z);
    p = z + (rz_new / rz) * p;
    rz = rz_new;
    ++it;
  }
  return it;
}

TEST(GridMultigrid, OneLevelWithCholeskyIsTheExactInverse) {
  // 7×9 = 63 cells: level 1 is already the coarsest, so the cycle is the dense solve.
  CoarseGrids grids(7, 9, CoarseOptions{1.0, Coarsest::kCholesky});
  fill_level1(grids.first(), 0.05, 1);
  grids.build();
  const Eigen::MatrixXd a = dense(grids.first());
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(63, -1.0, 2.0);
  const Eigen::VectorXd x = apply_cycle(grids, b);
  EXPECT_LT((a * x - b).norm(), 1e-10 * b.norm());
}

TEST(GridMultigrid, VCycleIsASymmetricPositivePreconditionerThatBeatsJacobi) {
  // 40×37 cells, four levels: CG needs the V-cycle to be symmetric and positive definite; the
  // unscaled cycle also contracts on its own (over-corrected cycles, scale 1.5, do not, and only
  // CG uses them).
  for (const Coarsest coarsest : {Coarsest::kJacobiSweeps, Coarsest::kCholesky}) {
    for (const double scale : {1.0, 1.5}) {
      SCOPED_TRACE(::testing::Message()
                   << "scale " << scale << ", Cholesky " << (coarsest == Coarsest::kCholesky));
      CoarseGrids grids(40, 37, CoarseOptions{scale, coarsest});
      fill_level1(grids.first(), 0.01, 7);
      grids.build();
      const Eigen::MatrixXd a = dense(grids.first());
      const auto n = a.rows();
      std::mt19937 rng(3);
      std::normal_distribution<double> normal;
      Eigen::VectorXd u(n), v(n);
      for (Eigen::Index i = 0; i < n; ++i) {
        u[i] = normal(rng);
        v[i] = normal(rng);
      }
      const Eigen::VectorXd mu = apply_cycle(grids, u);
      const Eigen::VectorXd mv = apply_cycle(grids, v);
      EXPECT_NEAR(v.dot(mu), u.dot(mv), 1e-9 * std::abs(u.dot(mv)));
      EXPECT_GT(u.dot(mu), 0.0);
      EXPECT_GT(v.dot(mv), 0.0);
      const Eigen::VectorXd exact = a.ldlt().solve(u);
      if (scale == 1.0) {
        Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
        for (int k = 0; k < 10; ++k) x += apply_cycle(grids, u - a * x);
        EXPECT_LT((x - exact).norm(), 0.05 * exact.norm());
      }
      Eigen::VectorXd x;
      const Eigen::VectorXd inv_diag = a.diagonal().cwiseInverse();
      const int jacobi = pcg(
          a, u,
          [&](const Eigen::VectorXd& r) -> Eigen::VectorXd { return inv_diag.cwiseProduct(r); }, x);
      EXPECT_LT((x - exact).norm(), 1e-6 * exact.norm());
      const int multigrid = pcg(
          a, u, [&](const Eigen::VectorXd& r) -> Eigen::VectorXd { return apply_cycle(grids, r); },
          x);
      EXPECT_LT((x - exact).norm(), 1e-6 * exact.norm());
      EXPECT_LT(3 * multigrid, jacobi) << multigrid << " against " << jacobi;
    }
  }
}

}  // namespace
}  // namespace e3d::grid_multigrid
