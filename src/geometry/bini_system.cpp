#include "geometry/bini_system.hpp"

#include <algorithm>
#include <cstddef>

namespace e3d::bini_detail {

// Built twice, for AVX2 and for the baseline, picked at load time: the segment loop is where the
// solver spends most of its time, and AVX2 reads four doubles where SSE2 reads two. Without FMA
// (not part of "avx2"), both builds round every operation the same way: the same bytes.
__attribute__((target_clones("avx2", "default"))) void stencil(const Grid& g, const System& s,
                                                                const double* p, double* out,
                                                                Index begin, Index end,
                                                                std::size_t first) {
  const float* wr = s.wr.data();
  const float* wd = s.wd.data();
  const float* wu = s.wu.data();
  const float* lam = s.lambda_f.data();
  for (std::size_t k = first; begin < end; ++k) {
    const Segment& seg = g.segments[k];
    const Index stop = std::min(end, seg.end);
    const Index ou = seg.up_offset;
    const Index od = seg.down_offset;
    double* o = out - begin;
    for (Index i = begin; i < stop; ++i) {
      const double pi = p[i];
      o[i] = static_cast<double>(lam[i]) * pi + wr[i] * (pi - p[i + 1]) + wr[i - 1] * (pi - p[i - 1]) +
             wd[i] * (pi - p[i + od]) + wu[i] * (pi - p[i - ou]);
    }
    out += stop - begin;
    begin = stop;
  }
}


namespace {

// The four lanes of sum_lanes (bini_system.hpp) for a kernel whose per-element term is
// term(i): the same additions in the same order, written so that the compiler can put the four
// lanes into one vector.
template <typename F>
inline double lanes4(Index begin, Index end, F&& term) {
  double l[4] = {0.0, 0.0, 0.0, 0.0};
  Index i = begin;
  for (; i + 4 <= end; i += 4) {
    for (int j = 0; j < 4; ++j) l[j] += term(i + j);
  }
  for (int j = 0; i < end; ++i, ++j) l[j] += term(i);
  return (l[0] + l[1]) + (l[2] + l[3]);
}

}  // namespace

__attribute__((target_clones("avx2", "default"))) double dot_span(const double* a,
                                                                   const double* b, Index begin,
                                                                   Index end) {
  return lanes4(begin, end, [&](Index i) { return a[i] * b[i]; });
}

__attribute__((target_clones("avx2", "default"))) double cg_update_span(
    double* x, const double* p, double* r, const double* q, const float* inv, double* w0,
    double alpha, double omega, Index begin, Index end) {
  return lanes4(begin, end, [&](Index i) {
    x[i] += alpha * p[i];
    const double ri = r[i] - alpha * q[i];
    r[i] = ri;
    w0[i] = omega * inv[i] * ri;
    return ri * ri;
  });
}

__attribute__((target_clones("avx2", "default"))) double smooth_span(
    const double* x, const double* r, const float* inv, const double* ax, double* z,
    double omega, Index begin, Index end) {
  const double* a = ax - begin;
  return lanes4(begin, end, [&](Index i) {
    const double zi = x[i] + omega * inv[i] * (r[i] - a[i]);
    z[i] = zi;
    return r[i] * zi;
  });
}

}  // namespace e3d::bini_detail
