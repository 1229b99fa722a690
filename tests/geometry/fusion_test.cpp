#include "geometry/fusion.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <random>
#include <set>
#include <utility>
#include <vector>

#include "core/error.hpp"
#include "core/mesh_stats.hpp"
#include "core/primitives.hpp"
#include "core/transform.hpp"
#include "geometry/unproject.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"

namespace e3d {
namespace {

// The reduced sizes of these tests (the library defaults are 1M points at depth 9).
constexpr std::int64_t kTestPoints = 200'000;
constexpr int kTestDepth = 7;
// Poisson on one thread: Open3D's PoissonRecon runs thousands of short OpenMP loops, and on a
// machine busy with other work every barrier waits for a descheduled thread (measured here:
// 6 s on one thread, 96 s on two at a load of 10 on 2 cores).
constexpr int kPoissonThreads = 1;

Eigen::Vector3d centroid(const Mesh& m, std::size_t f) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k)
    c += m.positions[static_cast<std::size_t>(m.faces[f][k])].cast<double>();
  return c / 3.0;
}

double signed_volume(const Mesh& m) {
  double v = 0.0;
  for (const auto& t : m.faces) {
    const Eigen::Vector3d a = m.positions[static_cast<std::size_t>(t[0])].cast<double>();
    const Eigen::Vector3d b = m.positions[static_cast<std::size_t>(t[1])].cast<double>();
    const Eigen::Vector3d c = m.positions[static_cast<std::size_t>(t[2])].cast<double>();
    v += a.dot(b.cross(c)) / 6.0;
  }
  return v;
}

// Nearest-neighbour distances to a point set through a uniform grid: rings of cells are searched
// outward until the best distance found is within the ring already covered.
class PointGrid {
 public:
  PointGrid(const std::vector<Eigen::Vector3f>& points, double cell)
      : points_(points), cell_(cell) {
    lo_ = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo_;
    for (const auto& p : points) {
      lo_ = lo_.cwiseMin(p.cast<double>());
      hi = hi.cwiseMax(p.cast<double>());
    }
    for (int k = 0; k < 3; ++k) dims_[k] = static_cast<int>((hi[k] - lo_[k]) / cell_) + 1;
    std::vector<std::size_t> count(cells() + 1, 0);
    for (const auto& p : points) ++count[index(cell_of(p.cast<double>())) + 1];
    for (std::size_t i = 1; i < count.size(); ++i) count[i] += count[i - 1];
    start_ = count;
    order_.resize(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
      order_[count[index(cell_of(points[i].cast<double>()))]++] = static_cast<int>(i);
    }
  }

  double nearest(const Eigen::Vector3d& q) const {
    const std::array<int, 3> c = cell_of(q);
    double best = std::numeric_limits<double>::infinity();
    const int max_ring = std::max({dims_[0], dims_[1], dims_[2]});
    for (int ring = 0; ring <= max_ring; ++ring) {
      for (int dx = -ring; dx <= ring; ++dx) {
        for (int dy = -ring; dy <= ring; ++dy) {
          for (int dz = -ring; dz <= ring; ++dz) {
            if (std::max({std::abs(dx), std::abs(dy), std::abs(dz)}) != ring) continue;
            const std::array<int, 3> n{c[0] + dx, c[1] + dy, c[2] + dz};
            if (n[0] < 0 || n[1] < 0 || n[2] < 0 || n[0] >= dims_[0] || n[1] >= dims_[1] ||
                n[2] >= dims_[2]) {
              continue;
            }
            const std::size_t i = index(n);
            for (std::size_t j = start_[i]; j < start_[i + 1]; ++j) {
              best = std::min(
                  best, (points_[static_cast<std::size_t>(order_[j])].cast<double>() - q).norm());
            }
          }
        }
      }
      if (best <= ring * cell_) break;
    }
    return best;
  }

 private:
  std::array<int, 3> cell_of(const Eigen::Vector3d& p) const {
    std::array<int, 3> c{};
    for (int k = 0; k < 3; ++k) {
      c[static_cast<std::size_t>(k)] =
          std::clamp(static_cast<int>(std::floor((p[k] - lo_[k]) / cell_)), 0, dims_[k] - 1);
    }
    return c;
  }
  std::size_t cells() const {
    return static_cast<std::size_t>(dims_[0]) * static_cast<std::size_t>(dims_[1]) *
           static_cast<std::size_t>(dims_[2]);
  }
  std::size_t index(const std::array<int, 3>& c) const {
    return (static_cast<std::size_t>(c[2]) * static_cast<std::size_t>(dims_[1]) +
            static_cast<std::size_t>(c[1])) *
               static_cast<std::size_t>(dims_[0]) +
           static_cast<std::size_t>(c[0]);
  }

  const std::vector<Eigen::Vector3f>& points_;
  double cell_;
  Eigen::Vector3d lo_;
  std::array<int, 3> dims_{};
  std::vector<std::size_t> start_;
  std::vector<int> order_;
};

