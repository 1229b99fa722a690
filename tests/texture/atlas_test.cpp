#include "texture/atlas.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <numeric>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "core/error.hpp"
#include "core/primitives.hpp"
#include "io/mesh_io.hpp"
#include "texture/atlas_charts.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

constexpr double kPi = 3.14159265358979323846;

// Options for the checks: a 1024² atlas with a 2-texel gutter, so that a texel touched by two
// charts (conservative rasterization) can only come from an overlap.
AtlasOptions test_options() {
  AtlasOptions options;
  options.resolution = 1024;
  options.gutter = 2;
  return options;
}

double area3(const Mesh& mesh, int f) {
  const Eigen::Vector3d p0 = mesh.positions[mesh.faces[f][0]].cast<double>();
  const Eigen::Vector3d p1 = mesh.positions[mesh.faces[f][1]].cast<double>();
  const Eigen::Vector3d p2 = mesh.positions[mesh.faces[f][2]].cast<double>();
  return 0.5 * (p1 - p0).cross(p2 - p0).norm();
}

bool degenerate_uv_face(const Eigen::Vector3i& t) {
  return t[0] == t[1] || t[1] == t[2] || t[0] == t[2];
}

// Does triangle (a, b, c) intersect the open square [x0, x1] × [y0, y1]? Separating axes: the
// square's two axes and the triangle's three edge normals.
bool triangle_touches_box(const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                          const Eigen::Vector2d& c, double x0, double y0, double x1, double y1) {
  if (std::max({a.x(), b.x(), c.x()}) <= x0 || std::min({a.x(), b.x(), c.x()}) >= x1) return false;
  if (std::max({a.y(), b.y(), c.y()}) <= y0 || std::min({a.y(), b.y(), c.y()}) >= y1) return false;
  const std::array<Eigen::Vector2d, 3> tri{a, b, c};
  const std::array<Eigen::Vector2d, 4> box{Eigen::Vector2d(x0, y0), Eigen::Vector2d(x1, y0),
                                           Eigen::Vector2d(x1, y1), Eigen::Vector2d(x0, y1)};
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector2d e = tri[(k + 1) % 3] - tri[k];
    const Eigen::Vector2d n(-e.y(), e.x());
    double tmin = INFINITY, tmax = -INFINITY;
    for (const auto& p : tri) {
      tmin = std::min(tmin, n.dot(p));
      tmax = std::max(tmax, n.dot(p));
    }
    double bmin = INFINITY, bmax = -INFINITY;
    for (const auto& p : box) {
      bmin = std::min(bmin, n.dot(p));
      bmax = std::max(bmax, n.dot(p));
    }
    if (bmax <= tmin || bmin >= tmax) return false;
  }
  return true;
}

// Texels touched by triangles of two different charts, rasterized conservatively at `resolution`.
int count_overlapping_texels(const Atlas& atlas, int resolution) {
  std::vector<int> owner(static_cast<std::size_t>(resolution) * resolution, -1);
  std::vector<char> overlap(owner.size(), 0);
  for (std::size_t f = 0; f < atlas.uv_faces.size(); ++f) {
    const Eigen::Vector3i& t = atlas.uv_faces[f];
    if (degenerate_uv_face(t)) continue;
    const Eigen::Vector2d a = atlas.uvs[t[0]].cast<double>() * resolution;
    const Eigen::Vector2d b = atlas.uvs[t[1]].cast<double>() * resolution;
    const Eigen::Vector2d c = atlas.uvs[t[2]].cast<double>() * resolution;
    const int x_lo = std::max(0, static_cast<int>(std::floor(std::min({a.x(), b.x(), c.x()}))));
    const int x_hi =
        std::min(resolution - 1, static_cast<int>(std::floor(std::max({a.x(), b.x(), c.x()}))));
    const int y_lo = std::max(0, static_cast<int>(std::floor(std::min({a.y(), b.y(), c.y()}))));
    const int y_hi =
        std::min(resolution - 1, static_cast<int>(std::floor(std::max({a.y(), b.y(), c.y()}))));
    for (int y = y_lo; y <= y_hi; ++y) {
      for (int x = x_lo; x <= x_hi; ++x) {
        if (!triangle_touches_box(a, b, c, x, y, x + 1, y + 1)) continue;
        const std::size_t i = static_cast<std::size_t>(y) * resolution + x;
        if (owner[i] < 0) {
          owner[i] = atlas.face_chart[f];
        } else if (owner[i] != atlas.face_chart[f]) {
          overlap[i] = 1;
        }
      }
    }
  }
  return static_cast<int>(std::count(overlap.begin(), overlap.end(), 1));
}

