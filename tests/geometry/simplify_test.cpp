#include "geometry/simplify.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <set>
#include <utility>
#include <vector>

#include "core/error.hpp"
#include "core/mesh_check.hpp"
#include "core/primitives.hpp"
#include "seam_checks.hpp"

namespace e3d {
namespace {

using test::expect_wedges_of_input;
using test::face_charts;
using test::key2;
using test::key3;
using test::uv_chart_of_value;
using test::Vec2;
using test::Vec3;
using test::wedge_values;
using test::welded_boundary;

void expect_near_target(const SimplifyReport& r, std::size_t faces_before, double fraction) {
  const double target = std::round(fraction * static_cast<double>(faces_before));
  EXPECT_EQ(r.faces_before, faces_before);
  EXPECT_EQ(r.faces_target, static_cast<std::size_t>(target));
  EXPECT_NEAR(static_cast<double>(r.faces_after), target, 0.05 * target)
      << "faces_after " << r.faces_after << " target " << target;
}

// True when every boundary edge runs along one side of the square [−h, h]².
bool on_square_outline(const std::pair<Vec3, Vec3>& e, float h) {
  const auto& [a, b] = e;
  for (int axis = 0; axis < 2; ++axis) {
    for (const float s : {-h, h}) {
      if (a[static_cast<std::size_t>(axis)] == s && b[static_cast<std::size_t>(axis)] == s) {
        return true;
      }
    }
  }
  return false;
}

double length(const std::pair<Vec3, Vec3>& e) {
  const Eigen::Vector3f a(e.first[0], e.first[1], e.first[2]);
  const Eigen::Vector3f b(e.second[0], e.second[1], e.second[2]);
  return static_cast<double>((a - b).norm());
}

void expect_square_boundary(const Mesh& out, float h) {
  const auto boundary = welded_boundary(out);
  double total = 0.0;
  for (const auto& e : boundary) {
    EXPECT_TRUE(on_square_outline(e, h))
        << "open edge inside the quad (crack) from (" << e.first[0] << ", " << e.first[1]
        << ") to (" << e.second[0] << ", " << e.second[1] << ")";
    total += length(e);
  }
  EXPECT_NEAR(total, 8.0 * h, 1e-4);
}

// The same simplification without the UV refit, whose UVs are the input's values (the value-based
// seam checks need that), after checking that the refit moved UV values only, and by at most
// `max_uv_change` (the fixtures here have UVs affine in the position on each chart, which the refit
// keeps up to rounding).
Mesh without_refit(const Mesh& in, SimplifyOptions options, const Mesh& refit,
                   float max_uv_change = 1e-6f) {
  options.refit_uvs = false;
  SimplifyReport r;
  Mesh plain = simplify_mesh(in, options, &r);
  EXPECT_EQ(r.uv_refit.samples, 0u);
  EXPECT_LE(test::expect_only_uv_values_differ(refit, plain), max_uv_change);
  return plain;
}

Mesh sanitized_copy(Mesh m) {
  const SanitizeReport r = sanitize_mesh(m, "test");
  EXPECT_EQ(r.degenerate_faces_dropped + r.duplicate_faces_dropped, 0u);
  return m;
}

// A quad whose UVs are cut along x = 0: the faces right of the cut use a second copy of their
// UVs shifted by (2, 0), the two sides of the cut being one chart each.
Mesh make_seam_quad(int n) {
  Mesh m = make_quad(0.5f, n);
  const std::size_t nuv = m.uvs.size();
  for (std::size_t i = 0; i < nuv; ++i) m.uvs.push_back(m.uvs[i] + Eigen::Vector2f(2.0f, 0.0f));
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    const Eigen::Vector3f c = (m.positions[static_cast<std::size_t>(m.faces[f][0])] +
                               m.positions[static_cast<std::size_t>(m.faces[f][1])] +
                               m.positions[static_cast<std::size_t>(m.faces[f][2])]) /
                              3.0f;
    if (c.x() > 0.0f) m.uv_faces[f] += Eigen::Vector3i::Constant(static_cast<int>(nuv));
  }
  return m;
}

// Axis-aligned cube of edge 2h, every side an n×n grid, each side its own UV chart in a 3×2
// atlas (with gutters, so UV values of different charts differ) and its own flat normal: UV seams
// and normal creases along all 12 edges. `welded`: the sides share the positions on the edges;
// otherwise every side has its own copies (as in make_cube), coincident but distinct indices.
Mesh make_seam_cube(int n, float h, bool welded) {
  Mesh m;
  const Eigen::Vector3f sides[6][3] = {
      {{1, 0, 0}, {0, 0, -1}, {0, 1, 0}}, {{-1, 0, 0}, {0, 0, 1}, {0, 1, 0}},
      {{0, 1, 0}, {1, 0, 0}, {0, 0, -1}}, {{0, -1, 0}, {1, 0, 0}, {0, 0, 1}},
      {{0, 0, 1}, {1, 0, 0}, {0, 1, 0}},  {{0, 0, -1}, {-1, 0, 0}, {0, 1, 0}}};
  std::map<std::array<int, 3>, int> lattice;
  for (int s = 0; s < 6; ++s) {
    const Eigen::Vector3f &nrm = sides[s][0], &u = sides[s][1], &v = sides[s][2];
    m.normals.push_back(nrm);
    std::vector<int> pid((static_cast<std::size_t>(n) + 1) * (static_cast<std::size_t>(n) + 1));
    std::vector<int> tid(pid.size());
    for (int j = 0; j <= n; ++j) {
      for (int i = 0; i <= n; ++i) {
        const float a = static_cast<float>(i) / static_cast<float>(n);
        const float b = static_cast<float>(j) / static_cast<float>(n);
        const Eigen::Vector3f lp = nrm + (2 * a - 1) * u + (2 * b - 1) * v;  // in [−1, 1]³
        const std::array<int, 3> key{static_cast<int>(std::lround((lp.x() + 1) * n / 2)),
                                     static_cast<int>(std::lround((lp.y() + 1) * n / 2)),
                                     static_cast<int>(std::lround((lp.z() + 1) * n / 2))};
        const std::size_t at = static_cast<std::size_t>(j * (n + 1) + i);
        const auto it = welded ? lattice.find(key) : lattice.end();
        if (it != lattice.end()) {
          pid[at] = it->second;
        } else {
          // Coordinates from the lattice key, so coincident copies are equal to the bit.
          const Eigen::Vector3f p(h * (2.0f * static_cast<float>(key[0]) / n - 1.0f),
                                  h * (2.0f * static_cast<float>(key[1]) / n - 1.0f),
                                  h * (2.0f * static_cast<float>(key[2]) / n - 1.0f));
          m.positions.push_back(p);
          pid[at] = static_cast<int>(m.positions.size()) - 1;
          lattice.emplace(key, pid[at]);
        }
        m.uvs.push_back({(static_cast<float>(s % 3) + 0.05f + 0.9f * a) / 3.0f,
                         (static_cast<float>(s / 3) + 0.05f + 0.9f * (1.0f - b)) / 2.0f});
        tid[at] = static_cast<int>(m.uvs.size()) - 1;
      }
    }
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < n; ++i) {
        const std::size_t c00 = static_cast<std::size_t>(j * (n + 1) + i), c10 = c00 + 1,
                          c01 = c00 + static_cast<std::size_t>(n) + 1, c11 = c01 + 1;
        for (const auto& t : {std::array<std::size_t, 3>{c00, c10, c11}, {c00, c11, c01}}) {
          m.faces.push_back({pid[t[0]], pid[t[1]], pid[t[2]]});
          m.uv_faces.push_back({tid[t[0]], tid[t[1]], tid[t[2]]});
          m.normal_faces.push_back(Eigen::Vector3i::Constant(s));
        }
      }
    }
  }
  m.materials.push_back(Material{.name = "cube"});
  return m;
}

