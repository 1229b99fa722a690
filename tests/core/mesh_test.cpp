#include "core/mesh.hpp"

#include <gtest/gtest.h>

#include <limits>

#include "core/error.hpp"
#include "core/mesh_check.hpp"
#include "core/transform.hpp"

namespace e3d {
namespace {

Mesh two_triangles() {
  Mesh m;
  m.positions = {{0, 0, 0}, {2, 0, 0}, {2, 4, 0}, {0, 4, 1}};
  m.faces = {{0, 1, 2}, {0, 2, 3}};
  return m;
}

TEST(MeshCheck, DropsDegenerateAndDuplicateFaces) {
  Mesh m = two_triangles();
  m.positions.push_back({1, 0, 0});  // collinear with 0 and 1
  m.faces.push_back({0, 0, 2});      // repeated index
  m.faces.push_back({2, 0, 1});      // duplicate of face 0, rotated
  m.faces.push_back({0, 4, 1});      // zero area
  m.face_materials = {0, 0, 0, 0, 0};
  const SanitizeReport r = sanitize_mesh(m, "test.obj");
  EXPECT_EQ(r.degenerate_faces_dropped, 2u);
  EXPECT_EQ(r.duplicate_faces_dropped, 1u);
  EXPECT_EQ(m.faces.size(), 2u);
  EXPECT_EQ(m.face_materials.size(), 2u);
}

TEST(MeshCheck, NanPositionsAreAnErrorThatCountsThem) {
  Mesh m = two_triangles();
  m.positions[1].x() = std::numeric_limits<float>::quiet_NaN();
  m.positions[2].z() = std::numeric_limits<float>::infinity();
  try {
    sanitize_mesh(m, "bad.glb");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("2 of 4"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bad.glb"), std::string::npos);
  }
}

TEST(MeshCheck, OutOfRangeIndexAndNoFacesAreErrors) {
  Mesh m = two_triangles();
  m.faces[1][2] = 4;
  EXPECT_THROW(sanitize_mesh(m, "x"), InputError);
  Mesh empty = two_triangles();
  empty.faces.clear();
  EXPECT_THROW(sanitize_mesh(empty, "x"), InputError);
  Mesh uv = two_triangles();
  uv.uvs = {{0, 0}};
  uv.uv_faces = {{0, 0, 0}, {0, 0, 1}};
  EXPECT_THROW(sanitize_mesh(uv, "x"), InputError);
}

TEST(Transform, NormalizeToUnitBoxAndBack) {
  Mesh m = two_triangles();
  const Mesh original = m;
  const Similarity s = normalize_mesh(m);
  const Bounds b = bounding_box(m);
  EXPECT_NEAR(b.extent().maxCoeff(), 1.0f, 1e-6f);
  EXPECT_TRUE(b.center().isZero(1e-6f));
  apply_similarity(m, s.inverse());
  for (std::size_t i = 0; i < m.positions.size(); ++i) {
    EXPECT_TRUE(m.positions[i].isApprox(original.positions[i], 1e-6f));
  }
}

TEST(Mesh, VertexNormalsOfAPlaneAreItsNormal) {
  Mesh m = two_triangles();
  m.positions[3].z() = 0;
  compute_vertex_normals(m);
  for (const auto& n : m.normals) EXPECT_TRUE(n.isApprox(Eigen::Vector3f(0, 0, 1)));
  EXPECT_NEAR(face_area(m, 0), 4.0, 1e-12);
}

}  // namespace
}  // namespace e3d

#include "core/primitives.hpp"

namespace e3d {
namespace {

TEST(Primitives, IcosphereIsOnTheSphereAndOutwardFacing) {
  Mesh s = make_icosphere(3, 0.5f);
  EXPECT_EQ(s.faces.size(), 20u * 64u);
  double area = 0;
  for (std::size_t f = 0; f < s.faces.size(); ++f) {
    area += face_area(s, f);
    const Eigen::Vector3f c = (s.positions[static_cast<std::size_t>(s.faces[f][0])] +
                               s.positions[static_cast<std::size_t>(s.faces[f][1])] +
                               s.positions[static_cast<std::size_t>(s.faces[f][2])]) /
                              3.0f;
    EXPECT_GT(face_normal(s, f).dot(c), 0.0f);
  }
  for (const auto& p : s.positions) EXPECT_NEAR(p.norm(), 0.5f, 1e-6f);
  // An inscribed polyhedron has slightly less area than the sphere (0.5% at 3 subdivisions).
  EXPECT_LT(area, 3.14159265);
  EXPECT_GT(area, 0.99 * 3.14159265);
  EXPECT_NO_THROW(sanitize_mesh(s, "icosphere"));
}

TEST(Primitives, CubeAndQuadFacesPointAlongTheirNormals) {
  const Mesh c = make_cube(1.0f);
  for (std::size_t f = 0; f < c.faces.size(); ++f) {
    const Eigen::Vector3f n = c.normals[static_cast<std::size_t>(c.normal_faces[f][0])];
    EXPECT_TRUE(face_normal(c, f).isApprox(n)) << f;
  }
  const Mesh q = make_quad(0.5f, 3);
  EXPECT_EQ(q.faces.size(), 18u);
  for (std::size_t f = 0; f < q.faces.size(); ++f) {
    EXPECT_TRUE(face_normal(q, f).isApprox(Eigen::Vector3f(0, 0, 1)));
  }
}

}  // namespace
}  // namespace e3d

#include "core/mesh_stats.hpp"

namespace e3d {
namespace {

TEST(MeshStats, SeamSplitVerticesDoNotOpenTheSurface) {
  // A cube stored with 4 vertices per side (as glTF stores UV seams) is still closed.
  const Mesh cube = make_cube(1.0f);
  const MeshStats s = compute_stats(cube);
  EXPECT_EQ(s.vertices, 24u);
  EXPECT_EQ(s.boundary_edges, 0u);
  EXPECT_EQ(s.non_manifold_edges, 0u);
  EXPECT_EQ(s.connected_components, 1u);
  EXPECT_NEAR(s.surface_area, 6.0, 1e-9);
  const MeshStats q = compute_stats(make_quad(0.5f, 2));
  EXPECT_EQ(q.boundary_edges, 8u);
  EXPECT_EQ(q.problems.size(), 1u);  // the open boundary
  Mesh no_uv = make_icosphere(1);
  no_uv.positions.push_back({2, 2, 2});
  const MeshStats n = compute_stats(no_uv);
  EXPECT_EQ(n.unreferenced_vertices, 1u);
  EXPECT_EQ(n.problems.size(), 2u);  // no UVs, one unused vertex
}

}  // namespace
}  // namespace e3d
