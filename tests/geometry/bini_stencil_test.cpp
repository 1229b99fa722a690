// The internals of integrate_bini's operator (geometry/bini_system.hpp): the segments that let
// the stencil read its up and down neighbours at constant offsets, and the vectorized kernels,
// each checked against a plain per-pixel computation of the same quantity.
#include "geometry/bini_system.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <random>
#include <vector>

namespace e3d::bini_detail {
namespace {

// The pixel grid of a mask, as integrate_bini builds it (make_grid).
Grid grid_of(const std::vector<int>& mask, int height, int width) {
  std::vector<std::uint8_t> foreground(mask.size());
  for (std::size_t p = 0; p < mask.size(); ++p) foreground[p] = mask[p] != 0 ? 1 : 0;
  return make_grid(foreground, height, width);
}

// Random positive weights on the grid's edges (0 where an edge is missing), λ on some pixels.
System system_of(const Grid& g, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> weight(0.05f, 1.0f);
  const auto un = static_cast<std::size_t>(g.n);
  System s;
  s.wr = PaddedFloat(g.n);
  s.wd = PaddedFloat(g.n);
  s.wu.assign(un, 0.0f);
  s.lambda_f.assign(un, 0.0f);
  for (std::size_t i = 0; i < un; ++i) {
    if (g.has_right[i]) s.wr[i] = weight(rng);
    if (g.has_down[i]) s.wd[i] = weight(rng);
    if (i % 7 == 0) s.lambda_f[i] = weight(rng);
  }
  for (std::size_t i = 0; i < un; ++i) {
    if (g.has_up[i]) s.wu[i] = s.wd[static_cast<std::size_t>(g.up[i])];
  }
  return s;
}

// (A p)_i by the explicit neighbour lists, in the stencil's order of terms.
double reference_at(const Grid& g, const System& s, const double* p, Index i) {
  const auto ui = static_cast<std::size_t>(i);
  const double pi = p[i];
  const double wl = g.has_left[ui] ? s.wr[ui - 1] : 0.0f;
  const double wu = g.has_up[ui] ? s.wd[static_cast<std::size_t>(g.up[ui])] : 0.0f;
  return static_cast<double>(s.lambda_f[ui]) * pi + s.wr[ui] * (pi - p[i + 1]) +
         static_cast<float>(wl) * (pi - p[i - 1]) + s.wd[ui] * (pi - p[g.down[ui]]) +
         static_cast<float>(wu) * (pi - p[g.up[ui]]);
}

struct MaskCase {
  const char* name;
  int height;
  int width;
  std::vector<int> mask;
};

std::vector<MaskCase> masks() {
  std::vector<MaskCase> cases;
  std::mt19937 rng(7);
  for (const double density : {0.3, 0.7, 0.95}) {
    MaskCase c{"random", 37, 53, std::vector<int>(37 * 53)};
    std::bernoulli_distribution on(density);
    for (int& v : c.mask) v = on(rng) ? 1 : 0;
    cases.push_back(c);
  }
  MaskCase checker{"checkerboard", 16, 17, std::vector<int>(16 * 17)};
  for (int y = 0; y < 16; ++y) {
    for (int x = 0; x < 17; ++x) checker.mask[static_cast<std::size_t>(y * 17 + x)] = (x + y) % 2;
  }
  cases.push_back(checker);
  cases.push_back({"full", 20, 31, std::vector<int>(20 * 31, 1)});
  cases.push_back({"one row", 1, 40, std::vector<int>(40, 1)});
  cases.push_back({"one column", 40, 1, std::vector<int>(40, 1)});
  cases.push_back({"one pixel", 1, 1, std::vector<int>(1, 1)});
  // A disc with a hole: the offsets change at every row (the rows have different lengths).
  MaskCase disc{"disc with a hole", 41, 41, std::vector<int>(41 * 41)};
  for (int y = 0; y < 41; ++y) {
    for (int x = 0; x < 41; ++x) {
      const int r2 = (x - 20) * (x - 20) + (y - 20) * (y - 20);
      disc.mask[static_cast<std::size_t>(y * 41 + x)] = r2 <= 400 && r2 > 25 ? 1 : 0;
    }
  }
  cases.push_back(disc);
  return cases;
}

TEST(BiniStencil, SegmentsCoverTheGridAndPointAtTheNeighbours) {
  for (const MaskCase& c : masks()) {
    SCOPED_TRACE(c.name);
    const Grid g = grid_of(c.mask, c.height, c.width);
    ASSERT_FALSE(g.segments.empty());
    EXPECT_EQ(g.segments.front().begin, 0);
    EXPECT_EQ(g.segments.back().end, g.n);
    for (std::size_t k = 0; k < g.segments.size(); ++k) {
      const Segment& seg = g.segments[k];
      ASSERT_LT(seg.begin, seg.end);
      if (k > 0) {
        EXPECT_EQ(seg.begin, g.segments[k - 1].end);
      }
      for (Index i = seg.begin; i < seg.end; ++i) {
        const auto ui = static_cast<std::size_t>(i);
        if (g.has_up[ui]) {
          EXPECT_EQ(i - seg.up_offset, g.up[ui]);
        }
        if (g.has_down[ui]) {
          EXPECT_EQ(i + seg.down_offset, g.down[ui]);
        }
        // Missing neighbours are read too (with weight 0): inside the vector.
        EXPECT_GE(i - seg.up_offset, 0);
        EXPECT_LT(i + seg.down_offset, g.n);
      }
      EXPECT_EQ(segment_of(g, seg.begin), k);
      EXPECT_EQ(segment_of(g, seg.end - 1), k);
    }
  }
}

TEST(BiniStencil, SegmentStencilEqualsTheNeighbourListsBitForBit) {
  unsigned seed = 1;
  for (const MaskCase& c : masks()) {
    SCOPED_TRACE(c.name);
    const Grid g = grid_of(c.mask, c.height, c.width);
    const System s = system_of(g, seed++);
    Padded p(g.n);
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> value(-3.0, 3.0);
    for (Index i = 0; i < g.n; ++i) p.data()[i] = value(rng);
    std::vector<double> q(static_cast<std::size_t>(g.n));
    const double pq = apply(g, s, p.data(), q.data(), 1);
    double expected_pq = 0.0;
    for (Index i = 0; i < g.n; ++i) {
      EXPECT_EQ(q[static_cast<std::size_t>(i)], reference_at(g, s, p.data(), i)) << "pixel " << i;
      expected_pq += p.data()[i] * q[static_cast<std::size_t>(i)];
    }
    EXPECT_NEAR(pq, expected_pq, 1e-12 * (1.0 + std::abs(expected_pq)));
    // The stencil of ω D⁻¹ r with each value computed where it is read equals the stencil of a
    // stored copy of ω D⁻¹ r.
    {
      System s2 = s;
      s2.inv_diag = PaddedFloat(g.n);
      Padded scaled(g.n);
      for (Index i = 0; i < g.n; ++i) {
        s2.inv_diag[static_cast<std::size_t>(i)] = static_cast<float>(0.5 + 0.01 * (i % 13));
        scaled.data()[i] = 0.8 * s2.inv_diag.data()[i] * p.data()[i];
      }
      std::vector<double> direct(static_cast<std::size_t>(g.n)), on_the_fly(direct.size());
      stencil(g, s2, scaled.data(), direct.data(), 0, g.n, 0);
      stencil_scaled(g, s2, p.data(), 0.8, on_the_fly.data(), 0, g.n, 0);
      EXPECT_EQ(direct, on_the_fly);
    }
    // A sub-range that starts inside a segment, as the restriction's rows do.
    if (g.n > 3) {
      const Index begin = g.n / 3;
      const Index end = g.n - 1;
      std::vector<double> part(static_cast<std::size_t>(end - begin));
      stencil(g, s, p.data(), part.data(), begin, end, segment_of(g, begin));
      for (Index i = begin; i < end; ++i) {
        EXPECT_EQ(part[static_cast<std::size_t>(i - begin)], q[static_cast<std::size_t>(i)]);
      }
    }
  }
}

TEST(BiniStencil, KernelsSumInTheLanesOfSumLanes) {
  for (const Index n : {1, 3, 4, 5, 4099}) {
    SCOPED_TRACE(n);
    std::mt19937 rng(static_cast<unsigned>(n));
    std::uniform_real_distribution<double> value(-1.0, 1.0);
    const auto un = static_cast<std::size_t>(n);
    std::vector<double> a(un), b(un), x(un), r(un), z(un), w0(un);
    std::vector<float> inv(un);
    for (std::size_t i = 0; i < un; ++i) {
      a[i] = value(rng);
      b[i] = value(rng);
      x[i] = value(rng);
      r[i] = value(rng);
      inv[i] = static_cast<float>(1.5 + value(rng));
    }
    const auto lanes = [&](auto&& term) {
      return sum_lanes<1>(0, n, [&](Index i, std::array<double, 1>& acc) { acc[0] += term(i); })[0];
    };
    EXPECT_EQ(dot_span(a.data(), b.data(), 0, n), lanes([&](Index i) {
                return a[static_cast<std::size_t>(i)] * b[static_cast<std::size_t>(i)];
              }));

    const double alpha = 0.37;
    const double omega = 0.8;
    std::vector<double> x2 = x, r2 = r;
    const double rr = cg_update_span(x2.data(), a.data(), r2.data(), b.data(), 0, n, alpha);
    const double rr_expected = lanes([&](Index i) {
      const auto ui = static_cast<std::size_t>(i);
      const double ri = r[ui] - alpha * b[ui];
      EXPECT_EQ(x2[ui], x[ui] + alpha * a[ui]);
      EXPECT_EQ(r2[ui], ri);
      return ri * ri;
    });
    EXPECT_EQ(rr, rr_expected);

    const double rz = smooth_span(x.data(), r.data(), inv.data(), a.data(), z.data(), omega, 0, n);
    const double rz_expected = lanes([&](Index i) {
      const auto ui = static_cast<std::size_t>(i);
      const double zi = x[ui] + omega * inv[ui] * (r[ui] - a[ui]);
      EXPECT_EQ(z[ui], zi);
      return r[ui] * zi;
    });
    EXPECT_EQ(rz, rz_expected);
  }
}

// The vectorized sigmoid against 1 / (1 + std::exp(−t)): within 4 units in the last place over
// the whole range where the weight is a normal number, 0 and 1 exactly where it saturates.
TEST(BiniStencil, SigmoidAgreesWithStdExp) {
  std::vector<double> t;
  for (double v = -745.0; v <= 745.0; v += 0.0137) t.push_back(v);
  for (const double v : {0.0, -0.0, 1e-300, -1e-300, 1e-9, -1e-9, 0.5, -0.5, 36.7, -36.7, 707.9,
                         -707.9, 708.0, -708.0, 1e6, -1e6}) {
    t.push_back(v);
  }
  std::vector<double> w = t;
  sigmoid_span(w.data(), 0, static_cast<Index>(w.size()));
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double expected = 1.0 / (1.0 + std::exp(-t[i]));
    if (t[i] < -708.0) {
      // Clamped at −708: e^−708 ≈ 3e−308 instead of a smaller or subnormal value.
      EXPECT_LT(w[i], 1e-307) << t[i];
      EXPECT_GE(w[i], 0.0) << t[i];
      continue;
    }
    EXPECT_NEAR(w[i], expected, 4.0 * std::numeric_limits<double>::epsilon() * expected) << t[i];
  }
}

}  // namespace
}  // namespace e3d::bini_detail
