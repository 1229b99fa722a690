#include "texture/pack.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "core/error.hpp"
#include "core/mesh.hpp"
#include "core/primitives.hpp"
#include "io/mesh_io.hpp"

namespace e3d {
namespace {

using Eigen::Vector2d;
using Eigen::Vector2f;

double tri_area(const Vector2d& a, const Vector2d& b, const Vector2d& c) {
  return 0.5 * std::abs((b - a).x() * (c - a).y() - (b - a).y() * (c - a).x());
}

double uv_area(const PackChart& chart) {
  double a = 0.0;
  for (const auto& t : chart.triangles)
    a += tri_area(chart.uv[t[0]], chart.uv[t[1]], chart.uv[t[2]]);
  return a;
}

// Charts from a mesh: faces grouped by the signed axis their normal is closest to, split into
// vertex-connected pieces, each projected onto the plane of the other two axes.
std::vector<PackChart> axis_charts(const Mesh& mesh) {
  const int nf = static_cast<int>(mesh.faces.size());
  std::vector<int> group(nf);
  for (int f = 0; f < nf; ++f) {
    const Eigen::Vector3f n = face_normal(mesh, f);
    int axis = 0;
    n.cwiseAbs().maxCoeff(&axis);
    group[f] = 2 * axis + (n[axis] < 0 ? 1 : 0);
  }
  // Union-find over faces that share a vertex within a group.
  std::vector<int> parent(nf);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (int gid = 0; gid < 6; ++gid) {
    std::vector<int> vertex_face(mesh.positions.size(), -1);
    for (int f = 0; f < nf; ++f) {
      if (group[f] != gid) continue;
      for (int k = 0; k < 3; ++k) {
        int& o = vertex_face[mesh.faces[f][k]];
        if (o < 0) {
          o = f;
        } else {
          parent[find(f)] = find(o);
        }
      }
    }
  }
  std::vector<int> chart_of_root(nf, -1);
  std::vector<PackChart> charts;
  std::vector<std::vector<int>> vertex_map;
  for (int f = 0; f < nf; ++f) {
    const int root = find(f);
    if (chart_of_root[root] < 0) {
      chart_of_root[root] = static_cast<int>(charts.size());
      charts.emplace_back();
      vertex_map.emplace_back(mesh.positions.size(), -1);
    }
    const int c = chart_of_root[root];
    const int axis = group[f] / 2;
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    Eigen::Vector3i tri;
    for (int k = 0; k < 3; ++k) {
      int& idx = vertex_map[c][mesh.faces[f][k]];
      if (idx < 0) {
        const Eigen::Vector3f& p = mesh.positions[mesh.faces[f][k]];
        idx = static_cast<int>(charts[c].uv.size());
        charts[c].uv.emplace_back(p[u], p[v]);
      }
      tri[k] = idx;
    }
    charts[c].triangles.push_back(tri);
    charts[c].surface_area += face_area(mesh, f);
  }
  return charts;
}

// Closed triangle against the closed texel square [x, x+1] × [y, y+1] (separating axes: the
// square's two and the triangle's edge normals; degenerate triangles have fewer, which is right).
bool touches(const Vector2d* v, int x, int y) {
  const Vector2d corners[4] = {{x, y}, {x + 1.0, y}, {x, y + 1.0}, {x + 1.0, y + 1.0}};
  std::vector<Vector2d> axes = {{1, 0}, {0, 1}};
  for (int k = 0; k < 3; ++k) {
    const Vector2d e = v[(k + 1) % 3] - v[k];
    if (e.squaredNorm() > 0) axes.emplace_back(-e.y(), e.x());
  }
  for (const Vector2d& a : axes) {
    double t0 = std::numeric_limits<double>::infinity(), t1 = -t0;
    double s0 = t0, s1 = -t0;
    for (int k = 0; k < 3; ++k) t0 = std::min(t0, a.dot(v[k])), t1 = std::max(t1, a.dot(v[k]));
    for (const auto& c : corners) s0 = std::min(s0, a.dot(c)), s1 = std::max(s1, a.dot(c));
    if (t1 < s0 || s1 < t0) return false;
  }
  return true;
}

struct Check {
  int outside = 0;                 // UVs outside [0, 1]
  int border = 0;                  // footprint texels within the border gutter
  int shared = 0;                  // texels touched by two charts
  int gutter = 0;                  // footprint texels of two charts within `gutter` of each other
  double max_density_error = 0.0;  // relative, over charts with area
};

// Rasterizes every chart's footprint (closed triangles and vertices, float UVs as returned) with
// a separating-axis test independent of the packer's own outline code.
Check check_packing(const std::vector<PackChart>& charts, const PackResult& result,
                    const PackOptions& options) {
  Check check;
  const int r = options.resolution, g = options.gutter;
  std::vector<int> owner(static_cast<std::size_t>(r) * r, -1);
  auto mark = [&](int c, const Vector2d* v) {
    const double x0 = std::min({v[0].x(), v[1].x(), v[2].x()});
    const double x1 = std::max({v[0].x(), v[1].x(), v[2].x()});
    const double y0 = std::min({v[0].y(), v[1].y(), v[2].y()});
    const double y1 = std::max({v[0].y(), v[1].y(), v[2].y()});
    for (int y = static_cast<int>(std::ceil(y0)) - 1; y <= static_cast<int>(std::floor(y1)); ++y) {
      for (int x = static_cast<int>(std::ceil(x0)) - 1; x <= static_cast<int>(std::floor(x1));
           ++x) {
        if (!touches(v, x, y)) continue;
        if (x < g || y < g || x >= r - g || y >= r - g) {
          ++check.border;
          continue;
        }
        int& o = owner[static_cast<std::size_t>(y) * r + x];
        if (o >= 0 && o != c) ++check.shared;
        if (o < 0) o = c;
      }
    }
  };
  for (std::size_t c = 0; c < charts.size(); ++c) {
    const auto& uv = result.uv[c];
    if (uv.size() != charts[c].uv.size()) {
      ++check.outside;
      continue;
    }
    std::vector<Vector2d> t(uv.size());
    for (std::size_t i = 0; i < uv.size(); ++i) {
      if (!(uv[i].x() >= 0 && uv[i].x() <= 1 && uv[i].y() >= 0 && uv[i].y() <= 1)) ++check.outside;
      t[i] = uv[i].cast<double>() * r;
    }
    for (const auto& tri : charts[c].triangles) {
      const Vector2d v[3] = {t[tri[0]], t[tri[1]], t[tri[2]]};
      mark(static_cast<int>(c), v);
    }
    for (const auto& p : t) {
      const Vector2d v[3] = {p, p, p};
      mark(static_cast<int>(c), v);
    }
    const double a = uv_area(charts[c]);
    if (charts[c].surface_area > 0 && a > 0) {
      double packed = 0.0;
      for (const auto& tri : charts[c].triangles)
        packed += tri_area(t[tri[0]], t[tri[1]], t[tri[2]]);
      const double want = result.texels_per_unit * result.texels_per_unit * charts[c].surface_area;
      check.max_density_error = std::max(check.max_density_error, std::abs(packed / want - 1.0));
    }
  }
  // Gutter: the smallest and largest owner within Chebyshev distance g differ somewhere (a
  // separable sliding minimum and maximum over the (2g+1)² window; background ignored).
  const std::size_t n = static_cast<std::size_t>(r) * r;
  std::vector<int> lo(n), hi(n), lo2(n), hi2(n);
  for (std::size_t i = 0; i < n; ++i) {
    lo[i] = owner[i] < 0 ? std::numeric_limits<int>::max() : owner[i];
    hi[i] = owner[i];
  }
  for (int pass = 0; pass < 2; ++pass) {
    for (int y = 0; y < r; ++y) {
      for (int x = 0; x < r; ++x) {
        int mn = std::numeric_limits<int>::max(), mx = -1;
        for (int d = -g; d <= g; ++d) {
          const int xx = pass == 0 ? x + d : x, yy = pass == 0 ? y : y + d;
          if (xx < 0 || yy < 0 || xx >= r || yy >= r) continue;
          const std::size_t j = static_cast<std::size_t>(yy) * r + xx;
          mn = std::min(mn, lo[j]);
          mx = std::max(mx, hi[j]);
        }
        lo2[static_cast<std::size_t>(y) * r + x] = mn;
        hi2[static_cast<std::size_t>(y) * r + x] = mx;
      }
    }
    std::swap(lo, lo2);
    std::swap(hi, hi2);
  }
  for (std::size_t i = 0; i < n; ++i) check.gutter += owner[i] >= 0 && lo[i] != hi[i] ? 1 : 0;
  return check;
}

void expect_valid(const std::vector<PackChart>& charts, const PackResult& result,
                  const PackOptions& options, double density_tolerance = 1e-4) {
  ASSERT_EQ(result.uv.size(), charts.size());
  const Check c = check_packing(charts, result, options);
  EXPECT_EQ(c.outside, 0);
  EXPECT_EQ(c.border, 0);
  EXPECT_EQ(c.shared, 0);
  EXPECT_EQ(c.gutter, 0);
  EXPECT_LT(c.max_density_error, density_tolerance);
}

PackChart rectangle_chart(double w, double h, double angle, Vector2d at = {0, 0}) {
  PackChart c;
  const double cs = std::cos(angle), sn = std::sin(angle);
  for (const Vector2d& p : {Vector2d(0, 0), Vector2d(w, 0), Vector2d(w, h), Vector2d(0, h)}) {
    c.uv.push_back(at + Vector2d(cs * p.x() - sn * p.y(), sn * p.x() + cs * p.y()));
  }
  c.triangles = {{0, 1, 2}, {0, 2, 3}};
  c.surface_area = w * h;
  return c;
}

// Axis-aligned bounding box area of a packed chart, in texels².
double packed_box_area(const std::vector<Vector2f>& uv, int resolution) {
  Vector2f lo = uv[0], hi = uv[0];
  for (const auto& p : uv) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  const Vector2f e = (hi - lo) * static_cast<float>(resolution);
  return static_cast<double>(e.x()) * e.y();
}

TEST(MinAreaRectangle, RotatedRectangleWithInteriorPoints) {
  std::vector<Vector2d> pts;
  const double angle = 0.4;
  const PackChart rect = rectangle_chart(3.0, 1.0, angle, {2.0, -1.0});
  pts = rect.uv;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0.05, 0.95);
  for (int i = 0; i < 50; ++i) {
    const double a = 3.0 * u(rng), b = u(rng);
    pts.emplace_back(2.0 + std::cos(angle) * a - std::sin(angle) * b,
                     -1.0 + std::sin(angle) * a + std::cos(angle) * b);
  }
  const OrientedRect r = min_area_rectangle(pts);
  EXPECT_NEAR(r.width * r.height, 3.0, 1e-9);
  EXPECT_NEAR(std::max(r.width, r.height), 3.0, 1e-9);
  // The side directions are the rectangle's, up to quarter turns.
  const double turns = (r.angle - angle) / (M_PI / 2);
  EXPECT_NEAR(turns, std::round(turns), 1e-9);
}

TEST(MinAreaRectangle, TriangleIsTwiceItsArea) {
  // For any triangle the optimum lies on the longest side: area = 2 × triangle area.
  const std::vector<Vector2d> tri = {{0.3, 0.1}, {2.9, 1.2}, {1.1, 2.4}};
  const OrientedRect r = min_area_rectangle(tri);
  EXPECT_NEAR(r.width * r.height, 2.0 * tri_area(tri[0], tri[1], tri[2]), 1e-9);
}

TEST(MinAreaRectangle, MatchesBruteForceOverAngles) {
  std::mt19937 rng(11);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<Vector2d> pts;
    const double sx = 0.2 + std::abs(n(rng)), sy = 0.2 + std::abs(n(rng));
    const int count = 3 + trial * 7;
    for (int i = 0; i < count; ++i) pts.emplace_back(sx * n(rng), sy * n(rng));
    const OrientedRect r = min_area_rectangle(pts);
    double brute = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 20000; ++k) {
      const double a = M_PI / 2 * k / 20000.0;
      const Vector2d e(std::cos(a), std::sin(a)), f(-e.y(), e.x());
      double e0 = 1e300, e1 = -1e300, f0 = 1e300, f1 = -1e300;
      for (const auto& p : pts) {
        e0 = std::min(e0, e.dot(p)), e1 = std::max(e1, e.dot(p));
        f0 = std::min(f0, f.dot(p)), f1 = std::max(f1, f.dot(p));
      }
      brute = std::min(brute, (e1 - e0) * (f1 - f0));
    }
    EXPECT_LE(r.width * r.height, brute * (1 + 1e-12)) << trial;
    EXPECT_GE(r.width * r.height, brute * (1 - 1e-3)) << trial;
  }
}

