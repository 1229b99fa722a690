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

// Reductions sum fixed blocks of this many elements, then the block sums in block order; inside
// a block, four interleaved lanes (element i into lane (i − block start) mod 4), combined as
// (l0 + l1) + (l2 + l3). The result does not depend on the thread count (an OpenMP reduction's
// does), so 1 and N threads give the same bytes; the four lanes are four independent chains of
// additions (one chain waits an addition's latency per element: at 512² that was a quarter of a
// CG iteration's time).
constexpr Index kBlock = 4096;

// The K sums over [begin, end) of what body(i, acc) adds to acc[0..K), in four lanes (above).
template <int K, typename F>
std::array<double, K> sum_lanes(Index begin, Index end, F&& body) {
  std::array<double, K> l0{}, l1{}, l2{}, l3{};
  Index i = begin;
  for (; i + 4 <= end; i += 4) {
    body(i, l0);
    body(i + 1, l1);
    body(i + 2, l2);
    body(i + 3, l3);
  }
  if (i < end) body(i++, l0);
  if (i < end) body(i++, l1);
  if (i < end) body(i++, l2);
  std::array<double, K> acc{};
  for (std::size_t j = 0; j < static_cast<std::size_t>(K); ++j)
    acc[j] = (l0[j] + l1[j]) + (l2[j] + l3[j]);
  return acc;
}

