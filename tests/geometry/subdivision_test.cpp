#include "geometry/subdivision.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <set>

#include "../camera_fixture.hpp"
#include "core/error.hpp"
#include "core/primitives.hpp"
#include "geometry/mesh_topology.hpp"
#include "geometry/welded_normals.hpp"
#include "render/gbuffer.hpp"
#include "seam_checks.hpp"
#include "view_fixture.hpp"

namespace e3d {
namespace {

using testing_fixture::make_camera;

std::shared_ptr<const Image> checker_texture() {
  auto t = std::make_shared<Image>(16, 16, 4, 1.0f);
  for (int y = 0; y < 16; ++y) {
    for (int x = 0; x < 16; ++x) {
      t->at(y, x, 0) = static_cast<float>(x) / 15.0f;
      t->at(y, x, 1) = static_cast<float>(y) / 15.0f;
      t->at(y, x, 2) = ((x / 2 + y / 2) % 2) ? 1.0f : 0.0f;
    }
  }
  return t;
}

double total_area(const Mesh& m) {
  double a = 0.0;
  for (std::size_t f = 0; f < m.faces.size(); ++f) a += face_area(m, f);
  return a;
}

double longest_projected_edge(const Mesh& m, const Camera& cam) {
  double longest = 0.0;
  for (const auto& f : m.faces) {
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector2d a = world_to_pixel(cam, m.positions[f[k]].cast<double>());
      const Eigen::Vector2d b = world_to_pixel(cam, m.positions[f[(k + 1) % 3]].cast<double>());
      longest = std::max(longest, (a - b).norm());
    }
  }
  return longest;
}

// Barycentric coordinates of p in the triangle (a, b, c), all 3D and coplanar.
Eigen::Vector3d barycentric(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                            const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d n = (b - a).cross(c - a);
  const double area = n.squaredNorm();
  const double wb = (p - a).cross(c - a).dot(n) / area;
  const double wc = (b - a).cross(p - a).dot(n) / area;
  return {1.0 - wb - wc, wb, wc};
}

// Every corner of every output face lies in its parent face, and its UV is the parent's UVs
// interpolated there: midpoints are placed and textured exactly.
void expect_inside_parents(const Mesh& in, const SubdivisionResult& r) {
  ASSERT_EQ(r.face_parent.size(), r.mesh.faces.size());
  double worst_uv = 0.0;
  double worst_bary = 0.0;
  for (std::size_t f = 0; f < r.mesh.faces.size(); ++f) {
    const auto parent = static_cast<std::size_t>(r.face_parent[f]);
    const Eigen::Vector3i& t = in.faces[parent];
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d w = barycentric(
          r.mesh.positions[r.mesh.faces[f][k]].cast<double>(), in.positions[t[0]].cast<double>(),
          in.positions[t[1]].cast<double>(), in.positions[t[2]].cast<double>());
      worst_bary = std::max(worst_bary, -w.minCoeff());
      if (!in.has_uvs()) continue;
      const Eigen::Vector2d uv = w[0] * in.uvs[in.uv_faces[parent][0]].cast<double>() +
                                 w[1] * in.uvs[in.uv_faces[parent][1]].cast<double>() +
                                 w[2] * in.uvs[in.uv_faces[parent][2]].cast<double>();
      worst_uv = std::max(
          worst_uv, (uv - r.mesh.uvs[r.mesh.uv_faces[f][k]].cast<double>()).cwiseAbs().maxCoeff());
    }
  }
  EXPECT_LT(worst_bary, 1e-5);
  EXPECT_LT(worst_uv, 1e-5);
}

TEST(MeshTopology, WeldsExactDuplicatesOnly) {
  Mesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {-0.0f, 0, 0}, {1, 0, 0}, {1, 1e-7f, 0}};
  const Weld w = weld_positions(m);
  EXPECT_EQ(w.count, 3);
  EXPECT_EQ(w.id, (std::vector<int>{0, 1, 0, 1, 2}));
}