TEST(MinAreaRectangle, DegenerateInputs) {
  EXPECT_EQ(min_area_rectangle({}).width, 0.0);
  EXPECT_EQ(min_area_rectangle({{1, 2}, {1, 2}}).width, 0.0);
  const OrientedRect seg = min_area_rectangle({{0, 0}, {1, 1}, {2, 2}, {0.5, 0.5}});
  EXPECT_NEAR(seg.width, std::sqrt(8.0), 1e-12);
  EXPECT_EQ(seg.height, 0.0);
}

TEST(PackCharts, RotationGivesMinimumAreaRectangle) {
  const PackOptions options{.resolution = 256, .gutter = 4};
  // A 4×1 rectangle turned by 30°: packed, its bounding box is the rectangle itself.
  const std::vector<PackChart> rect = {rectangle_chart(4.0, 1.0, M_PI / 6)};
  const PackResult r = pack_charts(rect, options);
  const double area = r.packing_efficiency * 256.0 * 256.0;
  EXPECT_NEAR(packed_box_area(r.uv[0], 256) / area, 1.0, 1e-3);
  expect_valid(rect, r, options);
  // A long chart spans the atlas: width 4·D must be close to the 248 texels available.
  EXPECT_GT(4.0 * r.texels_per_unit, 246.0);

  PackChart tri;
  tri.uv = {{0.3, 0.1}, {2.9, 1.2}, {1.1, 2.4}};
  tri.triangles = {{0, 1, 2}};
  tri.surface_area = 1.0;
  const PackResult t = pack_charts({tri}, options);
  const double tarea = t.packing_efficiency * 256.0 * 256.0;
  EXPECT_NEAR(packed_box_area(t.uv[0], 256) / tarea, 2.0, 2e-3);
  expect_valid({tri}, t, options);
}