TEST(SimplifyMesh, FineQuadReachesTargetAndKeepsItsSquare) {
  const Mesh in = make_quad(0.5f, 64);
  ASSERT_EQ(in.faces.size(), 8192u);
  SimplifyReport r;
  Mesh out = simplify_mesh(in, {.face_fraction = 0.2}, &r);
  expect_near_target(r, in.faces.size(), 0.2);
  EXPECT_EQ(out.faces.size(), r.faces_after);
  EXPECT_EQ(r.attempts, 1);
  EXPECT_LT(r.error, 1e-6);  // a plane simplifies without deformation
  const Bounds a = bounding_box(in), b = bounding_box(out);
  EXPECT_EQ(a.min, b.min);
  EXPECT_EQ(a.max, b.max);
  expect_square_boundary(out, 0.5f);
  expect_wedges_of_input(in, without_refit(in, {.face_fraction = 0.2}, out));
  // Unused data dropped: every position and UV is referenced, one normal left.
  std::set<int> used_p, used_t;
  for (std::size_t f = 0; f < out.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      used_p.insert(out.faces[f][k]);
      used_t.insert(out.uv_faces[f][k]);
    }
  }
  EXPECT_EQ(used_p.size(), out.positions.size());
  EXPECT_EQ(used_t.size(), out.uvs.size());
  ASSERT_EQ(out.normals.size(), 1u);
  for (std::size_t f = 0; f < out.faces.size(); ++f) {
    EXPECT_GT(face_normal(out, f).z(), 0.9999f) << "face " << f << " flipped";
  }
  EXPECT_EQ(out.materials.size(), in.materials.size());
  sanitized_copy(out);
}