// Texel centres strictly inside two triangles at `resolution`: catches a chart folding over itself
// (which the cross-chart check above cannot see). Strict inside tests with edge functions in
// double (exact zero on a shared edge for float UVs and power-of-two resolutions) never count a
// centre on the edge between two neighbours twice.
int count_doubly_covered_centres(const Atlas& atlas, int resolution) {
  std::vector<unsigned char> count(static_cast<std::size_t>(resolution) * resolution, 0);
  for (const Eigen::Vector3i& t : atlas.uv_faces) {
    if (degenerate_uv_face(t)) continue;
    std::array<Eigen::Vector2d, 3> q{atlas.uvs[t[0]].cast<double>(), atlas.uvs[t[1]].cast<double>(),
                                     atlas.uvs[t[2]].cast<double>()};
    const Eigen::Vector2d e1 = q[1] - q[0], e2 = q[2] - q[0];
    if (e1.x() * e2.y() - e1.y() * e2.x() > 0.0) std::swap(q[1], q[2]);  // make it clockwise
    const double x_lo = std::min({q[0].x(), q[1].x(), q[2].x()}) * resolution;
    const double x_hi = std::max({q[0].x(), q[1].x(), q[2].x()}) * resolution;
    const double y_lo = std::min({q[0].y(), q[1].y(), q[2].y()}) * resolution;
    const double y_hi = std::max({q[0].y(), q[1].y(), q[2].y()}) * resolution;
    for (int y = std::max(0, static_cast<int>(y_lo - 1));
         y <= std::min(resolution - 1, static_cast<int>(y_hi + 1)); ++y) {
      for (int x = std::max(0, static_cast<int>(x_lo - 1));
           x <= std::min(resolution - 1, static_cast<int>(x_hi + 1)); ++x) {
        const Eigen::Vector2d p((x + 0.5) / resolution, (y + 0.5) / resolution);
        bool inside = true;
        for (int k = 0; k < 3 && inside; ++k) {
          const Eigen::Vector2d a = q[k], b = q[(k + 1) % 3];
          inside = (b.x() - a.x()) * (p.y() - a.y()) - (b.y() - a.y()) * (p.x() - a.x()) < 0.0;
        }
        if (inside) {
          unsigned char& c = count[static_cast<std::size_t>(y) * resolution + x];
          c = static_cast<unsigned char>(std::min(c + 1, 2));
        }
      }
    }
  }
  return static_cast<int>(std::count(count.begin(), count.end(), 2));
}

// L2 stretch from the singular values of each face's Jacobian J (3×2, J·(q_k − q_0) = p_k − p_0):
// (σ1² + σ2²)/2 = |J|_F²/2 — a second computation next to the library's Sander formulas.
double stretch_from_jacobians(const Mesh& mesh, const Atlas& atlas) {
  double a3 = 0.0, a2 = 0.0, sum = 0.0;
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    const Eigen::Vector3i& t = atlas.uv_faces[f];
    if (degenerate_uv_face(t)) continue;
    Eigen::Matrix<double, 3, 2> p;
    Eigen::Matrix2d q;
    for (int k = 0; k < 2; ++k) {
      p.col(k) =
          (mesh.positions[mesh.faces[f][k + 1]] - mesh.positions[mesh.faces[f][0]]).cast<double>();
      q.col(k) = (atlas.uvs[t[k + 1]] - atlas.uvs[t[0]]).cast<double>();
    }
    const Eigen::Matrix<double, 3, 2> jacobian = p * q.inverse();
    const double area = area3(mesh, static_cast<int>(f));
    a3 += area;
    a2 += 0.5 * std::abs(q.determinant());
    sum += area * 0.5 * jacobian.squaredNorm();
  }
  return std::sqrt(sum / a3) * std::sqrt(a2 / a3);
}

struct CheckSummary {
  int charts = 0;
  int flips = 0;
  int overlaps = 0;
  double stretch = 0.0;
};