// max over `from` of the distance to the nearest point of `to`, restricted to `from` points with
// `keep(p)`.
template <typename Keep>
double directed_hausdorff(const std::vector<Eigen::Vector3f>& from, const PointGrid& to,
                          Keep keep) {
  double h = 0.0;
  for (const auto& p : from) {
    if (keep(p)) h = std::max(h, to.nearest(p.cast<double>()));
  }
  return h;
}

// ---------------------------------------------------------------------------------------------
// frontal_faces / remove_faces

TEST(FrontalFaces, CubeFromFrontSeesOnlyTheFrontSide) {
  const Mesh cube = make_cube(1.0f);
  const Camera front = fit_camera(cube, 0.0, 0.0, 64, 64);
  const std::vector<int> faces = frontal_faces(cube, std::span(&front, 1), 0.1);
  ASSERT_EQ(faces.size(), 2u);
  for (const int f : faces) {
    EXPECT_NEAR(face_normal(cube, static_cast<std::size_t>(f)).z(), -1.0f, 1e-6f) << f;
  }
  // From yaw 30 (camera at −X, −Z of the cube) the −Z and −X sides are seen, both frontally.
  const Camera oblique = fit_camera(cube, 30.0, 0.0, 64, 64);
  const std::vector<int> two_sides = frontal_faces(cube, std::span(&oblique, 1), 0.1);
  ASSERT_EQ(two_sides.size(), 4u);
  for (const int f : two_sides) {
    const Eigen::Vector3f n = face_normal(cube, static_cast<std::size_t>(f));
    EXPECT_TRUE(std::abs(n.z() + 1.0f) < 1e-6f || std::abs(n.x() + 1.0f) < 1e-6f) << f;
  }
  // A cosine above both (cos 30° = 0.866 and sin 30° = 0.5) keeps only the −Z side.
  EXPECT_EQ(frontal_faces(cube, std::span(&oblique, 1), 0.7).size(), 2u);
  EXPECT_TRUE(std::is_sorted(two_sides.begin(), two_sides.end()));
}

TEST(FrontalFaces, SphereFromFrontSeesTheFrontHemisphere) {
  const Mesh sphere = make_icosphere(3, 0.5f);  // 1280 faces, ~6 px per edge at 96²
  const Camera front = fit_camera(sphere, 0.0, 0.0, 96, 96);
  const Eigen::Vector3d d = view_direction(front);
  const std::vector<int> faces = frontal_faces(sphere, std::span(&front, 1), 0.1);
  const std::set<int> set(faces.begin(), faces.end());
  ASSERT_EQ(set.size(), faces.size());  // unique
  int expected_surely = 0;
  for (std::size_t f = 0; f < sphere.faces.size(); ++f) {
    const double c = face_normal(sphere, f).cast<double>().dot(d);
    if (set.count(static_cast<int>(f))) {
      EXPECT_LT(centroid(sphere, f).z(), 0.0) << f;  // the camera sits at −Z
      EXPECT_LE(c, -0.1) << f;                       // facing the camera, |n·d| ≥ 0.1
    } else if (c < -0.3) {
      ADD_FAILURE() << "face " << f << " faces the camera (n·d = " << c << ") but was not found";
    }
    expected_surely += c < -0.3 ? 1 : 0;
  }
  EXPECT_GE(static_cast<int>(faces.size()), expected_surely);
  EXPECT_LT(faces.size(), sphere.faces.size() / 2 + 1);
  std::printf("sphere: %zu of %zu faces frontal (%d with n.d < -0.3)\n", faces.size(),
              sphere.faces.size(), expected_surely);
}

TEST(RemoveFaces, KeepsTheRestAndDropsUnusedVertices) {
  const Mesh sphere = make_icosphere(3, 0.5f);
  const Camera front = fit_camera(sphere, 0.0, 0.0, 96, 96);
  const std::vector<int> faces = frontal_faces(sphere, std::span(&front, 1), 0.1);
  const Mesh rest = remove_faces(sphere, faces);
  ASSERT_EQ(rest.faces.size(), sphere.faces.size() - faces.size());
  EXPECT_TRUE(rest.has_normals());
  EXPECT_FALSE(rest.has_uvs());
  // The kept faces are exactly the others, by their corner positions, with their own normals.
  std::set<std::array<float, 9>> expected;
  const std::set<int> removed(faces.begin(), faces.end());
  const auto key = [](const Mesh& m, std::size_t f) {
    std::array<float, 9> k{};
    for (int c = 0; c < 3; ++c) {
      for (int a = 0; a < 3; ++a) {
        k[static_cast<std::size_t>(3 * c + a)] =
            m.positions[static_cast<std::size_t>(m.faces[f][c])][a];
      }
    }
    return k;
  };
  for (std::size_t f = 0; f < sphere.faces.size(); ++f) {
    if (!removed.count(static_cast<int>(f))) expected.insert(key(sphere, f));
  }
  std::vector<char> used(rest.positions.size(), 0);
  for (std::size_t f = 0; f < rest.faces.size(); ++f) {
    EXPECT_TRUE(expected.count(key(rest, f))) << f;
    for (int k = 0; k < 3; ++k) {
      used[static_cast<std::size_t>(rest.faces[f][k])] = 1;
      const Eigen::Vector3f p = rest.positions[static_cast<std::size_t>(rest.faces[f][k])];
      const Eigen::Vector3f n = rest.normals[static_cast<std::size_t>(rest.normal_faces[f][k])];
      EXPECT_NEAR((n - p / 0.5f).norm(), 0.0f, 1e-5f);  // the icosphere's exact normals
    }
  }
  EXPECT_EQ(std::count(used.begin(), used.end(), 1), static_cast<long>(used.size()));
  EXPECT_LT(rest.positions.size(), sphere.positions.size());

  const std::vector<int> bad{static_cast<int>(sphere.faces.size())};
  EXPECT_THROW((void)remove_faces(sphere, bad), InputError);
}