TEST(PackCharts, OneChartFillsTheAtlas) {
  const PackOptions options{.resolution = 256, .gutter = 4};
  const std::vector<PackChart> charts = {rectangle_chart(2.0, 2.0, 0.3)};
  const PackResult r = pack_charts(charts, options);
  // 248 texels inside the gutter; the chart keeps a margin inside its 248-texel box: side < 247.
  EXPECT_GT(2.0 * r.texels_per_unit, 246.5);
  EXPECT_LT(2.0 * r.texels_per_unit, 247.0);
  EXPECT_GT(r.packing_efficiency, (246.5 * 246.5) / (256.0 * 256.0));
  expect_valid(charts, r, options);
}

TEST(PackCharts, DensityIsCommonAndAreasFollowSurfaceArea) {
  // Same UV shape, different surface areas: packed areas follow the surface areas.
  std::vector<PackChart> charts;
  for (int i = 0; i < 12; ++i) {
    PackChart c = rectangle_chart(1.0 + 0.1 * i, 1.0, 0.2 * i);
    c.surface_area = 0.5 + i;
    charts.push_back(c);
  }
  const PackOptions options{.resolution = 512, .gutter = 3};
  const PackResult r = pack_charts(charts, options);
  expect_valid(charts, r, options);
  double total = 0.0;
  for (const auto& c : charts) total += c.surface_area;
  EXPECT_NEAR(r.packing_efficiency, r.texels_per_unit * r.texels_per_unit * total / (512.0 * 512.0),
              1e-5);
}