// Every property the atlas promises, computed from its output alone.
CheckSummary check_atlas(const Mesh& mesh, const Atlas& atlas, const AtlasOptions& options) {
  CheckSummary s;
  const std::size_t nf = mesh.faces.size();
  EXPECT_EQ(atlas.face_chart.size(), nf);
  EXPECT_EQ(atlas.uv_faces.size(), nf);
  s.charts = atlas.stats.charts;
  EXPECT_GT(s.charts, 0);
  // Every face in exactly one chart (face_chart is a function; each index valid).
  for (std::size_t f = 0; f < nf; ++f) {
    EXPECT_GE(atlas.face_chart[f], 0);
    EXPECT_LT(atlas.face_chart[f], s.charts);
  }
  for (const Eigen::Vector2f& uv : atlas.uvs) {
    EXPECT_TRUE(uv.x() >= 0.0f && uv.x() <= 1.0f && uv.y() >= 0.0f && uv.y() <= 1.0f)
        << uv.transpose();
  }
  // A UV vertex belongs to one chart only.
  std::vector<int> uv_chart(atlas.uvs.size(), -1);
  int shared = 0;
  for (std::size_t f = 0; f < nf; ++f) {
    for (int k = 0; k < 3; ++k) {
      const int i = atlas.uv_faces[f][k];
      EXPECT_TRUE(i >= 0 && i < static_cast<int>(atlas.uvs.size()));
      if (uv_chart[i] < 0) uv_chart[i] = atlas.face_chart[f];
      shared += uv_chart[i] != atlas.face_chart[f] ? 1 : 0;
    }
  }
  EXPECT_EQ(shared, 0);

  // Every chart a topological disk: with the UV indices as its vertices, connected and
  // V − E + F = 1.
  std::vector<std::vector<int>> chart_faces(s.charts);
  for (std::size_t f = 0; f < nf; ++f) {
    if (!degenerate_uv_face(atlas.uv_faces[f]))
      chart_faces[atlas.face_chart[f]].push_back(static_cast<int>(f));
  }
  int not_disks = 0;
  for (int c = 0; c < s.charts; ++c) {
    std::set<int> vertices;
    std::set<std::pair<int, int>> edges;
    std::map<int, int> parent;
    const auto root = [&](int x) {
      while (parent[x] != x) x = parent[x] = parent[parent[x]];
      return x;
    };
    for (const int f : chart_faces[c]) {
      const Eigen::Vector3i& t = atlas.uv_faces[f];
      for (int k = 0; k < 3; ++k) {
        vertices.insert(t[k]);
        if (!parent.count(t[k])) parent[t[k]] = t[k];
      }
      for (int k = 0; k < 3; ++k) {
        const int a = t[k], b = t[(k + 1) % 3];
        edges.insert({std::min(a, b), std::max(a, b)});
        parent[root(a)] = root(b);
      }
    }
    std::set<int> roots;
    for (const int v : vertices) roots.insert(root(v));
    const long euler = static_cast<long>(vertices.size()) - static_cast<long>(edges.size()) +
                       static_cast<long>(chart_faces[c].size());
    if (chart_faces[c].empty() || roots.size() != 1 || euler != 1) ++not_disks;
  }
  EXPECT_EQ(not_disks, 0);

  // No flips: every face with area keeps its front-side orientation (negative cross product
  // with v down) — and the stats agree.
  for (std::size_t f = 0; f < nf; ++f) {
    const Eigen::Vector3i& t = atlas.uv_faces[f];
    if (degenerate_uv_face(t)) continue;
    const Eigen::Vector2d a = (atlas.uvs[t[1]] - atlas.uvs[t[0]]).cast<double>();
    const Eigen::Vector2d b = (atlas.uvs[t[2]] - atlas.uvs[t[0]]).cast<double>();
    if (!(a.x() * b.y() - a.y() * b.x() < 0.0)) ++s.flips;
  }
  EXPECT_EQ(s.flips, 0);
  EXPECT_EQ(atlas.stats.flipped_triangles, s.flips);

  s.overlaps = count_overlapping_texels(atlas, options.resolution);
  EXPECT_EQ(s.overlaps, 0);
  EXPECT_EQ(count_doubly_covered_centres(atlas, options.resolution), 0);

  s.stretch = stretch_from_jacobians(mesh, atlas);
  EXPECT_NEAR(atlas.stats.l2_stretch, s.stretch, 1e-3 * s.stretch);
  EXPECT_GE(s.stretch, 1.0 - 1e-6);
  EXPECT_LE(s.stretch, options.max_chart_stretch);
  EXPECT_GT(atlas.stats.packing_efficiency, 0.0);
  EXPECT_LE(atlas.stats.packing_efficiency, 1.0);
  std::printf("[atlas] %zu faces: %d charts, L2 stretch %.4f, efficiency %.3f, %d flips\n", nf,
              s.charts, s.stretch, atlas.stats.packing_efficiency, s.flips);
  return s;
}

