// Geometry metrics of the evaluation (issue 7) against analytic fixtures: a sphere against itself
// and shifted, two triangles of known areas, tilted planes, boxes of known overlap.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>

#include "core/error.hpp"
#include "core/primitives.hpp"
#include "eval/geometry_metrics.hpp"

namespace e3d {
namespace {

Mesh shifted(Mesh mesh, const Eigen::Vector3f& t) {
  for (Eigen::Vector3f& p : mesh.positions) p += t;
  return mesh;
}

TEST(SampleSurface, PointsLieOnTheSurfaceWithUnitNormalsAndAreReproducible) {
  const Mesh sphere = make_icosphere(4, 0.5f);
  const SurfaceSamples a = sample_surface(sphere, 5000, 7);
  ASSERT_EQ(a.points.size(), 5000u);
  ASSERT_EQ(a.normals.size(), 5000u);
  for (std::size_t i = 0; i < a.points.size(); ++i) {
    // On a face of the inscribed polyhedron: within the chord error of the sphere.
    EXPECT_LE(a.points[i].norm(), 0.5f + 1e-5f);
    EXPECT_GE(a.points[i].norm(), 0.49f);
    EXPECT_NEAR(a.normals[i].norm(), 1.0f, 1e-5f);
    EXPECT_GT(a.normals[i].dot(a.points[i]), 0.0f);  // outward (counter-clockwise winding)
  }
  const SurfaceSamples b = sample_surface(sphere, 5000, 7);
  EXPECT_EQ(a.points, b.points);
  const SurfaceSamples c = sample_surface(sphere, 5000, 8);
  EXPECT_NE(a.points, c.points);
}

TEST(SampleSurface, FacesAreChosenInProportionToTheirArea) {
  // Two disjoint right triangles of areas 0.5 and 1.5 (legs 1×1 and 1×3), plus a degenerate one.
  Mesh mesh;
  mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {5, 0, 0}, {6, 0, 0},
                    {5, 3, 0}, {9, 9, 9}, {9, 9, 9}, {9, 9, 9}};
  mesh.faces = {{0, 1, 2}, {3, 4, 5}, {6, 7, 8}};
  const SurfaceSamples s = sample_surface(mesh, 40000, 1);
  int first = 0;
  int second = 0;
  for (const Eigen::Vector3f& p : s.points) {
    if (p.x() < 2.0f) {
      ++first;
      EXPECT_LE(p.x() + p.y(), 1.0f + 1e-5f);  // inside the first triangle
    } else if (p.x() < 7.0f) {
      ++second;
    }
  }
  EXPECT_EQ(first + second, 40000);  // the zero-area face is never chosen
  // Binomial(40000, 0.25): σ ≈ 87, so ±400 is > 4σ.
  EXPECT_NEAR(first, 10000, 400);
  // Uniform within a face: the centroid of the big triangle's samples is its centroid (16/3, 1).
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3f& p : s.points) {
    if (p.x() >= 2.0f) centroid += p.cast<double>();
  }
  centroid /= second;
  EXPECT_NEAR(centroid.x(), 16.0 / 3.0, 0.01);
  EXPECT_NEAR(centroid.y(), 1.0, 0.02);
}

TEST(SampleSurface, RefusesBadInput) {
  EXPECT_THROW(sample_surface(make_quad(), 0, 0), InputError);
  Mesh flat;
  flat.positions = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  flat.faces = {{0, 1, 2}};
  EXPECT_THROW(sample_surface(flat, 10, 0), InputError);
  EXPECT_THROW(sample_surface(Mesh{}, 10, 0), InputError);
}

TEST(CompareSamples, AModelAgainstItselfIsPerfect) {
  const Mesh sphere = make_icosphere(3, 0.5f);
  const SurfaceSamples s = sample_surface(sphere, 20000, 3);
  const GeometryMetrics m = compare_samples(s, s, 0.01);
  EXPECT_EQ(m.chamfer_l2, 0.0);
  EXPECT_EQ(m.chamfer_l1, 0.0);
  EXPECT_NEAR(m.normal_consistency, 1.0, 1e-6);
  EXPECT_EQ(m.precision, 1.0);
  EXPECT_EQ(m.recall, 1.0);
  EXPECT_EQ(m.fscore, 1.0);
  EXPECT_EQ(m.threshold, 0.01);
}