struct Measured {
  double outline = 0.0, rectangle = 0.0;
};

Measured pack_both(const std::vector<PackChart>& charts, int resolution, int gutter,
                   const char* name) {
  Measured m;
  for (const PackShape shape : {PackShape::kOutline, PackShape::kRectangle}) {
    const PackOptions options{.resolution = resolution, .gutter = gutter, .shape = shape};
    const PackResult r = pack_charts(charts, options);
    expect_valid(charts, r, options);
    (shape == PackShape::kOutline ? m.outline : m.rectangle) = r.packing_efficiency;
    std::printf("[pack] %s: %zu charts, %d², gutter %d, %s: efficiency %.3f, %d passes\n", name,
                charts.size(), resolution, gutter,
                shape == PackShape::kOutline ? "outline" : "rectangle", r.packing_efficiency,
                r.passes);
  }
  return m;
}

TEST(PackCharts, SphereAxisCharts) {
  const std::vector<PackChart> charts = axis_charts(make_icosphere(4));
  ASSERT_EQ(charts.size(), 6u);
  const Measured m = pack_both(charts, 1024, 4, "icosphere(4)");
  // Six near-square charts: any packing is close to a 3 × 2 grid (2/3 of a square).
  EXPECT_GT(m.outline, 0.58);
  EXPECT_GT(m.rectangle, 0.54);
}