// Positions displaced along the normal by a smooth bump field, so that charts see real curvature.
Mesh bumpy_sphere(int subdivisions) {
  Mesh mesh = make_icosphere(subdivisions, 0.5f);
  for (Eigen::Vector3f& p : mesh.positions) {
    const Eigen::Vector3f n = p.normalized();
    const float bump =
        0.04f * std::sin(9.0f * n.x()) * std::sin(7.0f * n.y()) * std::sin(8.0f * n.z());
    p = n * (0.5f + bump);
  }
  return mesh;
}

// Torus (genus 1) with `rings` × `sides` quads, outward-facing.
Mesh make_torus(int rings, int sides, float major = 0.35f, float minor = 0.15f) {
  Mesh mesh;
  for (int i = 0; i < rings; ++i) {
    const double u = 2.0 * kPi * i / rings;
    for (int j = 0; j < sides; ++j) {
      const double v = 2.0 * kPi * j / sides;
      const double r = major + minor * std::cos(v);
      mesh.positions.emplace_back(static_cast<float>(r * std::cos(u)),
                                  static_cast<float>(minor * std::sin(v)),
                                  static_cast<float>(r * std::sin(u)));
    }
  }
  const auto id = [&](int i, int j) { return (i % rings) * sides + (j % sides); };
  for (int i = 0; i < rings; ++i) {
    for (int j = 0; j < sides; ++j) {
      mesh.faces.emplace_back(id(i, j), id(i, j + 1), id(i + 1, j + 1));
      mesh.faces.emplace_back(id(i, j), id(i + 1, j + 1), id(i + 1, j));
    }
  }
  return mesh;
}

