#include "geometry/unproject.hpp"

#include <gtest/gtest.h>

#include "../camera_fixture.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "core/error.hpp"
#include "core/primitives.hpp"
#include "render/gbuffer.hpp"

namespace e3d {
namespace {

using testing_fixture::make_camera;

Eigen::Vector3d at3(const Image& im, int y, int x) {
  return {im.at(y, x, 0), im.at(y, x, 1), im.at(y, x, 2)};
}

int complete_blocks(const Image& usable) {
  int n = 0;
  for (int y = 0; y + 1 < usable.height(); ++y) {
    for (int x = 0; x + 1 < usable.width(); ++x) {
      n += usable.at(y, x) > 0.5f && usable.at(y, x + 1) > 0.5f && usable.at(y + 1, x) > 0.5f &&
                   usable.at(y + 1, x + 1) > 0.5f
               ? 1
               : 0;
    }
  }
  return n;
}

TEST(Unproject, PlaneLandsOnPlane) {
  // The quad z = 0, |x|, |y| ≤ 0.5 (box diagonal √2), seen obliquely from its +Z side.
  const Mesh quad = make_quad(0.5f, 4);
  const Camera cam = make_camera(200.0, 20.0, 64, 0.8);
  const GBuffer g = render_gbuffer(quad, cam);
  const OrientedPoints pts = unproject_points(g.depth, g.normal, g.foreground, cam);
  ASSERT_GT(pts.positions.size(), 1000u);
  double max_off_plane = 0.0;
  double max_vs_hit = 0.0;
  double max_normal_err = 0.0;
  for (std::size_t i = 0; i < pts.positions.size(); ++i) {
    const Eigen::Vector3d p = pts.positions[i].cast<double>();
    const Eigen::Vector2i px = pts.pixels[i];
    max_off_plane = std::max(max_off_plane, std::abs(p.z()));
    EXPECT_LE(std::abs(p.x()), 0.5 + 1e-4);
    EXPECT_LE(std::abs(p.y()), 0.5 + 1e-4);
    max_vs_hit = std::max(max_vs_hit, (p - at3(g.position, px.y(), px.x())).norm());
    max_normal_err =
        std::max(max_normal_err, (pts.normals[i].cast<double>() - Eigen::Vector3d(0, 0, 1)).norm());
  }
  EXPECT_LT(max_off_plane, 1e-4);
  EXPECT_LT(max_vs_hit, 1e-4);
  EXPECT_LT(max_normal_err, 1e-5);
  std::printf("plane: %zu points, max |z| %.2e, max distance to hit %.2e, max normal err %.2e\n",
              pts.positions.size(), max_off_plane, max_vs_hit, max_normal_err);
}

TEST(Unproject, SphereLandsOnSphere) {
  const float r = 0.5f;
  const Mesh sphere = make_icosphere(4, r);
  const Camera cam = make_camera(30.0, -20.0, 96, 0.6);
  const GBuffer g = render_gbuffer(sphere, cam);
  const OrientedPoints pts = unproject_points(g.depth, g.normal, g.foreground, cam);
  ASSERT_GT(pts.positions.size(), 3000u);
  double max_vs_hit = 0.0;
  double max_face_dist = 0.0;
  double max_radius_err = 0.0;
  double max_angle = 0.0;
  const Eigen::Vector3d toward_camera = -view_direction(cam);
  for (std::size_t i = 0; i < pts.positions.size(); ++i) {
    const Eigen::Vector3d p = pts.positions[i].cast<double>();
    const Eigen::Vector2i px = pts.pixels[i];
    max_vs_hit = std::max(max_vs_hit, (p - at3(g.position, px.y(), px.x())).norm());
    // Independent of the renderer's hit point: distance to the plane of the face hit there.
    const auto f = static_cast<std::size_t>(g.face_at(px.y(), px.x()));
    const Eigen::Vector3d p0 =
        sphere.positions[static_cast<std::size_t>(sphere.faces[f][0])].cast<double>();
    max_face_dist =
        std::max(max_face_dist, std::abs((p - p0).dot(face_normal(sphere, f).cast<double>())));
    max_radius_err = std::max(max_radius_err, std::abs(p.norm() - r));
    const Eigen::Vector3d n = pts.normals[i].cast<double>();
    EXPECT_NEAR(n.norm(), 1.0, 1e-5);
    max_angle = std::max(max_angle, std::acos(std::clamp(n.dot(p.normalized()), -1.0, 1.0)));
    // Seen side: the world normal faces the camera.
    EXPECT_GT(n.dot(toward_camera), -1e-3);
  }
  // Same surface as the renderer's hit points (box 1: 1e−4 of it).
  EXPECT_LT(max_vs_hit, 1e-4);
  EXPECT_LT(max_face_dist, 1e-4);
  // On the icosphere, whose flat faces sag at most ~5e−4 inside the sphere at 4 subdivisions.
  EXPECT_LT(max_radius_err, 1e-3);
  // The interpolated vertex normals (p_i / r) of a flat face are parallel to the interpolated
  // point itself, so the world normal must be radial; a wrong rotation (R instead of Rᵀ) is off
  // by tens of degrees at this view.
  EXPECT_LT(max_angle * 180.0 / M_PI, 0.1);
  std::printf(
      "sphere: %zu points, max distance to hit %.2e, to face plane %.2e, max |r - 0.5| %.2e, "
      "max normal angle %.3f deg\n",
      pts.positions.size(), max_vs_hit, max_face_dist, max_radius_err, max_angle * 180.0 / M_PI);
}

TEST(Unproject, PatchMeshWindingAndCount) {
  const Mesh sphere = make_icosphere(3, 0.5f);
  const Camera cam = make_camera(-60.0, 35.0, 64, 0.6);
  const GBuffer g = render_gbuffer(sphere, cam);
  // A kept mask with holes: the foreground minus a checkerboard of 5×5 squares, plus a kept
  // background pixel that has no depth (must be skipped).
  Image kept = g.foreground;
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      if (((x / 5) + (y / 5)) % 3 == 0) kept.at(y, x) = 0.0f;
    }
  }
  kept.at(0, 0) = 1.0f;
  ASSERT_EQ(g.foreground.at(0, 0), 0.0f);
  Image usable = kept;
  usable.at(0, 0) = 0.0f;
  const Mesh patch = patch_mesh(g.depth, g.normal, kept, cam);
  const OrientedPoints pts = unproject_points(g.depth, g.normal, kept, cam);
  int usable_count = 0;
  for (const float v : usable.data()) usable_count += v > 0.5f ? 1 : 0;
  EXPECT_EQ(static_cast<int>(patch.positions.size()), usable_count);
  EXPECT_EQ(pts.positions.size(), patch.positions.size());
  const int blocks = complete_blocks(usable);
  ASSERT_GT(blocks, 500);
  EXPECT_EQ(static_cast<int>(patch.faces.size()), 2 * blocks);
  EXPECT_EQ(patch.normal_faces, patch.faces);
  EXPECT_EQ(patch.normals.size(), patch.positions.size());
  const Eigen::Vector3f d = view_direction(cam).cast<float>();
  int facing = 0;
  for (std::size_t f = 0; f < patch.faces.size(); ++f) {
    const Eigen::Vector3f n = face_normal(patch, f);
    facing += n.dot(d) < 0.0f ? 1 : 0;
    // And agrees with its vertices' normals (same side).
    const Eigen::Vector3i t = patch.faces[f];
    EXPECT_GT(n.dot(patch.normals[static_cast<std::size_t>(t[0])]), 0.0f);
  }
  EXPECT_EQ(facing, static_cast<int>(patch.faces.size()));
  // The vertices are the unprojected points.
  for (std::size_t i = 0; i < pts.positions.size(); ++i) {
    EXPECT_EQ(patch.positions[i], pts.positions[i]);
  }
}

TEST(Unproject, EmptyAndBadInput) {
  const Camera cam = make_camera(0.0, 0.0, 8, 0.5);
  const Image depth(8, 8, 1, std::numeric_limits<float>::infinity());
  const Image normals(8, 8, 3, 0.0f);
  const Image kept(8, 8, 1, 1.0f);
  EXPECT_TRUE(unproject_points(depth, normals, kept, cam).positions.empty());
  EXPECT_TRUE(patch_mesh(depth, normals, kept, cam).faces.empty());
  EXPECT_THROW((void)unproject_points(Image(8, 7, 1), normals, kept, cam), InputError);
  EXPECT_THROW((void)patch_mesh(depth, Image(8, 8, 1), kept, cam), InputError);
}

}  // namespace
}  // namespace e3d