TEST(PackCharts, SpotAxisCharts) {
  const Mesh spot = read_mesh(E3D_EXAMPLES_DIR "/spot/spot.obj");
  const std::vector<PackChart> charts = axis_charts(spot);
  ASSERT_GT(charts.size(), 10u);
  const Measured m = pack_both(charts, 1024, 4, "spot");
  EXPECT_GT(m.outline, 0.62);
  EXPECT_GT(m.outline, m.rectangle + 0.08);
}

TEST(PackCharts, FuzeAxisCharts) {
  const Mesh fuze = read_mesh(E3D_TEST_DATA_DIR "/fuze/fuze.obj");
  const std::vector<PackChart> charts = axis_charts(fuze);
  ASSERT_EQ(charts.size(), 8u);
  const Measured m = pack_both(charts, 1024, 4, "fuze");
  EXPECT_GT(m.outline, 0.53);
  EXPECT_GT(m.outline, m.rectangle);
}

// A U-shaped chart of size 4s × 4s with a 2s × 3s notch, turned by a.
PackChart u_chart(double s, double a) {
  PackChart c;
  const double cs = std::cos(a), sn = std::sin(a);
  const Vector2d pts[8] = {{0, 0}, {4, 0}, {4, 4}, {3, 4}, {3, 1}, {1, 1}, {1, 4}, {0, 4}};
  for (const auto& p : pts) {
    c.uv.emplace_back(s * (cs * p.x() - sn * p.y()), s * (sn * p.x() + cs * p.y()));
  }
  c.triangles = {{0, 1, 4}, {0, 4, 5}, {1, 2, 3}, {1, 3, 4}, {0, 5, 6}, {0, 6, 7}};
  c.surface_area = 10.0 * s * s;
  return c;
}

TEST(PackCharts, TenThousandTinyCharts) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<PackChart> charts;
  for (int i = 0; i < 10000; ++i) {
    PackChart c;
    const double s = 0.2 + 2.0 * u(rng) * u(rng);
    if (i % 2 == 0) {
      c = rectangle_chart(s, s * (0.3 + u(rng)), 6.3 * u(rng));
    } else {
      c.uv = {{0, 0}, {s, 0}, {s * u(rng), s * (0.2 + u(rng))}};
      c.triangles = {{0, 1, 2}};
      c.surface_area = uv_area(c);
    }
    c.surface_area *= 0.5 + u(rng);
    charts.push_back(c);
  }
  const PackOptions options{.resolution = 2048, .gutter = 2};
  const PackResult r = pack_charts(charts, options);
  std::printf("[pack] 10k tiny charts, 2048², gutter 2: efficiency %.3f, %d passes\n",
              r.packing_efficiency, r.passes);
  expect_valid(charts, r, options, 1e-3);
  EXPECT_GT(r.packing_efficiency, 0.6);
}