TEST(MeshTopology, LocksBoundaryNonManifoldAndBowtieVertices) {
  const Camera cam = make_camera(0, 0, 32, 0.5);
  Mesh m = test::view_grid(cam, 0.3, 3, 1.5);  // 4×4 vertices, 4 interior
  Weld w = weld_positions(m);
  std::vector<int> all(static_cast<std::size_t>(w.count));
  std::iota(all.begin(), all.end(), 0);
  std::vector<std::uint8_t> locked = locked_vertices(m, w, all);
  int count = 0;
  for (const auto l : locked) count += l;
  EXPECT_EQ(count, 12);
  EXPECT_EQ(locked[5] + locked[6] + locked[9] + locked[10], 0);
  const EdgeCensus c0 = edge_census(m, w);
  EXPECT_EQ(c0.boundary, 12);
  EXPECT_EQ(c0.non_manifold, 0);
  // A fin on the interior edge 5–6 makes it non-manifold.
  m.positions.push_back(test::at_view(cam, 0.0, 0.1, 1.7));
  m.faces.emplace_back(5, 6, static_cast<int>(m.positions.size()) - 1);
  m.normal_faces.clear();
  m.uv_faces.clear();
  w = weld_positions(m);
  all.push_back(w.count - 1);
  locked = locked_vertices(m, w, all);
  EXPECT_EQ(locked[5], 1);
  EXPECT_EQ(locked[6], 1);
  EXPECT_EQ(locked[9] + locked[10], 0);
  EXPECT_EQ(edge_census(m, w).non_manifold, 1);
  // Bowtie: two closed fans (tetrahedra) sharing one vertex; each edge has two faces.
  Mesh b;
  b.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {-1, 0, 0}, {0, -1, 0}, {0, 0, -1}};
  for (const auto& f : std::vector<Eigen::Vector3i>{{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}}) {
    b.faces.push_back(f);
    b.faces.emplace_back(f[0] == 0 ? 0 : f[0] + 3, f[2] == 0 ? 0 : f[2] + 3,
                         f[1] == 0 ? 0 : f[1] + 3);
  }
  const Weld bw = weld_positions(b);
  EXPECT_EQ(edge_census(b, bw).boundary, 0);
  EXPECT_EQ(edge_census(b, bw).non_manifold, 0);
  const std::vector<int> ids = {0, 1, 2};
  const auto bl = locked_vertices(b, bw, ids);
  EXPECT_EQ(bl[0], 1) << "the shared apex joins two fans";
  EXPECT_EQ(bl[1] + bl[2], 0);
}

// Two halves of a plane share a seam of duplicated positions with equal normals: smooth there,
// and after a seam vertex moves both copies get one new normal. A cube's corners are creases and
// stay hard.
TEST(WeldedNormals, SmoothSeamsStaySmoothAndHardEdgesHard) {
  const Camera cam = make_camera(0, 0, 32, 0.5);
  Mesh m = test::view_rect(cam, -0.4, 0.0, -0.4, 0.4, 2, 1.5);
  test::append(m, test::view_rect(cam, 0.0, 0.4, -0.4, 0.4, 2, 1.5));
  const Weld w = weld_positions(m);
  EXPECT_EQ(w.count, 15);
  const std::vector<Eigen::Vector3f> smooth = welded_shading_normals(m, w);
  for (const auto& n : smooth) EXPECT_NEAR(n.norm(), 1.0f, 1e-6f);
  // Position 5 (left half, x = 0, middle row) and its copy 12 in the right half.
  ASSERT_EQ(w.id[5], w.id[12]);
  const Eigen::Vector3f lift = (-view_direction(cam)).cast<float>() * 0.05f;
  m.positions[5] += lift;
  m.positions[12] += lift;
  std::vector<std::uint8_t> dirty(static_cast<std::size_t>(w.count), 1);
  const auto before = m.normals;
  recompute_corner_normals(m, w, dirty);
  // Seam vertex 2 (top of the seam; its copy is 9) is next to the lifted one: it tilts, both
  // copies alike.
  ASSERT_EQ(w.id[2], w.id[9]);
  EXPECT_EQ(m.normals[5], m.normals[12]) << "a smooth seam would shade with a crease";
  EXPECT_EQ(m.normals[2], m.normals[9]) << "a smooth seam would shade with a crease";
  EXPECT_LT(m.normals[2].dot(before[2]), 0.999f)
      << "a neighbour of the moved vertex kept its normal";
  EXPECT_EQ(m.normals[0], before[0]) << "a corner far from the move changed";

  Mesh cube = make_cube(1.0f);
  const Weld cw = weld_positions(cube);
  for (const auto& n : welded_shading_normals(cube, cw)) EXPECT_EQ(n, Eigen::Vector3f::Zero());
  for (std::size_t i = 0; i < cube.positions.size(); ++i) {
    if (cw.id[i] == cw.id[0]) cube.positions[i] *= 1.2f;  // pull one corner out
  }
  recompute_corner_normals(cube, cw, std::vector<std::uint8_t>(8, 1));
  std::vector<Eigen::Vector3f> at_corner;
  for (std::size_t f = 0; f < cube.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      if (cw.id[static_cast<std::size_t>(cube.faces[f][k])] == cw.id[0]) {
        at_corner.push_back(cube.normals[static_cast<std::size_t>(cube.normal_faces[f][k])]);
      }
    }
  }
  ASSERT_GE(at_corner.size(), 3u);
  float least = 1.0f;
  for (const auto& p : at_corner) {
    for (const auto& q : at_corner) least = std::min(least, p.dot(q));
  }
  EXPECT_LT(least, 0.5f) << "the cube's hard edges were smoothed over";
}