// A sphere of radius r against itself shifted by t (|t| < r): a point p of the shifted sphere is
// at distance | |p − c| − r | from the other, and with u = cos θ uniform on [−1, 1],
//   E[d²] = E|p − c|² − 2r E|p − c| + r² = (r² + t²) − 2r (r + t²/(3r)) + r² = t²/3,
// the same in both directions, so Chamfer-L2 = t²/3. d < τ holds for u in an interval of length
// 2τ/t, so precision = recall = F-score = τ/t (τ < t). Sample-to-sample distances exceed the
// point-to-surface ones by about the sample spacing, hence the tolerances.
TEST(CompareSamples, ShiftedSphereGivesTheAnalyticChamferAndFscore) {
  const float r = 0.5f;
  const double t = 0.06;
  const Mesh sphere = make_icosphere(5, r);
  const SurfaceSamples a = sample_surface(sphere, 60000, 11);
  const SurfaceSamples b =
      sample_surface(shifted(sphere, {0.0f, static_cast<float>(t), 0.0f}), 60000, 12);
  const double tau = 0.015;
  const GeometryMetrics m = compare_samples(a, b, tau);
  EXPECT_NEAR(m.chamfer_l2, t * t / 3.0, 0.05 * t * t / 3.0);
  EXPECT_NEAR(m.precision, tau / t, 0.03);
  EXPECT_NEAR(m.recall, tau / t, 0.03);
  EXPECT_NEAR(m.fscore, tau / t, 0.03);
  // E|d| = t/2 to first order in t/r (d ≈ t|u|).
  EXPECT_NEAR(m.chamfer_l1, t / 2.0, 0.06 * t);
  // Nearest normals differ by at most the angle the shift subtends: still nearly parallel.
  EXPECT_GT(m.normal_consistency, 0.98);
  EXPECT_LT(m.normal_consistency, 1.0);
}

TEST(CompareSamples, ChamferGrowsQuadraticallyWithTheShift) {
  const Mesh sphere = make_icosphere(4, 0.5f);
  const SurfaceSamples ref = sample_surface(sphere, 30000, 1);
  const auto chamfer = [&](float t) {
    return compare_samples(sample_surface(shifted(sphere, {t, 0, 0}), 30000, 2), ref, 0.01)
        .chamfer_l2;
  };
  const double c1 = chamfer(0.04f);
  const double c2 = chamfer(0.08f);
  EXPECT_NEAR(c2 / c1, 4.0, 0.3);
}

TEST(CompareSamples, NormalConsistencyOfATiltedPlaneIsTheCosine) {
  // All normals of each quad agree, so every nearest neighbour pairs normals α apart.
  const Mesh plane = make_quad(0.5f, 4);
  Mesh tilted = plane;
  const double alpha = 30.0 * std::numbers::pi / 180.0;
  const Eigen::Matrix3f rot =
      Eigen::AngleAxisf(static_cast<float>(alpha), Eigen::Vector3f::UnitX()).toRotationMatrix();
  for (Eigen::Vector3f& p : tilted.positions) p = rot * p;
  const GeometryMetrics m =
      compare_samples(sample_surface(tilted, 5000, 1), sample_surface(plane, 5000, 2), 0.01);
  EXPECT_NEAR(m.normal_consistency, std::cos(alpha), 1e-4);
  // Flipping the winding of one changes nothing: the cosine is taken in absolute value.
  Mesh flipped = plane;
  for (Eigen::Vector3i& f : flipped.faces) std::swap(f[1], f[2]);
  const GeometryMetrics same =
      compare_samples(sample_surface(flipped, 5000, 1), sample_surface(plane, 5000, 1), 0.01);
  EXPECT_NEAR(same.normal_consistency, 1.0, 1e-6);
}