TEST(SimplifyMesh, LockBorderKeepsEveryBoundaryVertex) {
  const Mesh in = make_quad(0.5f, 64);
  SimplifyReport r;
  const Mesh out = simplify_mesh(in, {.face_fraction = 0.2, .lock_border = true}, &r);
  expect_near_target(r, in.faces.size(), 0.2);
  EXPECT_EQ(r.faces_dropped, 0u);  // flat triangles along the border were flipped away
  for (std::size_t f = 0; f < out.faces.size(); ++f) EXPECT_GT(face_normal(out, f).z(), 0.9999f);
  std::size_t on_border = 0;
  for (const auto& p : out.positions) {
    on_border += (std::abs(p.x()) == 0.5f || std::abs(p.y()) == 0.5f) ? 1 : 0;
  }
  EXPECT_EQ(on_border, 4u * 64u);
  expect_square_boundary(out, 0.5f);
}

TEST(SimplifyMesh, UvSeamOfAQuadOnlyCollapsesAlongItself) {
  const Mesh in = make_seam_quad(64);
  const auto chart_of = uv_chart_of_value(in);
  std::set<int> input_charts;
  for (const auto& [uv, chart] : chart_of) input_charts.insert(chart);
  ASSERT_EQ(input_charts.size(), 2u);
  SimplifyReport r;
  const Mesh refit = simplify_mesh(in, {.face_fraction = 0.2}, &r);
  expect_near_target(r, in.faces.size(), 0.2);
  EXPECT_EQ(r.uv_refit.charts, 2u);
  // The checks by UV value on the same result without the refit (which only moves UV values).
  const Mesh out = without_refit(in, {.face_fraction = 0.2}, refit);
  expect_wedges_of_input(in, out);
  // No crack: the only open edges are the outer square, so the seam was never torn open.
  expect_square_boundary(out, 0.5f);
  // No face spans the seam, and each chart's faces stay on their side of x = 0.
  const auto charts = face_charts(out, chart_of);
  const int left_chart = chart_of.at({0.0f, 0.0f});
  std::size_t left = 0, right = 0;
  for (std::size_t f = 0; f < out.faces.size(); ++f) {
    ASSERT_GE(charts[f], 0) << "face " << f << " takes UVs from both sides of the seam";
    for (int k = 0; k < 3; ++k) {
      const float x = out.positions[static_cast<std::size_t>(out.faces[f][k])].x();
      if (charts[f] == left_chart) {
        EXPECT_LE(x, 0.0f);
      } else {
        EXPECT_GE(x, 0.0f);
      }
    }
    (charts[f] == left_chart ? left : right) += 1;
  }
  EXPECT_GT(left, 0u);
  EXPECT_GT(right, 0u);
  // The seam line x = 0 is still fully covered by edges on both sides.
  double seam_left = 0.0, seam_right = 0.0;
  for (std::size_t f = 0; f < out.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f& a = out.positions[static_cast<std::size_t>(out.faces[f][k])];
      const Eigen::Vector3f& b = out.positions[static_cast<std::size_t>(out.faces[f][(k + 1) % 3])];
      if (a.x() == 0.0f && b.x() == 0.0f) {
        (charts[f] == left_chart ? seam_left : seam_right) += static_cast<double>((a - b).norm());
      }
    }
  }
  EXPECT_NEAR(seam_left, 1.0, 1e-5);
  EXPECT_NEAR(seam_right, 1.0, 1e-5);
}

