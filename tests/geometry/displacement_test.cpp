#include "geometry/displacement.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "../camera_fixture.hpp"
#include "core/error.hpp"
#include "core/primitives.hpp"
#include "geometry/l0_smoothing.hpp"
#include "geometry/mesh_topology.hpp"
#include "geometry/normal_blend.hpp"
#include "seam_checks.hpp"
#include "view_fixture.hpp"

namespace e3d {
namespace {

using testing_fixture::make_camera;

// A view of `mesh` whose models ask for the depth change `dz` (pixels) on top of the render.
DisplacementView view_of(const Mesh& mesh, const Camera& cam,
                         const std::function<double(double, double)>& dz) {
  DisplacementView v;
  v.render = render_gbuffer(mesh, cam);
  v.null_normals = v.render.normal;
  v.target_normals = test::normals_with_depth_change(v.render, v.render.normal, dz);
  v.refine_mask = Image(cam.height, cam.width, 1, 1.0f);
  return v;
}

double view_depth(const Camera& cam, const Eigen::Vector3f& p) {
  return -world_to_view(cam, p.cast<double>()).z();
}

template <typename T>
bool same_bytes(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0;
}

void expect_identical(const Mesh& a, const Mesh& b) {
  EXPECT_TRUE(same_bytes(a.positions, b.positions));
  EXPECT_EQ(a.faces, b.faces);
  EXPECT_TRUE(same_bytes(a.uvs, b.uvs));
  EXPECT_EQ(a.uv_faces, b.uv_faces);
  EXPECT_TRUE(same_bytes(a.normals, b.normals));
  EXPECT_EQ(a.normal_faces, b.normal_faces);
  EXPECT_TRUE(same_bytes(a.colors, b.colors));
  EXPECT_EQ(a.face_materials, b.face_materials);
  EXPECT_EQ(a.materials.size(), b.materials.size());
}

// Options of the solve with Δz = 0 around R and no anchors: the depth change is what the
// gradients say relative to R's border, whatever the input's vertices.
DisplacementOptions fixed_boundary() {
  DisplacementOptions o;
  o.free_boundary = false;
  o.anchor_weight = 0.0;
  return o;
}

// A plane seen frontally whose models ask for a Gaussian bump 8 px high toward the camera, solved
// with a fixed boundary: the displaced vertices lie on the bump (within a quarter pixel), the mesh
// is refined around it only, and the recomputed normals show it.
TEST(Displacement, PlaneBumpMatchesHeight) {
  const Camera cam = make_camera(0, 0, 128, 0.5);
  const double ps = pixel_size(cam);
  const Mesh plane = test::view_grid(cam, 0.4, 8, 1.5);
  const auto bump = test::gaussian(64, 64, -8.0, 9.0);
  const DisplacementView view = view_of(plane, cam, bump);
  DisplacementState state;
  const DisplacementResult r = displace_view(plane, view, state, fixed_boundary());
  const DisplacementStats& s = r.stats;
  EXPECT_GT(s.region_pixels, 8000);
  EXPECT_GT(s.vertices_moved, 500);
  EXPECT_EQ(s.vertices_locked, 0);
  EXPECT_FALSE(s.cap_hit);
  EXPECT_GT(s.faces_out, 2000) << "refined to about a pixel under the bump";
  EXPECT_LT(s.faces_out, 20000) << "and nowhere else";
  EXPECT_NEAR(s.max_step, 8.0 * ps, 0.3 * ps);
  double worst = 0.0;
  for (const auto& p : r.mesh.positions) {
    const Eigen::Vector2d px = world_to_pixel(cam, p.cast<double>());
    const double expected = 1.5 + bump(px.x(), px.y()) * ps;
    worst = std::max(worst, std::abs(view_depth(cam, p) - expected));
  }
  EXPECT_LT(worst, 0.25 * ps) << "worst depth error " << worst / ps << " px";
  // The far corner of the plane keeps its faces.
  EXPECT_EQ(r.mesh.faces[plane.faces.size() - 1], plane.faces.back());
  // Rendered again, the bump's flank has the target's normals (recomputed corner normals).
  const GBuffer after = render_gbuffer(r.mesh, cam);
  for (const auto& [x, y] : {std::pair{73, 64}, std::pair{64, 55}, std::pair{58, 70}}) {
    const Eigen::Vector3d got(after.normal.pixel(y, x)[0], after.normal.pixel(y, x)[1],
                              after.normal.pixel(y, x)[2]);
    const Eigen::Vector3d want(view.target_normals.pixel(y, x)[0],
                               view.target_normals.pixel(y, x)[1],
                               view.target_normals.pixel(y, x)[2]);
    EXPECT_GT(got.normalized().dot(want.normalized()), std::cos(3.0 * 3.14159265 / 180.0))
        << "pixel " << x << "," << y;
  }
  // The region image is φ, the delta is in world units.
  EXPECT_EQ(r.region.at(64, 64), 1.0f);
  EXPECT_EQ(r.region.at(2, 2), 0.0f);
  EXPECT_NEAR(r.delta_depth.at(64, 64), -8.0 * ps, 0.2 * ps);
  EXPECT_EQ(state.cosine.size(), r.mesh.positions.size());
  EXPECT_EQ(state.input_positions, plane.positions.size());
}

// The default solve takes the input to pass through its vertices: asked for the same bump, the
// plane's own vertices move less than half as far as the fixed-boundary solve moves them (the
// anchors hold them; the bump is 8 px), while the midpoints between them still rise.
TEST(Displacement, AnchoredSolveKeepsTheInputsVertices) {
  const Camera cam = make_camera(0, 0, 128, 0.5);
  const double ps = pixel_size(cam);
  const Mesh plane = test::view_grid(cam, 0.4, 8, 1.5);
  const DisplacementView view = view_of(plane, cam, test::gaussian(64, 64, -8.0, 9.0));
  const auto input_moved = [&](const Mesh& m) {
    double most = 0.0;
    for (std::size_t i = 0; i < plane.positions.size(); ++i) {
      most = std::max(most, std::abs(view_depth(cam, m.positions[i]) - 1.5));
    }
    return most;
  };
  DisplacementState fixed_state;
  const double fixed = input_moved(displace_view(plane, view, fixed_state, fixed_boundary()).mesh);
  DisplacementState state;
  const DisplacementResult r = displace_view(plane, view, state);
  double risen = 0.0;
  for (std::size_t i = plane.positions.size(); i < r.mesh.positions.size(); ++i) {
    risen = std::max(risen, 1.5 - view_depth(cam, r.mesh.positions[i]));
  }
  EXPECT_GT(fixed, 5.0 * ps) << "a grid vertex lies near the bump's top";
  EXPECT_LT(input_moved(r.mesh), 0.5 * fixed)
      << input_moved(r.mesh) / ps << " px against " << fixed / ps << " px";
  EXPECT_GT(risen, 2.0 * ps) << risen / ps << " px";
  EXPECT_EQ(state.input_positions, plane.positions.size());
}

// Identity through the real normal pipeline: r0 = UDN(L0(n_r), n_r) as both target and null.
TEST(Displacement, IdentityOnSphereIsBitIdentical) {
  const Mesh sphere = make_icosphere(3, 0.5f);
  const Camera cam = fit_camera(sphere, 20, 10, 64, 64);
  DisplacementView view;
  view.render = render_gbuffer(sphere, cam);
  const Image base = l0_smooth_normals(view.render.normal, view.render.foreground);
  view.null_normals = blend_normals(base, view.render.normal, &view.render.foreground);
  view.target_normals = blend_normals(base, view.render.normal, &view.render.foreground);
  view.refine_mask = Image(64, 64, 1, 1.0f);
  for (const bool fresh : {true, false}) {
    DisplacementState state;
    if (!fresh) state.cosine.assign(sphere.positions.size(), 0.3f);
    const DisplacementState before = state;
    const DisplacementResult r = displace_view(sphere, view, state);
    EXPECT_GT(r.stats.region_pixels, 1000);
    EXPECT_EQ(r.stats.faces_split, 0);
    EXPECT_EQ(r.stats.vertices_moved, 0);
    expect_identical(r.mesh, sphere);
    EXPECT_EQ(state, before);
    for (const float v : r.delta_depth.data()) ASSERT_EQ(v, 0.0f);
  }
}

// A cube (positions duplicated along every edge, one UV chart per side, flat normals) seen from
// (30°, 30°), displaced by a bump centred on the seam between two sides: the seam vertices move,
// coincident positions together, and the welded mesh stays closed and edge-manifold.
TEST(Displacement, CubeSeamDisplacementDoesNotCrack) {
  const Camera cam = make_camera(30, 30, 96, 0.6);
  const double ps = pixel_size(cam);
  const Mesh cube = make_cube(0.8f);
  const Eigen::Vector2d seam = world_to_pixel(cam, {-0.4, 0.0, -0.4});
  const DisplacementView view = view_of(cube, cam, test::gaussian(seam.x(), seam.y(), -5.0, 6.0));
  DisplacementState state;
  const DisplacementResult r = displace_view(cube, view, state);
  EXPECT_GT(r.stats.vertices_moved, 50);
  EXPECT_TRUE(test::welded_boundary(r.mesh).empty()) << "a crack";
  const Weld w = weld_positions(r.mesh);
  const EdgeCensus c = edge_census(r.mesh, w);
  EXPECT_EQ(c.boundary, 0);
  EXPECT_EQ(c.non_manifold, 0);
  EXPECT_EQ(static_cast<std::int64_t>(w.count) - c.manifold +
                static_cast<std::int64_t>(r.mesh.faces.size()),
            2);
  // Seam points (on the line x = z = −0.4 before moving along the ray) near the bump's centre
  // moved toward the camera by most of the bump.
  const Eigen::Vector3d dir = view_direction(cam);
  int on_seam = 0;
  for (const auto& p : r.mesh.positions) {
    const Eigen::Vector3d q = p.cast<double>();
    const double s = (q.x() + 0.4) / dir.x();  // the step that brings q back to x = −0.4
    const Eigen::Vector3d origin = q - s * dir;
    if (std::abs(origin.z() + 0.4) > 1e-5 || (world_to_pixel(cam, q) - seam).norm() > 2.0) {
      continue;
    }
    ++on_seam;
    EXPECT_LT(s, -3.0 * ps) << "a seam vertex near the bump's centre did not move";
  }
  EXPECT_GE(on_seam, 4) << "both sides' copies of some seam vertices";
  // Each side keeps its UV chart: every UV is still in the unit square of its side.
  for (const auto& uv : r.mesh.uvs) {
    EXPECT_GE(uv.minCoeff(), 0.0f);
    EXPECT_LE(uv.maxCoeff(), 1.0f);
  }
}

// A blade one pixel thick along the ray, asked for a dent six pixels deep: its front never
// passes the middle of the blade (the thickness guard), and no face turns over.
TEST(Displacement, ThinBladeKeepsItsFrontInFront) {
  const Camera cam = make_camera(0, 0, 128, 0.5);
  const double ps = pixel_size(cam);
  const double t = ps;  // thickness along the view direction (world z for this camera)
  Mesh blade = make_cube(1.0f);
  for (auto& p : blade.positions) p = Eigen::Vector3f(0.6f * p.x(), 0.6f * p.y(), t * p.z());
  const DisplacementView view = view_of(blade, cam, test::gaussian(64, 64, 6.0, 10.0));
  DisplacementState state;
  const DisplacementResult r = displace_view(blade, view, state);
  EXPECT_GT(r.stats.vertices_moved, 100);
  EXPECT_GT(r.stats.vertices_thickness_limited, 100);
  for (const auto& p : r.mesh.positions) {
    const bool back = std::abs(p.z() - 0.5 * t) < 1e-9;
    EXPECT_TRUE(back || p.z() <= 1e-7) << "a front vertex passed the blade's middle: z = " << p.z();
  }
  int front_faces = 0;
  for (std::size_t f = 0; f < r.mesh.faces.size(); ++f) {
    const Eigen::Vector3f n = face_normal(r.mesh, f);
    const auto& tri = r.mesh.faces[f];
    const float zmax = std::max(
        {r.mesh.positions[tri[0]].z(), r.mesh.positions[tri[1]].z(), r.mesh.positions[tri[2]].z()});
    const bool side = std::abs(n.z()) < 0.5f;  // the blade's rim strips
    if (side) continue;
    if (zmax < 0.25f * t) {
      ++front_faces;
      EXPECT_LT(n.z(), 0.0f) << "a front face turned away from the camera";
    } else {
      EXPECT_GT(n.z(), 0.0f) << "a back face turned toward the camera";
    }
  }
  EXPECT_GT(front_faces, 1000);
  // A render of the result: the front surface stays at or before the blade's middle.
  const GBuffer after = render_gbuffer(r.mesh, cam);
  for (int y = 0; y < 128; ++y) {
    for (int x = 0; x < 128; ++x) {
      if (after.foreground.at(y, x) > 0.5f) {
        ASSERT_LE(after.depth.at(y, x), 1.5 + 1e-6);
      }
    }
  }
}

// An oblique plane (2 px of depth per px) with a fin on one interior edge (a non-manifold edge),
// asked for a narrow ridge whose flank turns faces over unless the flip guard steps in: no plane
// face turns over, the fin edge stays put, the rest moves.
TEST(Displacement, NonManifoldInputAndSteepRidgeFlipNothing) {
  const Camera cam = make_camera(0, 0, 96, 0.5);
  const double ps = pixel_size(cam);
  Mesh m = test::view_grid(cam, 0.4, 4, 1.5);
  const Eigen::Vector3d plane_normal_view = Eigen::Vector3d(2.0, 0.0, 1.0).normalized();
  for (auto& p : m.positions) {
    const Eigen::Vector3d v = world_to_view(cam, p.cast<double>());
    p = test::at_view(cam, v.x(), v.y(), 1.5 + 2.0 * v.x());
  }
  m.normals.assign(m.normals.size(),
                   (view_rotation(cam).transpose() * plane_normal_view).cast<float>());
  // Fin on the edge between grid vertices 11 and 12 (row 2, columns 1–2), behind the plane.
  const Eigen::Vector3d mid = 0.5 * (world_to_view(cam, m.positions[11].cast<double>()) +
                                     world_to_view(cam, m.positions[12].cast<double>()));
  m.positions.push_back(test::at_view(cam, mid.x(), mid.y() + 0.05, -mid.z() + 0.2));
  m.normals.push_back(m.normals[0]);
  m.faces.emplace_back(11, 12, static_cast<int>(m.positions.size()) - 1);
  m.normal_faces.emplace_back(11, 12, static_cast<int>(m.normals.size()) - 1);
  m.uvs.push_back({0.5f, 0.5f});
  m.uv_faces.emplace_back(11, 12, static_cast<int>(m.uvs.size()) - 1);
  const Eigen::Vector2d fin_pixel = view_to_pixel(cam, mid);
  const auto ridge = [&](double x, double y) {
    const double dx = x - fin_pixel.x();
    const double dy = y - fin_pixel.y();
    return -12.0 * std::exp(-dx * dx / 8.0 - dy * dy / 200.0);
  };
  const DisplacementView view = view_of(m, cam, ridge);
  DisplacementState state;
  const DisplacementResult r = displace_view(m, view, state);
  // The ridge's flank asks for −3.6 px/px against the plane's +2: beyond the fold at −2.5.
  double steepest = 0.0;
  for (int x = 1; x < 96; ++x) {
    const int y = static_cast<int>(fin_pixel.y());
    steepest = std::min(steepest, double(r.delta_depth.at(y, x) - r.delta_depth.at(y, x - 1)) / ps);
  }
  EXPECT_LT(steepest, -2.5);
  EXPECT_GT(r.stats.flip_halvings, 0);
  EXPECT_GT(r.stats.vertices_moved, 100);
  EXPECT_GE(r.stats.vertices_locked, 2);
  const Eigen::Vector3d n_plane = view_rotation(cam).transpose() * plane_normal_view;
  int checked = 0;
  for (std::size_t f = 0; f < r.mesh.faces.size(); ++f) {
    bool fin = false;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d v =
          world_to_view(cam, r.mesh.positions[r.mesh.faces[f][k]].cast<double>());
      fin = fin || -v.z() > 1.5 + 2.0 * v.x() + 1e-4;
    }
    if (fin) continue;
    ++checked;
    ASSERT_GT(face_normal(r.mesh, f).cast<double>().dot(n_plane), 0.0)
        << "face " << f << " flipped";
  }
  EXPECT_GT(checked, 1000);
  // The non-manifold edge's ends did not move.
  EXPECT_EQ(r.mesh.positions[11], m.positions[11]);
  EXPECT_EQ(r.mesh.positions[12], m.positions[12]);
}

// 256² so that the solve runs its parallel loops: 1 and 2 threads give the same bytes.
TEST(Displacement, ThreadCountDoesNotChangeBytes) {
  const Camera cam = make_camera(0, 0, 256, 0.5);
  const Mesh plane = test::view_grid(cam, 0.45, 6, 1.5);
  const DisplacementView view = view_of(plane, cam, [](double x, double y) {
    return 4.0 * std::sin(x / 11.0) * std::sin(y / 7.0) *
           std::exp(-((x - 128) * (x - 128) + (y - 128) * (y - 128)) / 3000.0);
  });
  DisplacementOptions one;
  one.threads = 1;
  one.max_edge_pixels = 3.0;  // fewer faces: this test is about the bytes
  DisplacementOptions two = one;
  two.threads = 2;
  DisplacementState s1, s2;
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const DisplacementResult a = displace_view(plane, view, s1, one);
  omp_set_num_threads(2);
  const DisplacementResult b = displace_view(plane, view, s2, two);
  omp_set_num_threads(saved);
  EXPECT_GT(a.stats.region_pixels, 32768);
  EXPECT_GT(a.stats.vertices_moved, 1000);
  expect_identical(a.mesh, b.mesh);
  EXPECT_TRUE(same_bytes(s1.cosine, s2.cosine));
  EXPECT_EQ(a.delta_depth, b.delta_depth);
  EXPECT_EQ(a.stats.cg_iterations, b.stats.cg_iterations);
}

// The most frontal view keeps its displacement: a later, more oblique view does not undo it,
// while a later more frontal one does override an oblique one.
TEST(Displacement, LessFrontalViewDoesNotOverride) {
  const Camera front = make_camera(0, 0, 96, 0.5);
  const Camera oblique = make_camera(25, 0, 96, 0.5);
  const Mesh plane = test::view_grid(front, 0.4, 6, 1.5);
  const Eigen::Vector2d f0 = world_to_pixel(front, {0, 0, 0});
  const Eigen::Vector2d o0 = world_to_pixel(oblique, {0, 0, 0});
  // Gentle enough (slopes ≤ 0.2) that neither view tilts the surface by as much as the 25°
  // between them.
  const auto bump = test::gaussian(f0.x(), f0.y(), -2.0, 6.0);
  const auto dent = test::gaussian(o0.x(), o0.y(), 2.0, 6.0);

  DisplacementState state;
  const DisplacementResult a = displace_view(plane, view_of(plane, front, bump), state);
  ASSERT_GT(a.stats.vertices_moved, 100);
  const DisplacementResult b = displace_view(a.mesh, view_of(a.mesh, oblique, dent), state);
  EXPECT_GT(b.stats.vertices_kept_by_state, 100);
  // Every vertex that the front view moved by more than a tenth of a pixel is where it was.
  const double ps = pixel_size(front);
  int kept = 0;
  for (std::size_t i = 0; i < a.mesh.positions.size(); ++i) {
    if (std::abs(view_depth(front, a.mesh.positions[i]) - 1.5) < 0.1 * ps) continue;
    ++kept;
    EXPECT_EQ(b.mesh.positions[i], a.mesh.positions[i]) << "position " << i;
  }
  EXPECT_GT(kept, 100);

  // The other order: the frontal view moves what the oblique one had moved.
  DisplacementState other;
  const DisplacementResult c = displace_view(plane, view_of(plane, oblique, dent), other);
  ASSERT_GT(c.stats.vertices_moved, 100);
  const DisplacementResult d = displace_view(c.mesh, view_of(c.mesh, front, bump), other);
  EXPECT_EQ(d.stats.vertices_kept_by_state, 0);
  EXPECT_GT(d.stats.vertices_moved, 100);
}

TEST(DisplacementState, SerializesByteExactly) {
  DisplacementState s;
  s.cosine = {0.0f, 0.5f, 1.0f, 1e-30f, -0.0f, 0.70710677f};
  s.input_positions = 4;
  const std::vector<std::uint8_t> bytes = serialize_state(s);
  EXPECT_EQ(bytes.size(), 8u + 16u + 4u * 6u);
  const DisplacementState back = deserialize_state(bytes);
  EXPECT_TRUE(same_bytes(back.cosine, s.cosine));
  EXPECT_EQ(back.input_positions, 4u);
  // The earlier record without input_positions still reads (no anchors for such a run).
  std::vector<std::uint8_t> v1(bytes.begin(), bytes.begin() + 16);
  v1[7] = '1';
  v1.insert(v1.end(), bytes.begin() + 24, bytes.end());
  const DisplacementState old = deserialize_state(v1);
  EXPECT_TRUE(same_bytes(old.cosine, s.cosine));
  EXPECT_EQ(old.input_positions, 0u);
  DisplacementState too_many = s;
  too_many.input_positions = 7;
  EXPECT_THROW((void)deserialize_state(serialize_state(too_many)), InputError);
  EXPECT_EQ(serialize_state(back), bytes);
  EXPECT_TRUE(deserialize_state(serialize_state({})).cosine.empty());
  std::vector<std::uint8_t> cut(bytes.begin(), bytes.end() - 1);
  EXPECT_THROW((void)deserialize_state(cut), InputError);
  std::vector<std::uint8_t> bad = bytes;
  bad[0] = 'X';
  EXPECT_THROW((void)deserialize_state(bad), InputError);
}

TEST(Displacement, RejectsMismatchedInputs) {
  const Camera cam = make_camera(0, 0, 32, 0.5);
  const Mesh plane = test::view_grid(cam, 0.4, 2, 1.5);
  DisplacementView view = view_of(plane, cam, test::gaussian(16, 16, 1, 3));
  DisplacementState wrong;
  wrong.cosine.assign(3, 0.0f);
  EXPECT_THROW((void)displace_view(plane, view, wrong), InputError);
  DisplacementState state;
  view.refine_mask = Image(16, 16, 1, 1.0f);
  EXPECT_THROW((void)displace_view(plane, view, state), InputError);
  const Mesh small = test::view_grid(cam, 0.4, 1, 1.5);
  view = view_of(plane, cam, test::gaussian(16, 16, 1, 3));
  EXPECT_THROW((void)displace_view(small, view, state), InputError) << "a render of another mesh";
}

}  // namespace
}  // namespace e3d
