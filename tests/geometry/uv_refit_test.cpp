#include "geometry/uv_refit.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <set>
#include <vector>

#include "core/error.hpp"
#include "core/primitives.hpp"
#include "geometry/simplify.hpp"
#include "seam_checks.hpp"

namespace e3d {
namespace {

// A smooth, fold-free but clearly non-linear UV map of the quad [−½, ½]² (v down, as make_quad):
// the Jacobian [[1, ±0.5], [±0.5, −1]] has determinant < −0.75 everywhere.
Eigen::Vector2f wavy_uv(const Eigen::Vector3f& p) {
  const double x = p.x(), y = p.y(), k = 2.0 * std::numbers::pi;
  return {static_cast<float>(x + 0.5 + 0.08 * std::sin(k * y)),
          static_cast<float>(0.5 - y + 0.08 * std::sin(k * x))};
}

Mesh wavy_quad(int n) {
  Mesh m = make_quad(0.5f, n);  // uv_faces = faces, one UV per position
  for (std::size_t i = 0; i < m.positions.size(); ++i) m.uvs[i] = wavy_uv(m.positions[i]);
  return m;
}

// Area-weighted RMS, over 7 points per face (corners, edge midpoints, centroid), of the difference
// between the mesh's interpolated UV and the analytic map at the point (plus (2, 0) on faces of the
// second chart of the seam test, whose UVs have u > 1.5).
double rms_vs_analytic(const Mesh& m) {
  static constexpr double kB[7][3] = {{1, 0, 0},
                                      {0, 1, 0},
                                      {0, 0, 1},
                                      {.5, .5, 0},
                                      {0, .5, .5},
                                      {.5, 0, .5},
                                      {1.0 / 3, 1.0 / 3, 1.0 / 3}};
  static constexpr double kW[7] = {1.0 / 20, 1.0 / 20, 1.0 / 20, 2.0 / 15,
                                   2.0 / 15, 2.0 / 15, 9.0 / 20};
  double se = 0.0, wsum = 0.0;
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    const double area = face_area(m, f);
    const Eigen::Vector2f shift(
        m.uvs[static_cast<std::size_t>(m.uv_faces[f][0])].x() > 1.5f ? 2.0f : 0.0f, 0.0f);
    for (int r = 0; r < 7; ++r) {
      Eigen::Vector3f p = Eigen::Vector3f::Zero();
      Eigen::Vector2f uv = Eigen::Vector2f::Zero();
      for (int k = 0; k < 3; ++k) {
        const auto b = static_cast<float>(kB[r][k]);
        p += b * m.positions[static_cast<std::size_t>(m.faces[f][k])];
        uv += b * m.uvs[static_cast<std::size_t>(m.uv_faces[f][k])];
      }
      se += kW[r] * area * static_cast<double>((uv - wavy_uv(p) - shift).squaredNorm());
      wsum += kW[r] * area;
    }
  }
  return std::sqrt(se / wsum);
}

TEST(UvRefit, RecoversANonLinearMapOfASimplifiedQuad) {
  const Mesh in = wavy_quad(64);
  SimplifyReport plain_report, refit_report;
  const Mesh plain = simplify_mesh(in, {.face_fraction = 0.2, .refit_uvs = false}, &plain_report);
  const Mesh refit = simplify_mesh(in, {.face_fraction = 0.2}, &refit_report);
  const double before = rms_vs_analytic(plain), after = rms_vs_analytic(refit);
  const UvRefitReport& r = refit_report.uv_refit;
  std::printf(
      "wavy quad, 8192 -> %zu faces: RMS UV error vs the analytic map %.3g -> %.3g (%.1fx); "
      "refit residual %.3g -> %.3g UV units from %zu of %zu samples, %zu flipped, %zu pinned\n",
      refit.faces.size(), before, after, before / after, r.rms_before, r.rms_after, r.samples_used,
      r.samples, r.uv_faces_flipped, r.uvs_pinned);
  EXPECT_EQ(plain_report.uv_refit.samples, 0u);  // refit off: nothing reported
  // The refit moves UV values only.
  test::expect_only_uv_values_differ(refit, plain);
  EXPECT_EQ(r.charts, 1u);
  EXPECT_EQ(r.samples, 7u * 8192u);
  EXPECT_EQ(r.samples_used, r.samples);  // a plane: every sample lies on the simplified quad
  EXPECT_FALSE(r.rms_in_texels);         // make_quad's material has no texture
  EXPECT_EQ(r.uv_faces_bad_after, 0u);
  EXPECT_LT(r.rms_after, r.rms_before);
  // Measured: 0.00224 -> 0.00127 UV units (1.8x). The faces lie in the plane and the kept UVs are
  // exact at the kept vertices, so "before" is the map's linear interpolant on the coarse faces and
  // "after" its least-squares fit: for a smooth map the two differ by about this factor (what is
  // left is the error of a linear function over each face, the wave being 0.16 of the quad wide).
  EXPECT_LT(after, before / 1.5);
}

TEST(UvRefit, LeavesAnExactMapAsItIs) {
  // make_quad's UVs are affine in the position: the kept UVs are already exact, and stay so.
  const Mesh in = make_quad(0.5f, 32);
  const Mesh plain = simplify_mesh(in, {.face_fraction = 0.2, .refit_uvs = false});
  SimplifyReport report;
  const Mesh refit = simplify_mesh(in, {.face_fraction = 0.2}, &report);
  EXPECT_LE(test::expect_only_uv_values_differ(refit, plain), 1e-6f);
  EXPECT_LT(report.uv_refit.rms_before, 1e-6);
  EXPECT_EQ(report.uv_refit.uv_faces_flipped, 0u);
}

// Original: make_quad(½, 8) with its affine UVs. Simplified: the same square as two triangles on
// the original's corner vertices (same position and UV indices), with wrong UVs at the corners. The
// refit has to recover the affine values at each corner, which it only can if the barycentrics of
// the closest points are attributed to the right corners.
TEST(UvRefit, RecoversTheCornersOfACoarseQuad) {
  const Mesh in = make_quad(0.5f, 8);
  Mesh coarse = in;
  const int c00 = 0, c10 = 8, c01 = 72, c11 = 80;  // (i, j) = (0,0), (8,0), (0,8), (8,8)
  coarse.faces = {{c00, c01, c11}, {c00, c11, c10}};
  coarse.uv_faces = coarse.faces;
  coarse.normal_faces.assign(2, Eigen::Vector3i::Zero());
  const std::array<int, 4> corners{c00, c10, c01, c11};
  const std::array<Eigen::Vector2f, 4> wrong{
      Eigen::Vector2f(0.1f, -0.05f), {0.93f, 0.2f}, {-0.1f, 0.8f}, {0.7f, 1.1f}};
  for (std::size_t k = 0; k < 4; ++k) coarse.uvs[static_cast<std::size_t>(corners[k])] = wrong[k];
  const UvRefitReport r = refit_uvs(in, coarse);
  EXPECT_EQ(r.samples, 7u * 128u);
  EXPECT_EQ(r.samples_used, r.samples);
  EXPECT_EQ(r.uvs_solved, 4u);
  EXPECT_GT(r.rms_before, 0.05);
  EXPECT_LT(r.rms_after, 1e-3);
  for (const int c : corners) {
    const Eigen::Vector2f& expected = in.uvs[static_cast<std::size_t>(c)];
    EXPECT_LT((coarse.uvs[static_cast<std::size_t>(c)] - expected).norm(), 1e-3f)
        << "corner " << c << " expected (" << expected.x() << ", " << expected.y() << ")";
  }
  // UVs no face uses are left untouched.
  for (std::size_t i = 0; i < in.uvs.size(); ++i) {
    if (std::find(corners.begin(), corners.end(), static_cast<int>(i)) == corners.end()) {
      EXPECT_EQ(coarse.uvs[i], in.uvs[i]);
    }
  }
}

// A fan of four triangles around a centre vertex whose position has been dragged across an edge,
// so that one triangle lies folded over its neighbour. The least-squares UVs would copy the fold
// into UV space; the refit has to pin the face's corners instead of flipping it.
TEST(UvRefit, DoesNotFlipUvFaces) {
  const Mesh in = make_quad(0.5f, 8);
  Mesh fan = in;
  const int c00 = 0, c10 = 8, c01 = 72, c11 = 80, centre = 40;            // centre: (i, j) = (4, 4)
  fan.positions[static_cast<std::size_t>(centre)] = {0.3f, 0.65f, 0.0f};  // above the top edge
  fan.faces = {{c00, c01, centre}, {c01, c11, centre}, {c11, c10, centre}, {c10, c00, centre}};
  fan.uv_faces = fan.faces;
  fan.normal_faces.assign(4, Eigen::Vector3i::Zero());
  const UvRefitReport r = refit_uvs(in, fan);
  std::printf(
      "fan: %zu flipped by the first solve, %zu UVs pinned in %d round(s), %zu damped, "
      "%zu kept; bad UV faces %zu -> %zu\n",
      r.uv_faces_flipped, r.uvs_pinned, r.pin_rounds, r.charts_damped, r.charts_kept,
      r.uv_faces_bad_before, r.uv_faces_bad_after);
  EXPECT_EQ(r.uv_faces_bad_before, 0u);  // the UVs on entry are a proper fan around (0.5, 0.5)
  EXPECT_GE(r.uv_faces_flipped, 1u);
  EXPECT_GE(r.uvs_pinned, 3u);
  EXPECT_EQ(r.uv_faces_bad_after, 0u);
  for (std::size_t f = 0; f < fan.faces.size(); ++f) {
    const Eigen::Vector2f a = fan.uvs[static_cast<std::size_t>(fan.uv_faces[f][0])];
    const Eigen::Vector2f b = fan.uvs[static_cast<std::size_t>(fan.uv_faces[f][1])];
    const Eigen::Vector2f c = fan.uvs[static_cast<std::size_t>(fan.uv_faces[f][2])];
    const Eigen::Vector2f e1 = b - a, e2 = c - a;
    // make_quad's faces are counter-clockwise in 3D and clockwise in UV (v down).
    EXPECT_LT(e1.x() * e2.y() - e1.y() * e2.x(), 0.0f) << "UV face " << f << " flipped";
  }
}

TEST(UvRefit, KeepsEveryUvInItsChartAcrossASeam) {
  // make_seam_quad's layout (simplify_test.cpp) with the wavy map: left of x = 0 one chart, right
  // of it a second copy of the UVs shifted by (2, 0).
  Mesh in = wavy_quad(64);
  const std::size_t nuv = in.uvs.size();
  for (std::size_t i = 0; i < nuv; ++i) in.uvs.push_back(in.uvs[i] + Eigen::Vector2f(2.0f, 0.0f));
  for (std::size_t f = 0; f < in.faces.size(); ++f) {
    float cx = 0.0f;
    for (int k = 0; k < 3; ++k) cx += in.positions[static_cast<std::size_t>(in.faces[f][k])].x();
    if (cx > 0.0f) in.uv_faces[f] += Eigen::Vector3i::Constant(static_cast<int>(nuv));
  }
  const auto chart_of = test::uv_chart_of_value(in);
  const Mesh plain = simplify_mesh(in, {.face_fraction = 0.2, .refit_uvs = false});
  SimplifyReport report;
  const Mesh refit = simplify_mesh(in, {.face_fraction = 0.2}, &report);
  EXPECT_EQ(report.uv_refit.charts, 2u);
  EXPECT_GT(report.uv_refit.samples_other_chart, 0u);  // samples at the seam land on the other side
  EXPECT_EQ(report.uv_refit.uv_faces_bad_after, 0u);
  EXPECT_LT(report.uv_refit.rms_after, report.uv_refit.rms_before);
  // Seams intact: uv_faces are the plain result's, whose UV values are the input's, no face of
  // which spans the seam; so every output UV index is in the chart it had in the input.
  test::expect_only_uv_values_differ(refit, plain);
  test::expect_wedges_of_input(in, plain);
  for (const int c : test::face_charts(plain, chart_of)) EXPECT_GE(c, 0);
  // The refit values stay on their side of the atlas (left chart u < 1.5, right chart u > 1.5).
  const auto charts = test::face_charts(plain, chart_of);
  const int left = chart_of.at(test::key2(in.uvs[0]));
  for (std::size_t f = 0; f < refit.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const float u = refit.uvs[static_cast<std::size_t>(refit.uv_faces[f][k])].x();
      if (charts[f] == left) {
        EXPECT_LT(u, 1.5f);
      } else {
        EXPECT_GT(u, 1.5f);
      }
    }
  }
  const double before = rms_vs_analytic(plain), after = rms_vs_analytic(refit);
  std::printf(
      "wavy seam quad: RMS UV error vs the analytic map %.3g -> %.3g (%.1fx), %zu of %zu "
      "samples used (%zu landed in the other chart)\n",
      before, after, before / after, report.uv_refit.samples_used, report.uv_refit.samples,
      report.uv_refit.samples_other_chart);
  EXPECT_LT(after, before / 1.5);  // measured 1.8x, as without the seam
}