TEST(CompareSamples, RefusesBadInput) {
  const SurfaceSamples s = sample_surface(make_quad(), 100, 0);
  EXPECT_THROW(compare_samples(SurfaceSamples{}, s, 0.01), InputError);
  EXPECT_THROW(compare_samples(s, SurfaceSamples{}, 0.01), InputError);
  SurfaceSamples odd = s;
  odd.normals.pop_back();
  EXPECT_THROW(compare_samples(odd, s, 0.01), InputError);
  EXPECT_THROW(compare_samples(s, s, 0.0), InputError);
  EXPECT_THROW(compare_samples(s, s, std::numeric_limits<double>::quiet_NaN()), InputError);
}

TEST(BoxIou, KnownOverlaps) {
  const Bounds unit{{0, 0, 0}, {1, 1, 1}};
  EXPECT_DOUBLE_EQ(box_iou(unit, unit), 1.0);
  // Shifted by half along x: intersection 0.5, union 1.5.
  EXPECT_NEAR(box_iou(unit, {{0.5f, 0, 0}, {1.5f, 1, 1}}), 1.0 / 3.0, 1e-6);
  // A box inside another with 1/8 of its volume.
  EXPECT_NEAR(box_iou(unit, {{0, 0, 0}, {0.5f, 0.5f, 0.5f}}), 0.125, 1e-6);
  EXPECT_EQ(box_iou(unit, {{2, 2, 2}, {3, 3, 3}}), 0.0);
  // Flat boxes have no volume; inflated they overlap.
  const Bounds flat{{0, 0, 0}, {1, 1, 0}};
  EXPECT_EQ(box_iou(flat, flat), 0.0);
  EXPECT_DOUBLE_EQ(box_iou(inflate(flat, 0.01f), inflate(flat, 0.01f)), 1.0);
  const Bounds grown = inflate(unit, 0.5f);
  EXPECT_EQ(grown.min, Eigen::Vector3f::Constant(-0.5f));
  EXPECT_EQ(grown.max, Eigen::Vector3f::Constant(1.5f));
}

Image constant_normals(int h, int w, const Eigen::Vector3f& n) {
  Image img(h, w, 3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) img.at(y, x, c) = n[c];
    }
  }
  return img;
}

TEST(NormalAngle, MeanAngleOverTheCommonForeground) {
  const double a = 30.0 * std::numbers::pi / 180.0;
  const Image up = constant_normals(8, 8, {0, 0, 1});
  Image tilted =
      constant_normals(8, 8, {static_cast<float>(std::sin(a)), 0, static_cast<float>(std::cos(a))});
  const Image all(8, 8, 1, 1.0f);
  EXPECT_NEAR(normal_angle_deg(up, all, tilted, all), 30.0, 1e-4);
  EXPECT_NEAR(normal_angle_deg(up, all, up, all), 0.0, 1e-6);
  // Half the pixels at 30°, the other half opposite (180°); only the left half in one mask.
  for (int y = 0; y < 8; ++y) {
    for (int x = 4; x < 8; ++x) {
      for (int c = 0; c < 3; ++c) tilted.at(y, x, c) = -up.at(y, x, c);
    }
  }
  EXPECT_NEAR(normal_angle_deg(up, all, tilted, all), 105.0, 1e-4);
  Image left(8, 8, 1, 0.0f);
  for (int y = 0; y < 8; ++y) {
    for (int x = 0; x < 4; ++x) left.at(y, x) = 1.0f;
  }
  EXPECT_NEAR(normal_angle_deg(up, left, tilted, all), 30.0, 1e-4);
  EXPECT_NEAR(normal_angle_deg(up, all, tilted, left), 30.0, 1e-4);
  const Image none(8, 8, 1, 0.0f);
  EXPECT_TRUE(std::isnan(normal_angle_deg(up, none, tilted, all)));
}

TEST(NormalAngle, RefusesMismatchedMaps) {
  const Image n8(8, 8, 3);
  const Image n9(9, 8, 3);
  const Image m8(8, 8, 1);
  EXPECT_THROW(normal_angle_deg(n8, m8, n9, m8), InputError);
  EXPECT_THROW(normal_angle_deg(n8, m8, n8, Image(8, 8, 3)), InputError);
  EXPECT_THROW(normal_angle_deg(Image{}, m8, n8, m8), InputError);
}

}  // namespace
}  // namespace e3d