TEST(Atlas, SpotExample) {
  const Mesh spot = read_mesh(fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
  ASSERT_EQ(spot.faces.size(), 5856u);
  const AtlasOptions options = test_options();
  const Atlas atlas = build_atlas(spot, options);
  const CheckSummary s = check_atlas(spot, atlas, options);
  EXPECT_LT(s.charts, 200);  // a chart per handful of faces would be a broken segmentation
  EXPECT_LT(s.stretch, 1.2);
  EXPECT_GT(atlas.stats.packing_efficiency, 0.5);  // bench_atlas: ~0.65–0.70 at 4096², gutter 4
  const Mesh textured = with_atlas(spot, atlas);
  EXPECT_EQ(textured.uv_faces, atlas.uv_faces);
  EXPECT_EQ(textured.faces, spot.faces);
  EXPECT_EQ(textured.materials.size(), spot.materials.size());
}

TEST(Atlas, LargeBumpySphere) {
  const Mesh sphere = bumpy_sphere(6);  // 81,920 faces
  const AtlasOptions options = test_options();
  const Atlas atlas = build_atlas(sphere, options);
  const CheckSummary s = check_atlas(sphere, atlas, options);
  EXPECT_GE(s.charts, 6);  // a 60° normal cone cannot hold more than a sixth of a sphere
  EXPECT_LT(s.charts, 2000);
  EXPECT_LT(s.stretch, 1.3);
}

TEST(Atlas, CesiumMilkTruckParts) {
  const Mesh truck =
      read_mesh(fs::path(E3D_TEST_DATA_DIR) / "CesiumMilkTruck" / "CesiumMilkTruck.glb");
  const AtlasOptions options = test_options();
  const Atlas atlas = build_atlas(truck, options);
  const CheckSummary s = check_atlas(truck, atlas, options);
  EXPECT_LT(s.charts, 1000);  // 3,624 faces in a few dozen parts
}

TEST(Atlas, QuadGridIsOneIsometricChart) {
  const Mesh quad = make_quad(0.5f, 32);  // every face looks at +Z
  const AtlasOptions options = test_options();
  const Atlas atlas = build_atlas(quad, options);
  const CheckSummary s = check_atlas(quad, atlas, options);
  EXPECT_EQ(s.charts, 1);
  // LSCM reproduces a planar chart up to a similarity: no stretch at all.
  EXPECT_NEAR(s.stretch, 1.0, 1e-4);
  // One square chart: the packer has nothing to waste but the gutter.
  EXPECT_GT(atlas.stats.packing_efficiency, 0.9);
}

TEST(Atlas, DevelopableCylinderStripIsIsometric) {
  // A 100° strip of a cylinder: faces between two rulings unfold exactly, so LSCM must find an
  // isometry (stretch 1) although the normals turn by 100°.
  Mesh strip;
  const int columns = 24, rows = 8;
  for (int i = 0; i <= columns; ++i) {
    const double angle = (-50.0 + 100.0 * i / columns) * kPi / 180.0;
    for (int j = 0; j <= rows; ++j) {
      strip.positions.emplace_back(static_cast<float>(0.4 * std::sin(angle)),
                                   static_cast<float>(-0.3 + 0.6 * j / rows),
                                   static_cast<float>(-0.4 * std::cos(angle)));
    }
  }
  for (int i = 0; i < columns; ++i) {
    for (int j = 0; j < rows; ++j) {
      const int a = i * (rows + 1) + j, b = (i + 1) * (rows + 1) + j;
      strip.faces.emplace_back(a, b + 1, b);
      strip.faces.emplace_back(a, a + 1, b + 1);
    }
  }
  const AtlasOptions options = test_options();
  const Atlas atlas = build_atlas(strip, options);
  const CheckSummary s = check_atlas(strip, atlas, options);
  EXPECT_EQ(s.charts, 1);
  EXPECT_NEAR(s.stretch, 1.0, 1e-4);
}

TEST(Atlas, NonManifoldEdgeIsNotCrossed) {
  // A "book": three flat 4×4 pages bound along one edge (x = 0, y ∈ [0, 1]), 120° apart, so the
  // binding edge has three faces. Even a 180° normal limit must not join pages across it.
  Mesh book;
  const int n = 4;
  std::vector<int> spine(n + 1);
  for (int j = 0; j <= n; ++j) {
    spine[j] = static_cast<int>(book.positions.size());
    book.positions.emplace_back(0.0f, static_cast<float>(j) / n, 0.0f);
  }
  for (int page = 0; page < 3; ++page) {
    const double angle = 2.0 * kPi * page / 3.0;
    const Eigen::Vector3f dir(static_cast<float>(std::cos(angle)), 0.0f,
                              static_cast<float>(std::sin(angle)));
    std::vector<std::vector<int>> id(n + 1, std::vector<int>(n + 1));
    for (int i = 0; i <= n; ++i) {
      for (int j = 0; j <= n; ++j) {
        if (i == 0) {
          id[i][j] = spine[j];
          continue;
        }
        id[i][j] = static_cast<int>(book.positions.size());
        book.positions.push_back(dir * (static_cast<float>(i) / n) +
                                 Eigen::Vector3f(0.0f, static_cast<float>(j) / n, 0.0f));
      }
    }
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) {
        // Page 1 winds the other way, so that pages 0 and 1 alone would be one consistently
        // oriented sheet folded along the spine: only the third face on the edge separates them.
        if (page == 1) {
          book.faces.emplace_back(id[i][j], id[i + 1][j + 1], id[i + 1][j]);
          book.faces.emplace_back(id[i][j], id[i][j + 1], id[i + 1][j + 1]);
        } else {
          book.faces.emplace_back(id[i][j], id[i + 1][j], id[i + 1][j + 1]);
          book.faces.emplace_back(id[i][j], id[i + 1][j + 1], id[i][j + 1]);
        }
      }
    }
  }
  AtlasOptions options = test_options();
  options.max_normal_deviation_deg = 180.0;
  const Atlas atlas = build_atlas(book, options);
  check_atlas(book, atlas, options);
  const int per_page = 2 * n * n;
  for (int page = 0; page < 3; ++page) {
    for (int other = 0; other < 3; ++other) {
      if (other == page) continue;
      for (int f = page * per_page; f < (page + 1) * per_page; ++f) {
        for (int g = other * per_page; g < (other + 1) * per_page; ++g) {
          ASSERT_NE(atlas.face_chart[f], atlas.face_chart[g]) << "pages " << page << ", " << other;
        }
      }
    }
  }
  EXPECT_EQ(atlas.stats.charts, 3);
}