// ---------------------------------------------------------------------------------------------
// Islands and clean

Mesh concat(const Mesh& a, const Mesh& b) {
  Mesh out = a;
  const int off = static_cast<int>(a.positions.size());
  out.positions.insert(out.positions.end(), b.positions.begin(), b.positions.end());
  for (const auto& t : b.faces) out.faces.push_back(t + Eigen::Vector3i::Constant(off));
  out.uvs.clear();
  out.uv_faces.clear();
  out.normals.clear();
  out.normal_faces.clear();
  return out;
}

TEST(Islands, SmallComponentsAreDropped) {
  const Mesh big = make_quad(0.5f, 8);  // diagonal √2, 128 faces
  Mesh tiny = make_quad(0.03f, 2);      // diagonal 0.085, 8 faces
  for (auto& p : tiny.positions) p += Eigen::Vector3f(2.0f, 0.0f, 0.0f);
  Mesh medium = make_quad(0.06f, 1);  // diagonal 0.17, 2 faces
  for (auto& p : medium.positions) p += Eigen::Vector3f(-2.0f, 0.0f, 0.0f);
  const Mesh patch = concat(concat(big, tiny), medium);
  std::int64_t dropped = -1;
  // 5% of a unit-cube mesh's diagonal √3: 0.087 drops the tiny quad only.
  const Mesh kept = drop_small_islands(patch, 0.05 * std::sqrt(3.0), &dropped);
  EXPECT_EQ(dropped, 8);
  EXPECT_EQ(kept.faces.size(), 130u);
  for (const auto& p : kept.positions) EXPECT_LT(p.x(), 1.0f);
  // A larger threshold drops the medium one too; the vertices go with their faces.
  const Mesh only_big = drop_small_islands(patch, 0.2, &dropped);
  EXPECT_EQ(dropped, 10);
  EXPECT_EQ(only_big.faces.size(), 128u);
  EXPECT_EQ(only_big.positions.size(), 81u);
}

// `m` as a triangle soup (three own vertices per face), every copy moved by `jitter`: in a random
// direction, or along its face's normal (copies of one vertex then stay ≥ ~0.1 × jitter apart on
// an icosphere(3), whose adjacent face normals differ by ~0.2 rad).
Mesh soup(const Mesh& m, float jitter, bool along_normal, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Mesh out;
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    const Eigen::Vector3i& t = m.faces[f];
    Eigen::Vector3i s;
    for (int k = 0; k < 3; ++k) {
      s[k] = static_cast<int>(out.positions.size());
      const Eigen::Vector3f dir =
          along_normal ? face_normal(m, f) : Eigen::Vector3f(u(rng), u(rng), u(rng)).normalized();
      out.positions.push_back(m.positions[static_cast<std::size_t>(t[k])] + jitter * dir);
    }
    out.faces.push_back(s);
  }
  return out;
}

// A coarse part next to a dense one: 12 faces of 20,492 (0.06%) but 98% of the area — kept.
TEST(Clean, ComponentsAreMeasuredByArea) {
  Mesh dense = make_icosphere(5, 0.1f);  // 20,480 faces, area 0.126
  for (auto& p : dense.positions) p += Eigen::Vector3f(3.0f, 0.0f, 0.0f);
  const Mesh m = concat(make_cube(1.0f), dense);
  std::int64_t dropped = -1;
  const Mesh clean = clean_mesh(m, 1e-6, 0.01, &dropped);
  EXPECT_EQ(dropped, 0);
  EXPECT_EQ(clean.faces.size(), m.faces.size());
  // A dense part under 1% of the area is dropped however many faces it has (20,480 here).
  Mesh tiny = make_icosphere(5, 0.02f);
  for (auto& p : tiny.positions) p += Eigen::Vector3f(3.0f, 0.0f, 0.0f);
  const Mesh m2 = concat(make_cube(1.0f), tiny);
  const Mesh clean2 = clean_mesh(m2, 1e-6, 0.01, &dropped);
  EXPECT_EQ(dropped, 1);
  EXPECT_EQ(clean2.faces.size(), 12u);
}