// A textured plane refined everywhere: edges end at most max_edge_pixels long, the split is
// conforming (no interior boundary edge, which a T-junction would leave), area is kept, and a
// render of the result is the render of the input (UVs exactly interpolated).
TEST(Subdivision, ConformingAndCarriesUvsOnTexturedPlane) {
  const Camera cam = make_camera(0, 0, 64, 0.5);
  Mesh m = test::view_grid(cam, 0.4, 2, 1.5);
  m.materials[0].base_color_texture = checker_texture();
  m.materials[0].wrap_u = m.materials[0].wrap_v = WrapMode::kClamp;
  const Image active(64, 64, 1, 1.0f);
  const std::vector<std::uint8_t> all(m.faces.size(), 1);
  SubdivisionOptions o;
  o.max_edge_pixels = 2.0;
  const SubdivisionResult r = subdivide_in_view(m, weld_positions(m), cam, active, all, o);
  EXPECT_FALSE(r.cap_hit);
  EXPECT_GE(r.rounds, 4);
  EXPECT_GT(r.mesh.faces.size(), 8u * 100);
  EXPECT_LE(longest_projected_edge(r.mesh, cam), 2.0 + 1e-6);
  EXPECT_GT(longest_projected_edge(r.mesh, cam), 1.0) << "split no further than needed";
  EXPECT_NEAR(total_area(r.mesh), total_area(m), 1e-6 * total_area(m));
  const EdgeCensus c = edge_census(r.mesh, r.weld);
  EXPECT_EQ(c.non_manifold, 0);
  for (const auto& [a, b] : test::welded_boundary(r.mesh)) {
    const Eigen::Vector3d va = world_to_view(cam, {a[0], a[1], a[2]});
    const Eigen::Vector3d vb = world_to_view(cam, {b[0], b[1], b[2]});
    const bool on_outline =
        (std::abs(std::abs(va.x()) - 0.4) < 1e-5 && std::abs(va.x() - vb.x()) < 1e-5) ||
        (std::abs(std::abs(va.y()) - 0.4) < 1e-5 && std::abs(va.y() - vb.y()) < 1e-5);
    ASSERT_TRUE(on_outline) << "an interior boundary edge: a T-junction";
  }
  expect_inside_parents(m, r);
  ASSERT_EQ(r.position_parents.size(), r.mesh.positions.size() - m.positions.size());
  const GBuffer before = render_gbuffer(m, cam);
  const GBuffer after = render_gbuffer(r.mesh, cam);
  EXPECT_EQ(before.foreground, after.foreground);
  double worst = 0.0;
  for (std::size_t i = 0; i < before.color.data().size(); ++i) {
    worst = std::max(worst, double(std::abs(before.color.data()[i] - after.color.data()[i])));
  }
  EXPECT_LT(worst, 1e-4);
}

// A cube with duplicated positions along every edge (as from glTF) and one UV chart per side,
// refined under a disc that covers a corner region of three sides: the welded mesh stays closed
// and edge-manifold, positions on a split seam stay coincident, and each side's UVs stay its own.
TEST(Subdivision, CubeSeamsStayClosed) {
  const Camera cam = make_camera(30, 30, 64, 0.6);
  const Mesh cube = make_cube(0.8f);
  const Weld weld = weld_positions(cube);
  EXPECT_EQ(weld.count, 8);
  Image active(64, 64, 1, 0.0f);
  const Eigen::Vector2d corner = world_to_pixel(cam, {-0.4, 0.4, -0.4});  // the corner seen
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      if (std::hypot(x + 0.5 - corner.x(), y + 0.5 - corner.y()) < 14) active.at(y, x) = 1.0f;
    }
  }
  const std::vector<std::uint8_t> all(cube.faces.size(), 1);
  SubdivisionOptions o;
  o.max_edge_pixels = 3.0;
  const SubdivisionResult r = subdivide_in_view(cube, weld, cam, active, all, o);
  EXPECT_GT(r.mesh.faces.size(), 200u);
  EXPECT_TRUE(test::welded_boundary(r.mesh).empty()) << "a crack along a seam";
  const EdgeCensus c = edge_census(r.mesh, r.weld);
  EXPECT_EQ(c.boundary, 0);
  EXPECT_EQ(c.non_manifold, 0);
  // Euler characteristic of the welded sphere.
  EXPECT_EQ(static_cast<std::int64_t>(r.weld.count) - c.manifold +
                static_cast<std::int64_t>(r.mesh.faces.size()),
            2);
  // The weld of the output by value is the weld it reports: new seam positions are bitwise
  // coincident, and there are more positions than welded vertices among the new ones.
  EXPECT_EQ(weld_positions(r.mesh).count, r.weld.count);
  EXPECT_LT(r.weld.count - weld.count,
            static_cast<int>(r.mesh.positions.size() - cube.positions.size()));
  expect_inside_parents(cube, r);
}