TEST(Atlas, IsolatedVerticesAndZeroAreaFaces) {
  Mesh mesh = make_quad(0.5f, 8);
  const int grid_faces = static_cast<int>(mesh.faces.size());
  mesh.uvs.clear();
  mesh.uv_faces.clear();
  mesh.normals.clear();
  mesh.normal_faces.clear();
  // Isolated vertices (no face uses them), one of them far away.
  mesh.positions.emplace_back(5.0f, 5.0f, 5.0f);
  mesh.positions.emplace_back(-3.0f, 0.0f, 1.0f);
  // Zero-area faces: a repeated index on the grid, three collinear grid vertices (the bottom
  // row of the grid), and a collinear face floating away from everything.
  mesh.faces.emplace_back(0, 0, 1);
  mesh.faces.emplace_back(0, 1, 2);
  const int a = static_cast<int>(mesh.positions.size());
  mesh.positions.emplace_back(2.0f, 0.0f, 0.0f);
  mesh.positions.emplace_back(2.5f, 0.0f, 0.0f);
  mesh.positions.emplace_back(3.0f, 0.0f, 0.0f);
  mesh.faces.emplace_back(a, a + 1, a + 2);
  for (int f = grid_faces; f < static_cast<int>(mesh.faces.size()); ++f) {
    ASSERT_EQ(area3(mesh, f), 0.0) << "fixture face " << f << " is meant to have zero area";
  }
  const AtlasOptions options = test_options();
  const Atlas atlas = build_atlas(mesh, options);
  check_atlas(mesh, atlas, options);
  EXPECT_EQ(atlas.stats.charts, 1);
  // The zero-area faces got a zero-area UV triangle on a vertex of their (only) chart.
  std::set<int> chart_uvs;
  for (int f = 0; f < grid_faces; ++f) {
    for (int k = 0; k < 3; ++k) chart_uvs.insert(atlas.uv_faces[f][k]);
  }
  for (int f = grid_faces; f < static_cast<int>(mesh.faces.size()); ++f) {
    const Eigen::Vector3i& t = atlas.uv_faces[f];
    EXPECT_TRUE(degenerate_uv_face(t));
    const Eigen::Vector2f u = atlas.uvs[t[1]] - atlas.uvs[t[0]];
    const Eigen::Vector2f v = atlas.uvs[t[2]] - atlas.uvs[t[0]];
    EXPECT_EQ(u.x() * v.y() - u.y() * v.x(), 0.0f);
    for (int k = 0; k < 3; ++k) EXPECT_TRUE(chart_uvs.count(t[k])) << "face " << f;
    EXPECT_EQ(atlas.face_chart[f], 0);
  }
}

TEST(Atlas, ClosedSurfacesAreCutToDisks) {
  // With a 180° limit, growth swallows whole closed surfaces (sphere χ = 2, torus χ = 0): the
  // disk cut must split them; check_atlas verifies each chart's Euler characteristic.
  AtlasOptions options = test_options();
  options.max_normal_deviation_deg = 180.0;
  const Mesh sphere = make_icosphere(3);
  const Atlas a = build_atlas(sphere, options);
  const CheckSummary s = check_atlas(sphere, a, options);
  EXPECT_GE(s.charts, 2);
  const Mesh torus = make_torus(48, 24);
  const Atlas b = build_atlas(torus, options);
  const CheckSummary t = check_atlas(torus, b, options);
  EXPECT_GE(t.charts, 2);
}

TEST(Atlas, FlatAnnulusIsCut) {
  // A flat ring: one normal everywhere, and LSCM would map it isometrically without a flip, so
  // only the disk test (Euler characteristic 0 ≠ 1) can make the atlas cut it.
  Mesh ring;
  const int sectors = 48, radii = 4;
  for (int i = 0; i < sectors; ++i) {
    const double angle = 2.0 * kPi * i / sectors;
    for (int j = 0; j <= radii; ++j) {
      const double r = 0.2 + 0.3 * j / radii;
      ring.positions.emplace_back(static_cast<float>(r * std::cos(angle)),
                                  static_cast<float>(r * std::sin(angle)), 0.0f);
    }
  }
  const auto id = [&](int i, int j) { return (i % sectors) * (radii + 1) + j; };
  for (int i = 0; i < sectors; ++i) {
    for (int j = 0; j < radii; ++j) {
      ring.faces.emplace_back(id(i, j), id(i + 1, j), id(i + 1, j + 1));
      ring.faces.emplace_back(id(i, j), id(i + 1, j + 1), id(i, j + 1));
    }
  }
  const AtlasOptions options = test_options();
  const Atlas atlas = build_atlas(ring, options);
  const CheckSummary s = check_atlas(ring, atlas, options);
  EXPECT_GE(s.charts, 2);
  EXPECT_NEAR(s.stretch, 1.0, 1e-4);
}