TEST(Clean, MergesDuplicatesAndDropsATinyComponent) {
  const Mesh sphere = make_icosphere(3, 0.5f);  // 642 vertices, 1280 faces
  // Jitter 2e-7 < 1e-6 × diagonal (~1.7e-6): merged back to the sphere's 642 vertices.
  Mesh m = soup(sphere, 2e-7f, false, 1);
  Mesh tetra;  // 4 faces away from the sphere: 4 < 1% of 1284
  tetra.positions = {{0, 0.7f, 0}, {0.01f, 0.7f, 0}, {0, 0.71f, 0}, {0, 0.7f, 0.01f}};
  tetra.faces = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  m = concat(m, tetra);
  std::int64_t dropped = -1;
  const Mesh clean = clean_mesh(m, 1e-6, 0.01, &dropped);
  EXPECT_EQ(dropped, 1);
  EXPECT_EQ(clean.faces.size(), 1280u);
  EXPECT_EQ(clean.positions.size(), 642u);
  const MeshStats st = compute_stats(clean);
  EXPECT_EQ(st.boundary_edges, 0u);
  EXPECT_EQ(st.non_manifold_edges, 0u);
  EXPECT_EQ(st.connected_components, 1u);
  EXPECT_GT(signed_volume(clean), 0.0);  // winding kept

  // Copies 1e-4 along their face normals stay ≥ ~1e-5 apart, above the merge distance: nothing
  // merges, every soup face is its own component, all of them below 1% of the faces.
  const Mesh apart_soup = soup(sphere, 1e-4f, true, 2);
  const Mesh apart = clean_mesh(apart_soup, 1e-6, 0.0, &dropped);
  EXPECT_EQ(apart.positions.size(), 3u * 1280u);
  EXPECT_EQ(dropped, 0);
  EXPECT_TRUE(clean_mesh(apart_soup, 1e-6, 0.01, &dropped).faces.empty());
  EXPECT_EQ(dropped, 1280);
  EXPECT_THROW((void)clean_mesh(m, -1.0, 0.01), InputError);
}

TEST(Clean, WeldAgreesWithBruteForce) {
  // Random vertices with many near-duplicates at a large merge distance, so that the spatial hash
  // has to look across cell walls: after the weld no two vertices are within the distance, and
  // every input vertex is within it of an output vertex.
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Mesh m;
  const double fraction = 0.004;
  const double eps = fraction * std::sqrt(3.0);  // the box is close to the unit cube
  for (int i = 0; i < 1500; ++i) {
    const Eigen::Vector3f p(u(rng), u(rng), u(rng));
    m.positions.push_back(p);
    if (i % 3 == 0) {
      const Eigen::Vector3f dir = Eigen::Vector3f(u(rng) - 0.5f, u(rng) - 0.5f, u(rng) - 0.5f);
      m.positions.push_back(p + static_cast<float>(0.9 * eps * u(rng)) * dir.normalized());
    }
  }
  while (m.positions.size() % 3 != 0) m.positions.pop_back();
  const int n = static_cast<int>(m.positions.size());
  // Every vertex in one face, the near-duplicates (consecutive indices) in different faces; a face
  // still collapses now and then when two random vertices fall within the distance, and may take
  // its third vertex with it.
  for (int i = 0; i < n / 3; ++i) m.faces.emplace_back(i, i + n / 3, i + 2 * n / 3);
  const Mesh w = clean_mesh(m, fraction, 0.0);
  const double eps_used = fraction * bounding_box(m).diagonal();
  ASSERT_GT(w.positions.size(), 1000u);
  ASSERT_LT(w.positions.size(), m.positions.size());
  double min_pair = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < w.positions.size(); ++i) {
    for (std::size_t j = i + 1; j < w.positions.size(); ++j) {
      min_pair = std::min(min_pair, static_cast<double>((w.positions[i] - w.positions[j]).norm()));
    }
  }
  EXPECT_GT(min_pair, eps_used);
  int far = 0;
  for (const auto& p : m.positions) {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& q : w.positions) best = std::min(best, static_cast<double>((p - q).norm()));
    far += best > eps_used ? 1 : 0;
  }
  // Only vertices of faces that collapsed entirely can be missing.
  EXPECT_LE(far, 10);
  std::printf("weld: %d -> %zu vertices, min pair %.4f > eps %.4f, %d inputs without a rep\n", n,
              w.positions.size(), min_pair, eps_used, far);
}

// ---------------------------------------------------------------------------------------------
// Sampling