// The mix of the old 100k-chart benchmark (rectangles and U shapes, as from a large mesh) at a
// tenth of the charts, so that it runs with the suite (timing the full size is bench/atlas.cpp's
// job), at 2048² with gutter 2 (the texels per chart of 100k charts at 6500²). Both shapes must
// give valid packings (no texel shared, gutters kept, one density), and the rectangle packing is
// held to a ceiling derived by hand: in kRectangle mode each chart takes at least its minimum-area
// rectangle w × h (a rectangle's own sides; a U's 4s × 4s square, 16/10 of its area), footprints
// are more than g apart and g inside the border, so the rectangles grown by g/2 are disjoint in
// the (R − g)² square: Σ (w D + g)(h D + g) ≤ (R − g)² bounds the density D, and the efficiency is
// D² Σ area / R² (0.637 here; 0.760 without gutters). Measured: rectangle 0.582 (91% of the
// ceiling), outline 0.593 (the notches take small charts).
TEST(PackCharts, TenThousandRectanglesAndUShapes) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<PackChart> charts;
  double area = 0.0, sum_wh = 0.0, sum_w_plus_h = 0.0;
  for (int i = 0; i < 10000; ++i) {
    const double s = 0.2 + 2.0 * u(rng) * u(rng);
    const double h = s * (0.3 + u(rng));
    PackChart c = rectangle_chart(s, h, 6.3 * u(rng));
    double bw = s, bh = h;
    if (i % 2 == 1) {
      c = u_chart(0.3 * s, u(rng));
      bw = bh = 4.0 * 0.3 * s;
    }
    area += c.surface_area;
    sum_wh += bw * bh;
    sum_w_plus_h += bw + bh;
    charts.push_back(c);
  }
  const int resolution = 2048, gutter = 2;
  const double g = gutter, R = resolution;
  // a D² + b D + c = 0 at the largest density the disjoint grown rectangles allow.
  const double a = sum_wh, b = g * sum_w_plus_h, c = 10000 * g * g - (R - g) * (R - g);
  const double d_max = (-b + std::sqrt(b * b - 4 * a * c)) / (2 * a);
  const double ceiling = d_max * d_max * area / (R * R);
  std::printf("[pack] rectangle ceiling %.4f\n", ceiling);
  const Measured m = pack_both(charts, resolution, gutter, "10k rectangles and U shapes");
  EXPECT_LE(m.rectangle, ceiling);
  EXPECT_GT(m.rectangle, 0.85 * ceiling);
  EXPECT_GT(m.outline, m.rectangle);
}

TEST(PackCharts, ConcaveChartsTakeSmallerOnesInTheirNotches) {
  std::vector<PackChart> charts;
  for (int i = 0; i < 12; ++i) charts.push_back(u_chart(1.0, 0.3 * i));
  for (int i = 0; i < 40; ++i) charts.push_back(rectangle_chart(1.2, 1.0 + 0.02 * i, 0.1 * i));
  const Measured m = pack_both(charts, 512, 2, "U shapes and squares");
  // Rectangles waste the notch (6/16 of each U's box); outlines with pockets fill it.
  EXPECT_GT(m.outline, m.rectangle + 0.05);
  EXPECT_GT(m.outline, 0.66);
}

TEST(PackCharts, GutterZeroStillSharesNoTexel) {
  std::vector<PackChart> charts;
  for (int i = 0; i < 200; ++i) charts.push_back(rectangle_chart(1.0 + 0.01 * i, 0.5, 0.7 * i));
  const PackOptions options{.resolution = 256, .gutter = 0};
  const PackResult r = pack_charts(charts, options);
  expect_valid(charts, r, options);
  EXPECT_GT(r.packing_efficiency, 0.6);
}

TEST(PackCharts, DegenerateCharts) {
  std::vector<PackChart> charts;
  charts.push_back(rectangle_chart(1.0, 1.0, 0.0));  // 0: ordinary
  PackChart collinear;                               // 1: zero UV area
  collinear.uv = {{0, 0}, {1, 1}, {2, 2}};
  collinear.triangles = {{0, 1, 2}};
  collinear.surface_area = 0.3;
  charts.push_back(collinear);
  PackChart single;  // 2: one triangle
  single.uv = {{5, 5}, {6, 5}, {5, 7}};
  single.triangles = {{0, 1, 2}};
  single.surface_area = 0.25;
  charts.push_back(single);
  PackChart point;  // 3: coincident vertices
  point.uv = {{1, 1}, {1, 1}, {1, 1}};
  point.triangles = {{0, 1, 2}};
  point.surface_area = 0.0;
  charts.push_back(point);
  charts.emplace_back();  // 4: empty
  PackChart loose;        // 5: vertices without triangles
  loose.uv = {{0, 0}, {3, 4}};
  charts.push_back(loose);
  PackChart flat = rectangle_chart(2.0, 1.0, 0.1);  // 6: UV area but no surface area
  flat.surface_area = 0.0;
  charts.push_back(flat);
  PackChart extra = rectangle_chart(1.0, 2.0, 0.5);  // 7: an unused vertex far away
  extra.uv.emplace_back(40.0, -30.0);
  charts.push_back(extra);

  const PackOptions options{.resolution = 128, .gutter = 2};
  const PackResult r = pack_charts(charts, options);
  expect_valid(charts, r, options);
  EXPECT_TRUE(r.uv[4].empty());
  for (const int c : {1, 3, 5, 6}) {
    ASSERT_FALSE(r.uv[c].empty());
    for (const auto& p : r.uv[c]) EXPECT_EQ(p, r.uv[c][0]) << c;
    // At a texel centre.
    const Vector2f t = r.uv[c][0] * 128.0f;
    EXPECT_NEAR(t.x() - std::floor(t.x()), 0.5f, 1e-3f) << c;
    EXPECT_NEAR(t.y() - std::floor(t.y()), 0.5f, 1e-3f) << c;
  }
  // The single triangle keeps its share: area 0.25 × D².
  const auto& s = r.uv[2];
  const double a =
      tri_area(s[0].cast<double>(), s[1].cast<double>(), s[2].cast<double>()) * 128 * 128;
  EXPECT_NEAR(a / (0.25 * r.texels_per_unit * r.texels_per_unit), 1.0, 1e-4);

  // Only degenerate charts: each one texel, density 0.
  const PackResult d = pack_charts({collinear, point, loose}, options);
  expect_valid({collinear, point, loose}, d, options);
  EXPECT_EQ(d.packing_efficiency, 0.0);
}