// On a coarse sphere with its exact normals, Phong midpoints land far closer to the sphere than
// straight ones, and welded coincident positions still coincide.
TEST(Subdivision, PhongMidpointsFollowTheShadingNormals) {
  const Camera cam = make_camera(0, 0, 64, 0.6);
  const Mesh sphere = make_icosphere(1, 0.5f);
  const Weld weld = weld_positions(sphere);
  std::vector<Eigen::Vector3f> normals(static_cast<std::size_t>(weld.count));
  for (std::size_t i = 0; i < sphere.positions.size(); ++i) {
    normals[static_cast<std::size_t>(weld.id[i])] = sphere.positions[i].normalized();
  }
  const Image active(64, 64, 1, 1.0f);
  const std::vector<std::uint8_t> all(sphere.faces.size(), 1);
  SubdivisionOptions o;
  o.max_edge_pixels = 4.0;
  const auto worst = [](const Mesh& m) {
    double e = 0.0;
    for (const auto& p : m.positions) e = std::max(e, std::abs(p.cast<double>().norm() - 0.5));
    return e;
  };
  o.phong_shape = 0.0;
  const SubdivisionResult flat = subdivide_in_view(sphere, weld, cam, active, all, o, normals);
  o.phong_shape = 0.75;
  const SubdivisionResult phong = subdivide_in_view(sphere, weld, cam, active, all, o, normals);
  EXPECT_GT(worst(flat.mesh), 0.02);
  EXPECT_LT(worst(phong.mesh), 0.5 * worst(flat.mesh));
  EXPECT_EQ(edge_census(phong.mesh, phong.weld).boundary, 0);
  EXPECT_EQ(weld_positions(phong.mesh).count, phong.weld.count);
  EXPECT_THROW(
      (void)subdivide_in_view(sphere, weld, cam, active, all, o, std::vector<Eigen::Vector3f>(3)),
      InputError);
}

TEST(Subdivision, CapAndScope) {
  const Camera cam = make_camera(0, 0, 64, 0.5);
  const Mesh m = test::view_grid(cam, 0.4, 8, 1.5);
  const std::vector<std::uint8_t> all(m.faces.size(), 1);
  // Only a small disc is active: faces far from it keep their corners.
  Image active(64, 64, 1, 0.0f);
  for (int y = 10; y < 16; ++y) {
    for (int x = 10; x < 16; ++x) active.at(y, x) = 1.0f;
  }
  SubdivisionOptions o;
  o.max_edge_pixels = 1.0;
  const SubdivisionResult r = subdivide_in_view(m, weld_positions(m), cam, active, all, o);
  EXPECT_FALSE(r.cap_hit);
  EXPECT_GT(r.mesh.faces.size(), 100u);
  EXPECT_LT(r.mesh.faces.size(), 2000u) << "a 6×6-pixel patch needs no mesh-wide refinement";
  const std::size_t last = m.faces.size() - 1;  // bottom right, far from the patch
  EXPECT_EQ(r.mesh.faces[last], m.faces[last]);
  EXPECT_EQ(edge_census(r.mesh, r.weld).non_manifold, 0);
  // A cap below what the patch needs: honoured, and reported.
  o.max_faces = 400;
  const SubdivisionResult capped = subdivide_in_view(m, weld_positions(m), cam, active, all, o);
  EXPECT_TRUE(capped.cap_hit);
  EXPECT_LE(capped.mesh.faces.size(), 400u);
  EXPECT_GT(capped.mesh.faces.size(), m.faces.size());
  EXPECT_EQ(edge_census(capped.mesh, capped.weld).non_manifold, 0);
  expect_inside_parents(m, capped);
  // Not selected: nothing happens.
  const std::vector<std::uint8_t> none(m.faces.size(), 0);
  const SubdivisionResult idle = subdivide_in_view(m, weld_positions(m), cam, active, none, o);
  EXPECT_EQ(idle.mesh.faces, m.faces);
  EXPECT_EQ(idle.rounds, 0);
  EXPECT_THROW((void)subdivide_in_view(m, weld_positions(m), cam, Image(8, 8, 1), all, o),
               InputError);
}

}  // namespace
}  // namespace e3d
