#pragma once
// Internals of integrate_bini (geometry/bini.hpp), shared by bini.cpp (the reweighting loop, the
// Jacobi and incomplete-Cholesky solvers) and bini_multigrid.cpp (the multigrid preconditioner):
// the pixel-grid system and its matrix-free operator. Not part of the library's interface.

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace e3d::bini_detail {

using Index = std::int32_t;

// Below this many unknowns the loops run on one thread: an OpenMP barrier per loop costs more
// than the loop, badly so when the cores are shared with other work (spinning threads).
constexpr Index kParallelMin = 32768;

// Reductions sum fixed blocks of this many elements, each in index order, then the block sums in
// block order: the result does not depend on the thread count (an OpenMP reduction's does), so 1
// and N threads give the same bytes.
constexpr Index kBlock = 4096;

// The K sums Σ_i of what body(i, acc) adds to acc[0..K) over i in [0, n), in fixed blocks. body
// may also write element i of other arrays (the loops fuse an update with its dot products).
template <int K, typename F>
std::array<double, K> block_sums(Index n, int nt, F&& body) {
  const Index blocks = (n + kBlock - 1) / kBlock;
  std::vector<std::array<double, K>> part(static_cast<std::size_t>(blocks));
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
  for (Index k = 0; k < blocks; ++k) {
    std::array<double, K> acc{};
    const Index end = std::min(n, (k + 1) * kBlock);
    for (Index i = k * kBlock; i < end; ++i) body(i, acc);
    part[static_cast<std::size_t>(k)] = acc;
  }
  std::array<double, K> total{};
  for (const auto& a : part) {
    for (int j = 0; j < K; ++j)
      total[static_cast<std::size_t>(j)] += a[static_cast<std::size_t>(j)];
  }
  return total;
}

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

// Padded vector: data()[-1] and data()[n] exist and stay 0.
struct Padded {
  std::vector<double> storage;
  explicit Padded(Index n) : storage(static_cast<std::size_t>(n) + 2, 0.0) {}
  double* data() { return storage.data() + 1; }
  [[nodiscard]] const double* data() const { return storage.data() + 1; }
};

// Padded single-precision vector: data()[-1] exists and stays 0, so that a pixel's left edge
// weight is wr[i − 1] without a branch (0 where i has no left neighbour: then i − 1, if it
// exists, has no right neighbour either).
struct PaddedFloat {
  std::vector<float> storage;
  PaddedFloat() = default;
  explicit PaddedFloat(Index n) : storage(static_cast<std::size_t>(n) + 1, 0.0f) {}
  float* data() { return storage.data() + 1; }
  [[nodiscard]] const float* data() const { return storage.data() + 1; }
  float& operator[](std::size_t i) { return storage[i + 1]; }
  const float& operator[](std::size_t i) const { return storage[i + 1]; }
};

// The matrix entries are stored in single precision: the CG loops are bound by memory traffic,
// and rounding the weights (sigmoids in (0, 1)) to 24 bits changes the system by ~1e−7 relative,
// far below the 1e−3 CG tolerance. Vectors, targets and the energy stay in double.
struct System {
  // Edge to the right neighbour and to the one below: weight (and, in gr/gd, weighted target).
  // A pixel's left and up edges are its neighbours' right and down ones: wr[i − 1], wd[up[i]].
  PaddedFloat wr, wd;
  std::vector<double> gr, gd;
  std::vector<double> diag, lambda;  // diag = Σ weights + λ, exactly (for the assembled matrix)
  std::vector<float> inv_diag;       // Jacobi preconditioner and smoother
  std::vector<float> lambda_f;       // λ for the matrix-free operator
};

// q = A p, returns p · q. Written as Σ_j w_ij (p_i − p_j) + λ_i p_i rather than with a stored
// diagonal, so that A keeps the graph Laplacian's exact null space (constants, where λ = 0) with
// single-precision weights: a rounded diagonal could make A slightly indefinite.
// The left and up weights are read where they are stored, as wr[i − 1] and wd[up[i]]: the first
// is the same stream as wr[i], the second a row behind, in cache (copies of them cost 8 bytes a
// pixel in each of the three stencil passes of a CG iteration, which are bound by memory traffic).
// Where i has no up neighbour, up[i] = i and the term is wd[i] · (p_i − p_i) = 0.
// Raw pointers to the operator's arrays, so that the stencil loops do not reload them through the
// vectors (the compiler cannot rule out that the written vector aliases them).
struct Stencil {
  const float* wr;
  const float* wd;
  const float* lam;
  const Index* up;
  const Index* down;
  Stencil(const Grid& g, const System& s)
      : wr(s.wr.data()), wd(s.wd.data()), lam(s.lambda_f.data()), up(g.up.data()), down(g.down.data()) {}
  // (A p)_i.
  [[nodiscard]] double at(const double* p, Index i) const {
    const double pi = p[i];
    const Index u = up[i];
    return static_cast<double>(lam[i]) * pi + wr[i] * (pi - p[i + 1]) + wr[i - 1] * (pi - p[i - 1]) +
           wd[i] * (pi - p[down[i]]) + wd[u] * (pi - p[u]);
  }
};

inline double apply(const Grid& g, const System& s, const double* p, double* q, int nt) {
  const Index n = g.n;
  const Stencil a(g, s);
  return block_sums<1>(n, nt, [&](Index i, std::array<double, 1>& acc) {
    const double v = a.at(p, i);
    q[i] = v;
    acc[0] += p[i] * v;
  })[0];
}

}  // namespace e3d::bini_detail