TEST(Atlas, SpiralRampThatWouldFoldOverItselfIsSplit) {
  // A ramp winding 1.5 turns with a tiny pitch: one disk, normals within a few degrees of +Z, and
  // almost developable, so LSCM maps it nearly isometrically onto itself, overlapping. Only the
  // boundary-crossing test can make the atlas split it; check_atlas counts doubly covered texels.
  Mesh ramp;
  const int steps = 180, across = 3;
  for (int i = 0; i <= steps; ++i) {
    const double angle = 3.0 * kPi * i / steps;
    for (int j = 0; j <= across; ++j) {
      const double r = 0.3 + 0.1 * j / across;
      ramp.positions.emplace_back(static_cast<float>(r * std::cos(angle)),
                                  static_cast<float>(r * std::sin(angle)),
                                  static_cast<float>(0.01 * angle / (2.0 * kPi)));
    }
  }
  for (int i = 0; i < steps; ++i) {
    for (int j = 0; j < across; ++j) {
      const int a = i * (across + 1) + j, b = (i + 1) * (across + 1) + j;
      ramp.faces.emplace_back(a, b, b + 1);
      ramp.faces.emplace_back(a, b + 1, a + 1);
    }
  }
  const AtlasOptions options = test_options();
  const Atlas atlas = build_atlas(ramp, options);
  const CheckSummary s = check_atlas(ramp, atlas, options);
  EXPECT_GE(s.charts, 2);
}

TEST(Atlas, ChartsBeforePackingAreFlipFreeDisksWithinStretch) {
  const Mesh sphere = bumpy_sphere(4);
  AtlasOptions options;
  const std::size_t default_charts =
      atlas_detail::chart_and_parameterize(sphere, options).charts.size();
  // Tight enough that 60° caps fail it and the split-and-redo path runs.
  options.max_chart_stretch = 1.0005;
  atlas_detail::validate_atlas_input(sphere, options);
  const atlas_detail::ChartedMesh charted = atlas_detail::chart_and_parameterize(sphere, options);
  std::printf("[atlas] bumpy sphere 4: %zu charts at max stretch 2, %zu at %.4f\n", default_charts,
              charted.charts.size(), options.max_chart_stretch);
  EXPECT_GT(charted.charts.size(), default_charts);
  std::vector<int> count(sphere.faces.size(), 0);
  for (const auto& chart : charted.charts) {
    ASSERT_EQ(chart.faces.size(), chart.triangles.size());
    EXPECT_LE(chart.l2_stretch, options.max_chart_stretch);
    EXPECT_GE(chart.l2_stretch, 1.0 - 1e-9);
    double area = 0.0;
    for (std::size_t i = 0; i < chart.faces.size(); ++i) {
      ++count[chart.faces[i]];
      area += area3(sphere, chart.faces[i]);
      const Eigen::Vector3i& t = chart.triangles[i];
      const Eigen::Vector2d u = chart.uv[t[1]] - chart.uv[t[0]];
      const Eigen::Vector2d v = chart.uv[t[2]] - chart.uv[t[0]];
      EXPECT_GT(u.x() * v.y() - u.y() * v.x(), 0.0);
      // Every UV vertex sits at the 3D position of its corner.
      for (int k = 0; k < 3; ++k) {
        EXPECT_EQ(sphere.positions[chart.vertex_position[t[k]]],
                  sphere.positions[sphere.faces[chart.faces[i]][k]]);
      }
    }
    EXPECT_NEAR(chart.surface_area, area, 1e-9 * area + 1e-12);
  }
  for (const int c : count) EXPECT_EQ(c, 1);
  EXPECT_TRUE(charted.degenerate_faces.empty());
}

TEST(Atlas, OverlapCheckSeesOverlappingCharts) {
  // The checker itself: two charts on the same texels, and two charts one texel apart.
  Atlas atlas;
  atlas.uvs = {{0.1f, 0.1f},   {0.1f, 0.3f},   {0.3f, 0.1f},
               {0.15f, 0.15f}, {0.15f, 0.35f}, {0.35f, 0.15f}};
  atlas.uv_faces = {{0, 1, 2}, {3, 4, 5}};
  atlas.face_chart = {0, 1};
  // The common part is a right triangle with legs of 0.1 (25.6 texels): ~330 texels.
  EXPECT_GT(count_overlapping_texels(atlas, 256), 300);
  EXPECT_LT(count_overlapping_texels(atlas, 256), 420);
  EXPECT_GT(count_doubly_covered_centres(atlas, 256), 300);
  const float gap = 1.5f / 256.0f;  // diagonal edge of chart 0 to chart 1's corner: > 1 texel
  atlas.uvs = {{0.1f, 0.1f},       {0.1f, 0.3f},      {0.3f, 0.1f}, {0.2f + gap, 0.2f + gap},
               {0.2f + gap, 0.4f}, {0.4f, 0.2f + gap}};
  EXPECT_EQ(count_overlapping_texels(atlas, 256), 0);
  EXPECT_EQ(count_doubly_covered_centres(atlas, 256), 0);
  atlas.face_chart = {0, 0};
  atlas.uvs[3] = {0.15f, 0.15f};
  EXPECT_EQ(count_overlapping_texels(atlas, 256), 0);      // charts only: this is one chart
  EXPECT_GT(count_doubly_covered_centres(atlas, 256), 0);  // but it folds over itself
  // Two neighbours sharing an edge through texel centres count each centre once at most.
  atlas.uvs = {{0.0f, 0.0f}, {0.5f, 0.5f}, {0.5f, 0.0f}, {0.0f, 0.5f}};
  atlas.uv_faces = {{0, 1, 2}, {0, 3, 1}};
  EXPECT_EQ(count_doubly_covered_centres(atlas, 256), 0);
}