TEST(SimplifyMesh, MaterialBoundaryAndVertexColoursAreKept) {
  Mesh in = make_quad(0.5f, 64);
  in.materials.push_back(Material{.name = "right"});
  for (const auto& f : in.faces) {
    const float cx = (in.positions[static_cast<std::size_t>(f[0])].x() +
                      in.positions[static_cast<std::size_t>(f[1])].x() +
                      in.positions[static_cast<std::size_t>(f[2])].x()) /
                     3.0f;
    in.face_materials.push_back(cx > 0.0f ? 1 : 0);
  }
  for (const auto& p : in.positions) in.colors.push_back({p.x() + 0.5f, p.y() + 0.5f, 0.25f});
  SimplifyReport r;
  const Mesh out = simplify_mesh(in, {.face_fraction = 0.2}, &r);
  expect_near_target(r, in.faces.size(), 0.2);
  ASSERT_EQ(out.face_materials.size(), out.faces.size());
  ASSERT_EQ(out.colors.size(), out.positions.size());
  ASSERT_EQ(out.materials.size(), 2u);
  std::size_t per_material[2] = {0, 0};
  for (std::size_t f = 0; f < out.faces.size(); ++f) {
    const int mat = out.face_materials[f];
    ASSERT_TRUE(mat == 0 || mat == 1);
    ++per_material[mat];
    for (int k = 0; k < 3; ++k) {
      const float x = out.positions[static_cast<std::size_t>(out.faces[f][k])].x();
      if (mat == 0) {
        EXPECT_LE(x, 0.0f);
      } else {
        EXPECT_GE(x, 0.0f);
      }
    }
  }
  EXPECT_GT(per_material[0], 0u);
  EXPECT_GT(per_material[1], 0u);
  for (std::size_t i = 0; i < out.positions.size(); ++i) {
    const Eigen::Vector3f& p = out.positions[i];
    EXPECT_EQ(out.colors[i], Eigen::Vector3f(p.x() + 0.5f, p.y() + 0.5f, 0.25f));
  }
  expect_square_boundary(out, 0.5f);
}

class SeamCube : public ::testing::TestWithParam<bool> {};

TEST_P(SeamCube, StaysClosedFlatAndInsideItsCharts) {
  const Mesh in = sanitized_copy(make_seam_cube(16, 0.5f, GetParam()));
  ASSERT_EQ(in.faces.size(), 6u * 2u * 256u);
  ASSERT_TRUE(welded_boundary(in).empty());
  for (std::size_t f = 0; f < in.faces.size(); ++f) {
    ASSERT_GT(face_normal(in, f).dot(in.normals[static_cast<std::size_t>(in.normal_faces[f][0])]),
              0.9999f);
  }
  const auto chart_of = uv_chart_of_value(in);
  SimplifyReport r;
  const Mesh refit = simplify_mesh(in, {.face_fraction = 0.2}, &r);
  expect_near_target(r, in.faces.size(), 0.2);
  EXPECT_EQ(r.faces_folded, 0u);
  EXPECT_EQ(r.faces_dropped, 0u);
  EXPECT_EQ(r.uv_refit.charts, 6u);
  EXPECT_EQ(r.uv_refit.uv_faces_bad_after, 0u);
  const Mesh out = without_refit(in, {.face_fraction = 0.2}, refit);
  expect_wedges_of_input(in, out);
  EXPECT_TRUE(welded_boundary(out).empty()) << "the closed cube was torn open at a seam";
  const Bounds a = bounding_box(in), b = bounding_box(out);
  EXPECT_EQ(a.min, b.min);
  EXPECT_EQ(a.max, b.max);
  const auto charts = face_charts(out, chart_of);
  ASSERT_EQ(out.normals.size(), 6u);
  for (std::size_t f = 0; f < out.faces.size(); ++f) {
    ASSERT_GE(charts[f], 0) << "face " << f << " spans two UV charts";
    // Each chart is one side: its faces keep the side's normal, geometric and stored.
    const Eigen::Vector3f& stored = out.normals[static_cast<std::size_t>(out.normal_faces[f][0])];
    EXPECT_EQ(out.normal_faces[f][0], out.normal_faces[f][1]);
    EXPECT_EQ(out.normal_faces[f][0], out.normal_faces[f][2]);
    EXPECT_GT(face_normal(out, f).dot(stored), 0.9999f) << "face " << f << " folded over";
  }
  std::set<int> sides_seen(charts.begin(), charts.end());
  EXPECT_EQ(sides_seen.size(), 6u);
}