TEST(UvRefit, LeavesAMeshWithoutUvsAlone) {
  const Mesh in = make_icosphere(3);  // no UVs
  ASSERT_FALSE(in.has_uvs());
  SimplifyReport on, off;
  const Mesh refit = simplify_mesh(in, {.face_fraction = 0.2}, &on);
  const Mesh plain = simplify_mesh(in, {.face_fraction = 0.2, .refit_uvs = false}, &off);
  EXPECT_EQ(test::expect_only_uv_values_differ(refit, plain), 0.0f);
  EXPECT_TRUE(refit.uvs.empty());
  EXPECT_TRUE(refit.uv_faces.empty());
  EXPECT_EQ(on.uv_refit.samples, 0u);
  EXPECT_EQ(on.uv_refit.charts, 0u);
  EXPECT_EQ(on.faces_after, off.faces_after);
  // Called directly: nothing to do, nothing changed.
  Mesh copy = plain;
  const UvRefitReport r = refit_uvs(in, copy);
  EXPECT_EQ(r.samples, 0u);
  EXPECT_EQ(copy.positions, plain.positions);
  EXPECT_EQ(copy.faces, plain.faces);
}

TEST(UvRefit, RejectsBadInput) {
  const Mesh in = make_quad(0.5f, 4);
  const Mesh plain = simplify_mesh(in, {.face_fraction = 0.5, .refit_uvs = false});
  // A simplified mesh whose uv_faces index the original's UV list: plain's own compacted UVs do
  // not (fewer of them).
  ASSERT_LT(plain.uvs.size(), in.uvs.size());
  Mesh m = plain;
  EXPECT_THROW(refit_uvs(in, m), InputError);
  m = in;
  m.uv_faces[0][1] = 1000;
  EXPECT_THROW(refit_uvs(in, m), InputError);
  m = in;
  m.uv_faces.pop_back();
  EXPECT_THROW(refit_uvs(in, m), InputError);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const double bad : {0.0, -1.0, nan}) {
    m = in;
    EXPECT_THROW(refit_uvs(in, m, {.max_distance = bad}), InputError) << bad;
    EXPECT_THROW(refit_uvs(in, m, {.regularization = bad}), InputError) << bad;
    EXPECT_THROW(simplify_mesh(in, {.uv_refit = {.regularization = bad}}), InputError) << bad;
  }
  // A face with UVs from two charts: a broken seam.
  Mesh two = in;
  const std::size_t nuv = two.uvs.size();
  for (std::size_t i = 0; i < nuv; ++i) two.uvs.push_back(two.uvs[i] + Eigen::Vector2f(2, 0));
  for (std::size_t f = 0; f < two.faces.size() / 2; ++f) {
    two.uv_faces[f] += Eigen::Vector3i::Constant(static_cast<int>(nuv));
  }
  m = two;
  ASSERT_NO_THROW(refit_uvs(two, m));
  // Face 8 is the first of cell (0, 1), the row above the cut: corners (0, 1), (0, 2), (1, 2).
  // Its corner (0, 2) lies on the cut, where the faces below use the unshifted UV index.
  m = two;
  ASSERT_EQ(m.faces[8], Eigen::Vector3i(5, 10, 11));
  m.uv_faces[8][1] -= static_cast<int>(nuv);
  EXPECT_THROW(refit_uvs(two, m), InputError);
}

}  // namespace
}  // namespace e3d