TEST(Sampling, PointsPerFaceFollowTheArea) {
  // Two triangles of area 1 (z = 0) and 3 (z = 1), both facing +Z.
  Mesh m;
  m.positions = {{0, 0, 0}, {2, 0, 0}, {0, 1, 0}, {0, 0, 1}, {3, 0, 1}, {0, 2, 1}};
  m.faces = {{0, 1, 2}, {3, 4, 5}};
  const std::int64_t n = 200'000;
  const OrientedPoints pts = sample_oriented_points(m, n, 42);
  ASSERT_EQ(pts.positions.size(), static_cast<std::size_t>(n));
  ASSERT_EQ(pts.normals.size(), static_cast<std::size_t>(n));
  std::int64_t on_small = 0;
  Eigen::Vector3d mean_small = Eigen::Vector3d::Zero(), mean_big = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < pts.positions.size(); ++i) {
    const Eigen::Vector3d p = pts.positions[i].cast<double>();
    EXPECT_NEAR(pts.normals[i].norm(), 1.0f, 1e-6f);
    EXPECT_NEAR(pts.normals[i].z(), 1.0f, 1e-6f);
    const bool small = p.z() < 0.5;
    // Inside the triangle: x, y ≥ 0 and x / a + y / b ≤ 1.
    const double a = small ? 2.0 : 3.0, b = small ? 1.0 : 2.0;
    EXPECT_GE(p.x(), -1e-6);
    EXPECT_GE(p.y(), -1e-6);
    EXPECT_LE(p.x() / a + p.y() / b, 1.0 + 1e-6);
    on_small += small ? 1 : 0;
    (small ? mean_small : mean_big) += p;
  }
  const double fraction = static_cast<double>(on_small) / static_cast<double>(n);
  EXPECT_NEAR(fraction, 0.25, 0.005);  // σ ≈ 0.001
  // Uniform within each triangle: the mean is the centroid.
  mean_small /= static_cast<double>(on_small);
  mean_big /= static_cast<double>(n - on_small);
  EXPECT_NEAR((mean_small - Eigen::Vector3d(2.0 / 3, 1.0 / 3, 0)).norm(), 0.0, 0.01);
  EXPECT_NEAR((mean_big - Eigen::Vector3d(1.0, 2.0 / 3, 1)).norm(), 0.0, 0.01);
  std::printf("sampling: %.4f of the points on the 1/4-area face\n", fraction);

  // Reproducible for a seed, different for another.
  const OrientedPoints again = sample_oriented_points(m, n, 42);
  EXPECT_EQ(again.positions, pts.positions);
  const OrientedPoints other = sample_oriented_points(m, n, 43);
  EXPECT_NE(other.positions, pts.positions);
}