TEST(Atlas, ChartsDoNotDependOnThreadCount) {
  const Mesh spot = read_mesh(fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
  AtlasOptions one, two;
  one.threads = 1;
  two.threads = 2;
  const auto a = atlas_detail::chart_and_parameterize(spot, one);
  const auto b = atlas_detail::chart_and_parameterize(spot, two);
  ASSERT_EQ(a.charts.size(), b.charts.size());
  for (std::size_t c = 0; c < a.charts.size(); ++c) {
    EXPECT_EQ(a.charts[c].faces, b.charts[c].faces);
    EXPECT_EQ(a.charts[c].uv, b.charts[c].uv);
  }
}

TEST(Atlas, StretchOfKnownMaps) {
  // A right triangle mapped to itself: 1; scaled by 3 uniformly: still 1 (normalized).
  const Eigen::Vector3d p0(0, 0, 0), p1(1, 0, 0), p2(0, 1, 0);
  atlas_detail::StretchSum same;
  same.add(p0, p1, p2, {0, 0}, {1, 0}, {0, 1});
  EXPECT_NEAR(same.value(), 1.0, 1e-12);
  atlas_detail::StretchSum scaled;
  scaled.add(p0, p1, p2, {0, 0}, {3, 0}, {0, 3});
  EXPECT_NEAR(scaled.value(), 1.0, 1e-12);
  // uv = (x / 2, y): |S_s| = 2, |S_t| = 1; A2 / A3 = 1/2.
  atlas_detail::StretchSum squeezed;
  squeezed.add(p0, p1, p2, {0, 0}, {0.5, 0}, {0, 1});
  EXPECT_NEAR(squeezed.value(), std::sqrt(2.5) * std::sqrt(0.5), 1e-12);
}

TEST(Atlas, RefusesBadInput) {
  const Mesh spot = read_mesh(fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
  AtlasOptions options;
  options.max_faces = 1000;
  try {
    (void)build_atlas(spot, options);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("5856"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("1000"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)build_atlas(Mesh{}), InputError);
  Mesh nan = make_quad();
  nan.positions[1].x() = NAN;
  EXPECT_THROW((void)build_atlas(nan), InputError);
  Mesh out_of_range = make_quad();
  out_of_range.faces[0][2] = 99;
  EXPECT_THROW((void)build_atlas(out_of_range), InputError);
  Mesh negative = make_quad();
  negative.faces[0][0] = -1;
  EXPECT_THROW((void)build_atlas(negative), InputError);
  Mesh flat;
  flat.positions = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  flat.faces = {{0, 1, 2}, {0, 0, 1}};
  EXPECT_THROW((void)build_atlas(flat), InputError);
  const Mesh quad = make_quad();
  for (const auto& change : std::vector<void (*)(AtlasOptions&)>{
           [](AtlasOptions& o) { o.resolution = 0; },
           [](AtlasOptions& o) { o.gutter = -1; },
           [](AtlasOptions& o) { o.gutter = 4096; },
           [](AtlasOptions& o) { o.max_normal_deviation_deg = 0.0; },
           [](AtlasOptions& o) { o.max_normal_deviation_deg = NAN; },
           [](AtlasOptions& o) { o.max_chart_stretch = 0.5; },
           [](AtlasOptions& o) { o.threads = -2; },
       }) {
    AtlasOptions bad;
    change(bad);
    EXPECT_THROW((void)build_atlas(quad, bad), InputError);
  }
  Atlas wrong;
  EXPECT_THROW((void)with_atlas(quad, wrong), InputError);
}

}  // namespace
}  // namespace e3d
