#include "geometry/bini_system.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

namespace e3d::bini_detail {

Grid make_grid(const std::vector<std::uint8_t>& foreground, int height, int width) {
  Grid g;
  g.height = height;
  g.width = width;
  const std::size_t npix = static_cast<std::size_t>(height) * static_cast<std::size_t>(width);
  std::vector<Index> index_of(npix, -1);
  for (std::size_t p = 0; p < npix; ++p) {
    if (foreground[p] != 0) {
      index_of[p] = static_cast<Index>(g.pixel.size());
      g.pixel.push_back(static_cast<Index>(p));
    }
  }
  g.n = static_cast<Index>(g.pixel.size());
  const Index n = g.n;
  const auto un = static_cast<std::size_t>(n);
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
  build_segments(g);
  g.component.assign(un, -1);
  Index& components = g.components;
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
  return g;
}

namespace {

// The stencil of bini_system.hpp over [begin, end) for the values value(j) (a stored vector, or
// one computed where it is read): the five values of each pixel at the segment's constant offsets.
template <typename V>
inline void stencil_of(const Grid& g, const System& s, V&& value, double* out, Index begin,
                       Index end, std::size_t first) {
  const float* wr = s.wr.data();
  const float* wd = s.wd.data();
  const float* wu = s.wu.data();
  const float* lam = s.lambda_f.data();
  double* o = out - begin;
  for_each_segment(g, begin, end, first, [&](Index b, Index e, Index ou, Index od) {
    for (Index i = b; i < e; ++i) {
      const double pi = value(i);
      o[i] = static_cast<double>(lam[i]) * pi + wr[i] * (pi - value(i + 1)) +
             wr[i - 1] * (pi - value(i - 1)) + wd[i] * (pi - value(i + od)) +
             wu[i] * (pi - value(i - ou));
    }
  });
}

}  // namespace

// Built twice, for AVX2 and for the baseline, picked at load time: the segment loop is where the
// solver spends most of its time, and AVX2 reads four doubles where SSE2 reads two. Without FMA
// (not part of "avx2"), both builds round every operation the same way: the same bytes.
__attribute__((target_clones("avx2", "default"))) void stencil(const Grid& g, const System& s,
                                                               const double* p, double* out,
                                                               Index begin, Index end,
                                                               std::size_t first) {
  stencil_of(
      g, s, [p](Index j) { return p[j]; }, out, begin, end, first);
}

__attribute__((target_clones("avx2", "default"))) void stencil_scaled(
    const Grid& g, const System& s, const double* r, double omega, double* out, Index begin,
    Index end, std::size_t first) {
  const float* inv = s.inv_diag.data();
  stencil_of(
      g, s, [=](Index j) { return omega * inv[j] * r[j]; }, out, begin, end, first);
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

__attribute__((target_clones("avx2", "default"))) double dot_span(const double* a, const double* b,
                                                                  Index begin, Index end) {
  return lanes4(begin, end, [&](Index i) { return a[i] * b[i]; });
}

__attribute__((target_clones("avx2", "default"))) double cg_update_span(double* x, const double* p,
                                                                        double* r, const double* q,
                                                                        Index begin, Index end,
                                                                        double alpha) {
  return lanes4(begin, end, [&](Index i) {
    x[i] += alpha * p[i];
    const double ri = r[i] - alpha * q[i];
    r[i] = ri;
    return ri * ri;
  });
}

__attribute__((target_clones("avx2", "default"))) double smooth_span(
    const double* x, const double* r, const float* inv, const double* ax, double* z, double omega,
    Index begin, Index end) {
  const double* a = ax - begin;
  return lanes4(begin, end, [&](Index i) {
    const double zi = x[i] + omega * inv[i] * (r[i] - a[i]);
    z[i] = zi;
    return r[i] * zi;
  });
}

// e^x for x in [−708, 708]: x = k ln 2 + r with k the nearest integer to x / ln 2 and |r| ≤ ln 2 /
// 2 (ln 2 in two parts, the first with its low bits zero so that k · ln2_hi is exact: Cody and
// Waite's reduction), e^r by its Taylor series to r^13 (the next term is below 2^−57 of the sum),
// times 2^k built from its exponent bits. The rounding to k adds and subtracts 1.5 · 2^52, whose
// low mantissa bits then hold k. Every step is an ordinary operation, so loops of it vectorize.
namespace {
constexpr double kLog2e = 1.4426950408889634;          // 1 / ln 2
constexpr double kLn2Hi = 6.93147180369123816490e-01;  // ln 2, high 32 bits
constexpr double kLn2Lo = 1.90821492927058770002e-10;  // ln 2 − kLn2Hi
constexpr double kRound = 6755399441055744.0;          // 1.5 · 2^52

inline double exp_reduced(double x) {
  const double kd = x * kLog2e + kRound;
  const double k = kd - kRound;
  const double r = (x - k * kLn2Hi) - k * kLn2Lo;
  double p = 1.0 / 6227020800.0;  // 1/13!
  p = p * r + 1.0 / 479001600.0;
  p = p * r + 1.0 / 39916800.0;
  p = p * r + 1.0 / 3628800.0;
  p = p * r + 1.0 / 362880.0;
  p = p * r + 1.0 / 40320.0;
  p = p * r + 1.0 / 5040.0;
  p = p * r + 1.0 / 720.0;
  p = p * r + 1.0 / 120.0;
  p = p * r + 1.0 / 24.0;
  p = p * r + 1.0 / 6.0;
  p = p * r + 0.5;
  p = p * r + 1.0;
  p = p * r + 1.0;
  std::int64_t kbits = 0;
  std::int64_t rbits = 0;
  std::memcpy(&kbits, &kd, sizeof kd);
  std::memcpy(&rbits, &kRound, sizeof kRound);
  const std::int64_t scale_bits = (kbits - rbits + 1023) << 52;
  double scale = 0.0;
  std::memcpy(&scale, &scale_bits, sizeof scale);
  return p * scale;
}
}  // namespace

__attribute__((target_clones("avx2", "default"))) void sigmoid_span(double* t, Index begin,
                                                                    Index end) {
  // −t clamped to ±708 (beyond, the weight is within 1e−307 of 0 or 1 anyway), then the weight:
  // two loops, as the compiler does not vectorize the clamp and the exponential in one.
  for (Index i = begin; i < end; ++i) t[i] = std::min(708.0, std::max(-708.0, -t[i]));
  for (Index i = begin; i < end; ++i) t[i] = 1.0 / (1.0 + exp_reduced(t[i]));
}

}  // namespace e3d::bini_detail