TEST(Sampling, NormalsInterpolateTheVertexNormals) {
  Mesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  m.faces = {{0, 1, 2}};
  m.normals = {Eigen::Vector3f(0, 0, 1), Eigen::Vector3f(1, 0, 1).normalized(),
               Eigen::Vector3f(0, 1, 1).normalized()};
  m.normal_faces = m.faces;
  const OrientedPoints pts = sample_oriented_points(m, 10'000, 3);
  double max_err = 0.0;
  for (std::size_t i = 0; i < pts.positions.size(); ++i) {
    const Eigen::Vector3d p = pts.positions[i].cast<double>();
    const Eigen::Vector3d w(1.0 - p.x() - p.y(), p.x(), p.y());
    const Eigen::Vector3d n =
        (w[0] * m.normals[0].cast<double>() + w[1] * m.normals[1].cast<double>() +
         w[2] * m.normals[2].cast<double>())
            .normalized();
    max_err = std::max(max_err, (n - pts.normals[i].cast<double>()).norm());
  }
  EXPECT_LT(max_err, 1e-5);
}

TEST(Sampling, SphereNormalsPointOutward) {
  // Without normals: face normals of the counter-clockwise winding, which point outward.
  Mesh sphere = make_icosphere(3, 0.5f);
  sphere.normals.clear();
  sphere.normal_faces.clear();
  const OrientedPoints pts = sample_oriented_points(sphere, 20'000, 1);
  double min_dot = 1.0;
  for (std::size_t i = 0; i < pts.positions.size(); ++i) {
    min_dot =
        std::min(min_dot, static_cast<double>(pts.normals[i].dot(pts.positions[i].normalized())));
  }
  EXPECT_GT(min_dot, 0.95);
}

TEST(Sampling, BadInputThrows) {
  const Mesh sphere = make_icosphere(1);
  EXPECT_THROW((void)sample_oriented_points(sphere, 0, 0), InputError);
  EXPECT_THROW((void)sample_oriented_points(Mesh{}, 10, 0), InputError);
  Mesh flat;
  flat.positions = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  flat.faces = {{0, 1, 2}};
  EXPECT_THROW((void)sample_oriented_points(flat, 10, 0), InputError);  // zero area
  Mesh nan = sphere;
  nan.positions[3].x() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW((void)sample_oriented_points(nan, 10, 0), InputError);
  Mesh bad_index = sphere;
  bad_index.faces[0][1] = 100000;
  EXPECT_THROW((void)sample_oriented_points(bad_index, 10, 0), InputError);
}

// ---------------------------------------------------------------------------------------------
// Poisson

TEST(Poisson, ReproducesTheSphere) {
  const float r = 0.5f;
  const Mesh sphere = make_icosphere(5, r);
  const OrientedPoints pts = sample_oriented_points(sphere, 50'000, 5);
  const Mesh rec = poisson_reconstruct(pts, 5, 0.0, kPoissonThreads);
  ASSERT_GT(rec.faces.size(), 1000u);
  const double diag = std::sqrt(3.0);
  double max_err = 0.0;
  for (const auto& p : rec.positions) max_err = std::max(max_err, std::abs(p.norm() - 0.5));
  EXPECT_LT(max_err, 0.01 * diag);
  const MeshStats st = compute_stats(rec);
  EXPECT_EQ(st.boundary_edges, 0u);
  EXPECT_EQ(st.non_manifold_edges, 0u);
  EXPECT_EQ(st.connected_components, 1u);
  // Wound counter-clockwise from outside (positive volume, close to 4/3 π r³) with outward
  // vertex normals.
  const double volume = signed_volume(rec);
  EXPECT_NEAR(volume, 4.0 / 3.0 * std::numbers::pi * r * r * r, 0.02);
  ASSERT_TRUE(rec.has_normals());
  double min_dot = 1.0;
  for (std::size_t i = 0; i < rec.positions.size(); ++i) {
    min_dot =
        std::min(min_dot, static_cast<double>(rec.normals[i].dot(rec.positions[i].normalized())));
  }
  EXPECT_GT(min_dot, 0.9);
  EXPECT_FALSE(rec.has_uvs());
  EXPECT_FALSE(rec.has_colors());
  std::printf(
      "poisson sphere (50k points, depth 6): %zu faces, max radius error %.5f (%.3f%% of "
      "diag), volume %.4f\n",
      rec.faces.size(), max_err, 100.0 * max_err / diag, volume);

  // The density trim removes the lowest-density vertices (and opens the surface).
  const Mesh trimmed = poisson_reconstruct(pts, 5, 0.2, kPoissonThreads);
  const Mesh untrimmed = poisson_reconstruct(pts, 5, 0.0, kPoissonThreads);
  EXPECT_LT(trimmed.positions.size(), untrimmed.positions.size());
  EXPECT_GT(trimmed.positions.size(), untrimmed.positions.size() / 2);
}

TEST(Poisson, BadInputThrows) {
  OrientedPoints few;
  for (int i = 0; i < 9; ++i) {
    few.positions.emplace_back(static_cast<float>(i), 0.0f, 0.0f);
    few.normals.emplace_back(0.0f, 0.0f, 1.0f);
  }
  EXPECT_THROW((void)poisson_reconstruct(few, 6), InputError);  // zero points too
  EXPECT_THROW((void)poisson_reconstruct(OrientedPoints{}, 6), InputError);
  const OrientedPoints pts = sample_oriented_points(make_icosphere(2), 1000, 0);
  OrientedPoints nan = pts;
  nan.normals[5].y() = std::numeric_limits<float>::infinity();
  EXPECT_THROW((void)poisson_reconstruct(nan, 6), InputError);
  EXPECT_THROW((void)poisson_reconstruct(pts, 0), InputError);
  EXPECT_THROW((void)poisson_reconstruct(pts, 6, 1.0), InputError);
  OrientedPoints mismatched = pts;
  mismatched.normals.pop_back();
  EXPECT_THROW((void)poisson_reconstruct(mismatched, 6), InputError);
}

// ---------------------------------------------------------------------------------------------
// The test: the front of a sphere replaced by the patch of a sphere with a bump.

constexpr float kRadius = 0.5f;
constexpr double kBumpHeight = 0.08;  // 4.6% of the diagonal: far above the 1% bound
constexpr double kBumpSigma = 0.35;   // radians, around the −Z axis (toward the front camera)

double bumped_radius(const Eigen::Vector3d& dir) {
  const double alpha = std::acos(std::clamp(-dir.normalized().z(), -1.0, 1.0));
  return kRadius + kBumpHeight * std::exp(-alpha * alpha / (2.0 * kBumpSigma * kBumpSigma));
}

Mesh bumpy_sphere(int subdivisions) {
  Mesh m = make_icosphere(subdivisions, kRadius);
  for (auto& p : m.positions) {
    const Eigen::Vector3d u = p.cast<double>().normalized();
    p = (bumped_radius(u) * u).cast<float>();
  }
  compute_vertex_normals(m);
  return m;
}

TEST(FusePatches, FrontPatchWithABumpReplacesTheFront) {
  const Mesh sphere = make_icosphere(5, kRadius);  // 20,480 faces
  const Mesh bumpy = bumpy_sphere(6);              // the expected surface, 81,920 faces
  const Camera front = fit_camera(bumpy, 0.0, 0.0, 256, 256);
  const GBuffer g = render_gbuffer(bumpy, front);
  Mesh patch = patch_mesh(g.depth, g.normal, g.foreground, front);
  ASSERT_GT(patch.faces.size(), 50'000u);
  const std::size_t front_faces = patch.faces.size();
  // A stray island 0.17 in front of the bump's apex (bounding-box diagonal 0.057, below 5% of
  // the sphere's 1.73): it must be dropped, or the reconstruction grows a blob there.
  {
    const Mesh island = make_quad(0.02f, 2);
    const int off = static_cast<int>(patch.positions.size());
    const int noff = static_cast<int>(patch.normals.size());
    for (const auto& p : island.positions) {
      patch.positions.push_back(p + Eigen::Vector3f(0.0f, 0.0f, -0.75f));
    }
    patch.normals.emplace_back(0.0f, 0.0f, 1.0f);  // make_quad winds it toward +Z
    for (const auto& t : island.faces) {
      patch.faces.push_back(t + Eigen::Vector3i::Constant(off));
      patch.normal_faces.push_back(Eigen::Vector3i::Constant(noff));
    }
  }

  FusionOptions opt;
  opt.sample_points = kTestPoints;
  opt.octree_depth = kTestDepth;
  opt.threads = kPoissonThreads;
  FusionStats stats;
  const Mesh fused = fuse_patches(sphere, std::span(&front, 1), std::span(&patch, 1), opt, &stats);

  const double diag = std::sqrt(3.0);  // the sphere's box; the bump makes the expected one larger
  const double bound = 0.01 * diag;
  EXPECT_EQ(stats.faces_in, 20480);
  EXPECT_GT(stats.faces_removed, 9000);  // the faces with |n·d| ≥ 0.1 on the front half
  EXPECT_LT(stats.faces_removed, 10240);
  EXPECT_EQ(stats.patch_faces, static_cast<std::int64_t>(patch.faces.size()));
  EXPECT_EQ(stats.patch_faces_dropped, static_cast<std::int64_t>(patch.faces.size() - front_faces));
  EXPECT_EQ(stats.points, kTestPoints);
  EXPECT_EQ(stats.faces_out, static_cast<std::int64_t>(fused.faces.size()));

  // Watertight: every edge of the welded mesh is shared by exactly two faces.
  const MeshStats st = compute_stats(fused);
  EXPECT_EQ(st.boundary_edges, 0u);
  EXPECT_EQ(st.non_manifold_edges, 0u);
  EXPECT_EQ(st.connected_components, 1u);
  EXPECT_GT(signed_volume(fused), 0.0);

  // Symmetric Hausdorff distance on sampled points, and the part of it behind the sphere's centre
  // (z > 0: the back, which no view saw).
  const OrientedPoints on_fused = sample_oriented_points(fused, 200'000, 11);
  const OrientedPoints on_expected = sample_oriented_points(bumpy, 200'000, 12);
  const PointGrid fused_grid(on_fused.positions, 0.01);
  const PointGrid expected_grid(on_expected.positions, 0.01);
  const auto all = [](const Eigen::Vector3f&) { return true; };
  const auto back = [](const Eigen::Vector3f& p) { return p.z() > 0.0f; };
  const double h_fe = directed_hausdorff(on_fused.positions, expected_grid, all);
  const double h_ef = directed_hausdorff(on_expected.positions, fused_grid, all);
  const double h_back = std::max(directed_hausdorff(on_fused.positions, expected_grid, back),
                                 directed_hausdorff(on_expected.positions, fused_grid, back));
  EXPECT_LT(std::max(h_fe, h_ef), bound);
  EXPECT_LT(h_back, bound);
  // Cross-check with the analytic surface: the radial distance |‖p‖ − R(p̂)| bounds the distance
  // from a fused vertex to the bumped sphere from above.
  double radial = 0.0;
  for (const auto& p : fused.positions) {
    radial = std::max(radial, std::abs(p.cast<double>().norm() - bumped_radius(p.cast<double>())));
  }
  EXPECT_LT(radial, bound);
  // The bump is there: the frontmost point reaches the bump's apex at z = −(r + h).
  float min_z = 0.0f;
  for (const auto& p : fused.positions) min_z = std::min(min_z, p.z());
  EXPECT_NEAR(min_z, -(kRadius + kBumpHeight), bound);
  std::printf(
      "bump: %lld faces removed, %lld patch faces, %lld after clean, %lld faces out; "
      "Hausdorff fused->expected %.4f, expected->fused %.4f, back %.4f, radial %.4f "
      "(bound %.4f); apex z %.4f (expected %.4f); %.2f + %.2f + %.2f + %.2f s\n",
      static_cast<long long>(stats.faces_removed), static_cast<long long>(stats.patch_faces),
      static_cast<long long>(stats.faces_cleaned), static_cast<long long>(stats.faces_out), h_fe,
      h_ef, h_back, radial, bound, min_z, -(kRadius + kBumpHeight), stats.seconds_remove,
      stats.seconds_clean, stats.seconds_sample, stats.seconds_poisson);
}

TEST(FusePatches, WithoutRemovalTheOldFrontSpoilsTheBump) {
  // The control of the test above: the same patch fused without removing the sphere's front
  // leaves two surfaces there, and the result misses the bumped surface by far more than 1%.
  const Mesh sphere = make_icosphere(5, kRadius);
  const Mesh bumpy = bumpy_sphere(5);
  const Camera front = fit_camera(bumpy, 0.0, 0.0, 128, 128);
  const GBuffer g = render_gbuffer(bumpy, front);
  const Mesh patch = patch_mesh(g.depth, g.normal, g.foreground, front);
  FusionOptions opt;
  opt.sample_points = 50'000;
  opt.octree_depth = 6;
  opt.threads = kPoissonThreads;
  const Mesh fused = fuse_patches(sphere, {}, std::span(&patch, 1), opt);
  double radial = 0.0;
  for (const auto& p : fused.positions) {
    radial = std::max(radial, std::abs(p.cast<double>().norm() - bumped_radius(p.cast<double>())));
  }
  EXPECT_GT(radial, 0.01 * std::sqrt(3.0));
  std::printf("control without removal: radial distance %.4f\n", radial);
}

TEST(FusePatches, BadInputThrows) {
  const Mesh sphere = make_icosphere(3, kRadius);
  const Camera front = fit_camera(sphere, 0.0, 0.0, 32, 32);
  FusionOptions opt;
  opt.sample_points = 1000;
  opt.octree_depth = 5;
  opt.threads = kPoissonThreads;
  EXPECT_THROW((void)fuse_patches(Mesh{}, std::span(&front, 1), {}, opt), InputError);
  Mesh patch = make_quad(0.3f, 2);
  patch.positions[2].z() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW((void)fuse_patches(sphere, std::span(&front, 1), std::span(&patch, 1), opt),
               InputError);
  FusionOptions zero = opt;
  zero.sample_points = 0;
  EXPECT_THROW((void)fuse_patches(sphere, std::span(&front, 1), {}, zero), InputError);
  FusionOptions deep = opt;
  deep.octree_depth = 20;
  EXPECT_THROW((void)fuse_patches(sphere, std::span(&front, 1), {}, deep), InputError);
  // Every face seen and no patch: nothing to reconstruct.
  const Mesh quad = make_quad(0.5f, 2);
  const Camera quad_front = fit_camera(quad, 180.0, 0.0, 32, 32);  // looks at the +Z side
  EXPECT_THROW((void)fuse_patches(quad, std::span(&quad_front, 1), {}, opt), InputError);
}

// Foreground pixels whose four neighbours are foreground within `jump` pixel sizes of depth: a
// stand-in for the reliability filter, which drops the pixels at depth discontinuities whose
// stretched patch triangles would otherwise become walls in the reconstruction.
Image continuous_foreground(const GBuffer& g, double jump) {
  const Camera& c = g.camera;
  const double limit = jump * pixel_size(c);
  Image kept(c.height, c.width, 1, 0.0f);
  for (int y = 1; y + 1 < c.height; ++y) {
    for (int x = 1; x + 1 < c.width; ++x) {
      if (!(g.foreground.at(y, x) > 0.5f)) continue;
      bool ok = true;
      for (const auto& [dy, dx] :
           {std::pair{-1, 0}, std::pair{1, 0}, std::pair{0, -1}, std::pair{0, 1}}) {
        ok = ok && g.foreground.at(y + dy, x + dx) > 0.5f &&
             std::abs(g.depth.at(y + dy, x + dx) - g.depth.at(y, x)) <= limit;
      }
      kept.at(y, x) = ok ? 1.0f : 0.0f;
    }
  }
  return kept;
}

TEST(FusePatches, SpotWithItsOwnFrontPatchStaysSpot) {
  // The example asset: the faces seen from an oblique view replaced by the patch of its own
  // render there (depth 7, 100k points, 192² view, pixels at depth jumps of more than 4 pixel sizes
  // dropped). The result stays close to the input everywhere (on sampled points) and is
  // watertight.
  Mesh spot = read_mesh(E3D_EXAMPLES_DIR "/spot/spot.obj");
  normalize_mesh(spot);
  const Camera front = fit_camera(spot, 30.0, 10.0, 192, 192);
  const GBuffer g = render_gbuffer(spot, front);
  const Mesh patch = patch_mesh(g.depth, g.normal, continuous_foreground(g, 4.0), front);
  FusionOptions opt;
  opt.sample_points = 50'000;
  opt.octree_depth = 7;
  opt.threads = kPoissonThreads;
  FusionStats stats;
  const Mesh fused = fuse_patches(spot, std::span(&front, 1), std::span(&patch, 1), opt, &stats);
  const MeshStats st = compute_stats(fused);
  EXPECT_EQ(st.boundary_edges, 0u);
  EXPECT_EQ(st.non_manifold_edges, 0u);
  EXPECT_GT(signed_volume(fused), 0.0);
  const OrientedPoints a = sample_oriented_points(fused, 100'000, 1);
  const OrientedPoints b = sample_oriented_points(spot, 100'000, 2);
  const PointGrid ga(a.positions, 0.01), gb(b.positions, 0.01);
  const auto all = [](const Eigen::Vector3f&) { return true; };
  const double h_ab = directed_hausdorff(a.positions, gb, all);
  const double h_ba = directed_hausdorff(b.positions, ga, all);
  const double diag = bounding_box(spot).diagonal();
  std::printf(
      "spot: %lld of %lld faces removed, %lld patch faces, %lld faces out; Hausdorff "
      "%.4f / %.4f (%.2f%% of diag)\n",
      static_cast<long long>(stats.faces_removed), static_cast<long long>(stats.faces_in),
      static_cast<long long>(stats.patch_faces), static_cast<long long>(stats.faces_out), h_ab,
      h_ba, 100.0 * std::max(h_ab, h_ba) / diag);
  EXPECT_GT(stats.faces_removed, 1000);
  EXPECT_LT(std::max(h_ab, h_ba), 0.02 * diag);
}

}  // namespace
}  // namespace e3d