// The K sums Σ_i of what body(i, acc) adds to acc[0..K) over i in [0, n), in fixed blocks. body
// may also write element i of other arrays (the loops fuse an update with its dot products).
template <int K, typename F>
std::array<double, K> block_sums(Index n, int nt, F&& body) {
  const Index blocks = (n + kBlock - 1) / kBlock;
  std::vector<std::array<double, K>> part(static_cast<std::size_t>(blocks));
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
  for (Index k = 0; k < blocks; ++k) {
    part[static_cast<std::size_t>(k)] =
        sum_lanes<K>(k * kBlock, std::min(n, (k + 1) * kBlock), body);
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
//
// For the operator's stencil the pixels are also cut into segments, maximal index ranges over
// which the up and down neighbours lie at constant offsets (up = i − up_offset, down = i +
// down_offset; a missing neighbour fits any offset, its weight is 0). Inside a segment the
// stencil reads five contiguous streams and vectorizes; on Cao et al.'s owl and human 512² maps
// a segment holds 275 and 89 pixels on average.
struct Segment {
  Index begin = 0;
  Index end = 0;
  Index up_offset = 0;
  Index down_offset = 0;
};

struct Grid {
  int height = 0;
  int width = 0;
  Index n = 0;
  std::vector<Index> pixel;  // i → y·W + x
  std::vector<Index> up, down;
  std::vector<std::uint8_t> has_left, has_right, has_up, has_down;
  std::vector<Index> component;   // 4-connected component label
  Index components = 0;           // their count
  std::vector<Segment> segments;  // cover [0, n) in order
};

// Calls f(b, e, up_offset, down_offset) for the pieces [b, e) of [begin, end) that the segments
// cut it into, in order; `first` is the segment that holds begin (segment_of).
template <typename F>
inline void for_each_segment(const Grid& g, Index begin, Index end, std::size_t first, F&& f) {
  for (std::size_t k = first; begin < end; ++k) {
    const Segment& seg = g.segments[k];
    const Index stop = std::min(end, seg.end);
    f(begin, stop, seg.up_offset, seg.down_offset);
    begin = stop;
  }
}

// Cuts [0, n) into Grid::segments (after up, down and has_up, has_down are set). Greedy: a pixel
// joins the current segment when its present neighbours agree with the segment's offsets, or
// fix an offset the segment has not fixed yet; every offset keeps each pixel's neighbour index
// inside [0, n) (a missing neighbour's too: its weight is 0, but its value is read).
inline void build_segments(Grid& g) {
  g.segments.clear();
  const Index n = g.n;
  Segment cur;
  bool up_set = false;
  bool down_set = false;
  const auto close = [&](Index end) {
    cur.end = end;
    if (!up_set) cur.up_offset = 0;
    if (!down_set) cur.down_offset = 0;
    g.segments.push_back(cur);
  };
  for (Index i = 0; i < n; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    const bool hu = g.has_up[ui] != 0;
    const bool hd = g.has_down[ui] != 0;
    const Index ou = i - g.up[ui];
    const Index od = g.down[ui] - i;
    if (i > 0) {
      // A new up offset must keep j − ou ≥ 0 for the pixels j from cur.begin; a fixed down offset
      // j + od < n for this pixel (for the earlier ones, j + od < i + od = down[i] < n).
      const bool up_ok = up_set ? (!hu || ou == cur.up_offset) : (!hu || cur.begin - ou >= 0);
      const bool down_ok =
          down_set ? (!hd || od == cur.down_offset) && i + cur.down_offset < n : true;
      if (up_ok && down_ok) {
        if (!up_set && hu) {
          cur.up_offset = ou;
          up_set = true;
        }
        if (!down_set && hd) {
          cur.down_offset = od;
          down_set = true;
        }
        continue;
      }
      close(i);
    }
    cur = Segment{i, i, hu ? ou : 0, hd ? od : 0};
    up_set = hu;
    down_set = hd;
  }
  if (n > 0) close(n);
}

// The grid of an H×W foreground (row-major, nonzero = foreground): pixels, neighbours, segments
// and components. n = 0 for an empty foreground.
Grid make_grid(const std::vector<std::uint8_t>& foreground, int height, int width);

// Padded vector: data()[-1] and data()[n] exist and stay 0, so that the stencils read i ± 1
// without a branch. For the weights: a pixel's left edge weight is wr[i − 1] (0 where i has no
// left neighbour: then i − 1, if it exists, has no right neighbour either); stencil_scaled reads
// inv_diag[i ± 1]. operator[] indexes the n values.
template <typename T>
struct PaddedVector {
  std::vector<T> storage;
  PaddedVector() = default;
  explicit PaddedVector(Index n) : storage(static_cast<std::size_t>(n) + 2, T(0)) {}
  T* data() { return storage.data() + 1; }
  [[nodiscard]] const T* data() const { return storage.data() + 1; }
  T& operator[](std::size_t i) { return storage[i + 1]; }
  const T& operator[](std::size_t i) const { return storage[i + 1]; }
};
using Padded = PaddedVector<double>;
using PaddedFloat = PaddedVector<float>;

// The matrix entries are stored in single precision: the CG loops are bound by memory traffic,
// and rounding the weights (sigmoids in (0, 1)) to 24 bits changes the system by ~1e−7 relative,
// far below the 1e−3 CG tolerance. Vectors, targets and the energy stay in double.
struct System {
  // Edge to the right neighbour and to the one below: weight (and, in gr/gd, weighted target).
  // A pixel's left and up edges are its neighbours' right and down ones: wr[i − 1], wd[up[i]].
  PaddedFloat wr, wd;
  // The up weight again, per pixel (wd[up[i]], 0 where i has no up neighbour): inside a segment
  // the up neighbour's value is read at a constant offset, and a missing one must weigh 0.
  std::vector<float> wu;
  Padded gr, gd;                     // padded like wr, wd
  std::vector<double> diag, lambda;  // diag = Σ weights + λ, exactly (for the assembled matrix)
  PaddedFloat inv_diag;              // Jacobi preconditioner and smoother (padded like wr)
  std::vector<float> lambda_f;       // λ for the matrix-free operator
};

// (A p)_i for i in [begin, end), written to out[i − begin]. Written as Σ_j w_ij (p_i − p_j) +
// λ_i p_i rather than with a stored diagonal, so that A keeps the graph Laplacian's exact null
// space (constants, where λ = 0) with single-precision weights: a rounded diagonal could make A
// slightly indefinite. A pixel's left weight is read where it is stored, wr[i − 1] (the same
// stream as wr[i]; 0 where i has no left neighbour). p must be padded (p[−1], p[n] exist) and
// finite. `first` is the segment that holds begin (see segment_of).
void stencil(const Grid& g, const System& s, const double* p, double* out, Index begin, Index end,
             std::size_t first);

// The same for p = ω D⁻¹ r, each p_j computed where it is read (ω · inv_diag[j] · r[j], as a stored
// copy would hold it): the V-cycle's first smoothing step from zero and its operator, without the
// step's own array. r padded.
void stencil_scaled(const Grid& g, const System& s, const double* r, double omega, double* out,
                    Index begin, Index end, std::size_t first);

// Kernels of the CG loops over [begin, end), each returning its sum in sum_lanes' order (the same
// bytes as a sum_lanes loop over the same terms):
// Σ a_i b_i.
double dot_span(const double* a, const double* b, Index begin, Index end);
// x += α p, r −= α q; returns Σ r_i².
double cg_update_span(double* x, const double* p, double* r, const double* q, Index begin,
                      Index end, double alpha);
// z = x + ω D⁻¹ (r − A x) with ax[i − begin] = (A x)_i; returns Σ r_i z_i.
double smooth_span(const double* x, const double* r, const float* inv, const double* ax, double* z,
                   double omega, Index begin, Index end);

// t = sigmoid(t) = 1 / (1 + e^−t) on [begin, end), with an exponential of its own (in
// bini_system.cpp) that vectorizes, within a few units in the last place of std::exp's (the
// weights of every outer iteration: two per pixel).
void sigmoid_span(double* t, Index begin, Index end);

// The index of the segment that holds pixel i.
inline std::size_t segment_of(const Grid& g, Index i) {
  const auto it = std::upper_bound(g.segments.begin(), g.segments.end(), i,
                                   [](Index v, const Segment& seg) { return v < seg.end; });
  return static_cast<std::size_t>(it - g.segments.begin());
}

// The K sums over fixed blocks as block_sums, but body(begin, end, scratch, acc) gets a whole
// block [begin, end) (at most kBlock pixels) and a scratch array of kBlock values, and sets acc
// to the block's sums (with sum_lanes, for the same order as block_sums).
template <int K, typename F>
std::array<double, K> block_sums_ranged(Index n, int nt, F&& body) {
  const Index blocks = (n + kBlock - 1) / kBlock;
  std::vector<std::array<double, K>> part(static_cast<std::size_t>(blocks));
#pragma omp parallel if (n >= kParallelMin) num_threads(nt)
  {
    std::vector<double> scratch(static_cast<std::size_t>(kBlock));
#pragma omp for schedule(static)
    for (Index k = 0; k < blocks; ++k) {
      std::array<double, K> acc{};
      body(k * kBlock, std::min(n, (k + 1) * kBlock), scratch.data(), acc);
      part[static_cast<std::size_t>(k)] = acc;
    }
  }
  std::array<double, K> total{};
  for (const auto& a : part) {
    for (int j = 0; j < K; ++j)
      total[static_cast<std::size_t>(j)] += a[static_cast<std::size_t>(j)];
  }
  return total;
}

// q = A p, returns p · q.
inline double apply(const Grid& g, const System& s, const double* p, double* q, int nt) {
  return block_sums_ranged<1>(g.n, nt,
                              [&](Index begin, Index end, double*, std::array<double, 1>& acc) {
                                stencil(g, s, p, q + begin, begin, end, segment_of(g, begin));
                                acc[0] = dot_span(p, q, begin, end);
                              })[0];
}

}  // namespace e3d::bini_detail