TEST(PackCharts, BadInputThrows) {
  const PackChart good = rectangle_chart(1.0, 1.0, 0.0);
  auto with = [&](auto change) {
    PackChart c = good;
    change(c);
    return std::vector<PackChart>{good, c};
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_THROW((void)pack_charts(with([&](PackChart& c) { c.uv[1].x() = nan; })), InputError);
  EXPECT_THROW((void)pack_charts(with([&](PackChart& c) { c.uv[2].y() = -inf; })), InputError);
  EXPECT_THROW((void)pack_charts(with([&](PackChart& c) { c.surface_area = nan; })), InputError);
  EXPECT_THROW((void)pack_charts(with([&](PackChart& c) { c.surface_area = inf; })), InputError);
  EXPECT_THROW((void)pack_charts(with([&](PackChart& c) { c.surface_area = -1.0; })), InputError);
  EXPECT_THROW((void)pack_charts(with([&](PackChart& c) { c.triangles[0][2] = 4; })), InputError);
  EXPECT_THROW((void)pack_charts(with([&](PackChart& c) { c.triangles[1][0] = -1; })), InputError);
  // Areas whose sum overflows: refused; huge but finite ones just pack.
  PackChart big = good;
  big.surface_area = 1.7e308;
  EXPECT_THROW((void)pack_charts({big, big}), InputError);
  big.surface_area = 1e300;
  const std::vector<PackChart> huge = {big, rectangle_chart(2.0, 1.0, 0.3)};
  const PackResult h = pack_charts(huge, {.resolution = 64, .gutter = 2});
  ASSERT_EQ(h.uv.size(), 2u);
  EXPECT_GT(h.packing_efficiency, 0.5);  // all of it the big chart's: the other is a speck
  for (const auto& uv : h.uv) {
    for (const auto& p : uv) EXPECT_TRUE(p.x() >= 0 && p.x() <= 1 && p.y() >= 0 && p.y() <= 1);
  }
  const std::vector<PackChart> one = {good};
  EXPECT_THROW((void)pack_charts(one, {.resolution = 0}), InputError);
  EXPECT_THROW((void)pack_charts(one, {.resolution = 100000}), InputError);
  EXPECT_THROW((void)pack_charts(one, {.resolution = 64, .gutter = -1}), InputError);
  EXPECT_THROW((void)pack_charts(one, {.resolution = 64, .gutter = 32}), InputError);
  EXPECT_THROW((void)pack_charts(one, {.resolution = 64, .threads = -2}), InputError);
  // 16² with gutter 4: a grid of pitch 5 holds 2 × 2 one-texel charts.
  const std::vector<PackChart> four(4, good), five(5, good);
  EXPECT_NO_THROW((void)pack_charts(four, {.resolution = 16, .gutter = 4}));
  try {
    (void)pack_charts(five, {.resolution = 16, .gutter = 4});
    ADD_FAILURE() << "five charts fit into 16² with gutter 4";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("at most 4"), std::string::npos) << e.what();
  }
  const PackResult r = pack_charts(four, {.resolution = 16, .gutter = 4});
  expect_valid(four, r, {.resolution = 16, .gutter = 4});
}

}  // namespace
}  // namespace e3d