INSTANTIATE_TEST_SUITE_P(WeldedOrSplitPositions, SeamCube, ::testing::Bool());

TEST(SimplifyMesh, RaisesTheErrorBoundWhenItStalls) {
  const Mesh in = make_icosphere(4);  // curved everywhere: no collapse is free
  SimplifyReport strict;
  simplify_mesh(in, {.face_fraction = 0.2, .max_error = 1e-5}, &strict);
  expect_near_target(strict, in.faces.size(), 0.2);
  EXPECT_GT(strict.attempts, 1);
  EXPECT_GT(strict.error_bound, 1e-5);
  EXPECT_LE(strict.error, strict.error_bound);
  EXPECT_GT(strict.error, 0.0);
  SimplifyReport loose;
  simplify_mesh(in, {.face_fraction = 0.2, .max_error = 0.05}, &loose);
  EXPECT_EQ(loose.attempts, 1);
  EXPECT_LE(loose.error, 0.05);
}

TEST(SimplifyMesh, RepairsTheFoldsMeshoptLeavesOnAFineSphere) {
  // meshopt 0.18 alone leaves 192 of 16,384 faces of this sphere upside down at 20% (and 31
  // back-to-back pairs); the repair leaves at most a handful, counted in the report.
  const Mesh in = make_icosphere(6);
  SimplifyReport r;
  const Mesh out = simplify_mesh(in, {.face_fraction = 0.2}, &r);
  expect_near_target(r, in.faces.size(), 0.2);
  std::size_t inverted = 0;  // the same count a second way: against the radial direction
  for (std::size_t f = 0; f < out.faces.size(); ++f) {
    const Eigen::Vector3f c = out.positions[static_cast<std::size_t>(out.faces[f][0])] +
                              out.positions[static_cast<std::size_t>(out.faces[f][1])] +
                              out.positions[static_cast<std::size_t>(out.faces[f][2])];
    inverted += face_normal(out, f).dot(c.normalized()) < -0.5f ? 1 : 0;
  }
  EXPECT_LE(inverted, out.faces.size() / 2000);
  EXPECT_LE(r.faces_folded, out.faces.size() / 2000);
  EXPECT_EQ(inverted, r.faces_folded);
}

TEST(SimplifyMesh, NeverBreaksSeamsToReachTheTarget) {
  // make_cube: every vertex is a corner where three UV charts meet, so meshopt may collapse
  // nothing; the schedule tries every bound and leaves the cube whole.
  const Mesh in = make_cube();
  SimplifyReport r;
  const Mesh out = simplify_mesh(in, {.face_fraction = 0.2}, &r);
  EXPECT_EQ(r.faces_target, 2u);
  EXPECT_EQ(r.faces_after, 12u);
  EXPECT_DOUBLE_EQ(r.error_bound, 0.05);  // no later attempt did better, the first is kept
  EXPECT_GT(r.attempts, 1);
  EXPECT_TRUE(welded_boundary(out).empty());
}

TEST(SimplifyMesh, FractionOneKeepsEveryFace) {
  const Mesh in = make_seam_quad(8);
  SimplifyReport r;
  const Mesh refit = simplify_mesh(in, {.face_fraction = 1.0}, &r);
  const Mesh out = without_refit(in, {.face_fraction = 1.0}, refit);
  EXPECT_EQ(out.faces.size(), in.faces.size());
  EXPECT_EQ(r.error, 0.0);
  EXPECT_EQ(wedge_values(out), wedge_values(in));
}

TEST(SimplifyMesh, RejectsBadOptionsAndMeshes) {
  const Mesh quad = make_quad(0.5f, 2);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (const double fraction : {0.0, -0.2, 1.5, nan, inf}) {
    EXPECT_THROW(simplify_mesh(quad, {.face_fraction = fraction}), InputError) << fraction;
  }
  for (const double error : {-0.1, nan, inf}) {
    EXPECT_THROW(simplify_mesh(quad, {.max_error = error}), InputError) << error;
  }
  EXPECT_THROW(simplify_mesh(Mesh{}, {}), InputError);
  Mesh bad = quad;
  bad.uv_faces[0][1] = 1000;
  EXPECT_THROW(simplify_mesh(bad, {}), InputError);
  bad = quad;
  bad.normal_faces.pop_back();
  EXPECT_THROW(simplify_mesh(bad, {}), InputError);
}

}  // namespace
}  // namespace e3d
