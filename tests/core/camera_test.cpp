#include "core/camera.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

namespace e3d {
namespace {

Camera square_camera(double yaw, double pitch) {
  Camera c;
  c.yaw_deg = yaw;
  c.pitch_deg = pitch;
  c.half_extent = 0.6;
  c.width = 200;
  c.height = 100;
  return c;
}

TEST(Camera, AuthorsConventionYawZeroLooksAlongPlusZ) {
  const Camera c = square_camera(0, 0);
  EXPECT_TRUE(camera_position(c).isApprox(Eigen::Vector3d(0, 0, -1.5)));
  EXPECT_TRUE(view_direction(c).isApprox(Eigen::Vector3d(0, 0, 1)));
  // Looking along +Z with +Y up, image right is world −X.
  EXPECT_TRUE(view_rotation(c).row(0).transpose().isApprox(Eigen::Vector3d(-1, 0, 0)));
}

TEST(Camera, YawNinetySitsOnMinusXAndPositivePitchIsAbove) {
  EXPECT_TRUE(camera_position(square_camera(90, 0)).isApprox(Eigen::Vector3d(-1.5, 0, 0), 1e-12));
  const Eigen::Vector3d above = camera_position(square_camera(30, 45));
  EXPECT_GT(above.y(), 0.0);
  EXPECT_NEAR(above.norm(), 1.5, 1e-12);
  EXPECT_LT(view_direction(square_camera(30, 45)).y(), 0.0);  // looks down
}

TEST(Camera, ViewFrameIsRightHandedOrthonormalEverywhere) {
  for (double pitch : {-90.0, -45.0, 0.0, 30.0, 89.0, 90.0}) {
    for (double yaw : {0.0, 45.0, 90.0, 200.0}) {
      const Eigen::Matrix3d r = view_rotation(square_camera(yaw, pitch));
      EXPECT_TRUE((r * r.transpose()).isIdentity(1e-12)) << yaw << " " << pitch;
      EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
    }
  }
}

TEST(Camera, AsymmetricPointsLandOnTheExpectedImageSide) {
  // From yaw 0 (camera at −Z), a point at +Y is in the upper half, a point at −X on the right.
  const Camera c = square_camera(0, 0);
  const Eigen::Vector2d top = world_to_pixel(c, {0, 0.3, 0});
  const Eigen::Vector2d right = world_to_pixel(c, {-0.3, 0, 0});
  EXPECT_LT(top.y(), c.height / 2.0);
  EXPECT_GT(right.x(), c.width / 2.0);
  // Depth of the origin is the camera distance; a point nearer the camera has smaller depth.
  EXPECT_NEAR(-world_to_view(c, {0, 0, 0}).z(), 1.5, 1e-12);
  EXPECT_LT(-world_to_view(c, {0, 0, -0.4}).z(), 1.5);
}

TEST(Camera, PixelAndWorldRoundTrip) {
  const Camera c = square_camera(137, -20);
  const Eigen::Vector3d p(0.12, -0.3, 0.25);
  const Eigen::Vector3d v = world_to_view(c, p);
  const Eigen::Vector2d px = view_to_pixel(c, v);
  EXPECT_TRUE(pixel_to_world(c, px, -v.z()).isApprox(p, 1e-12));
  // The shorter side (height 100) spans 2 × half_extent.
  EXPECT_NEAR(pixel_size(c), 2 * 0.6 / 100, 1e-15);
  EXPECT_TRUE(view_to_pixel(c, {0, 0.6, -1}).isApprox(Eigen::Vector2d(100, 0)));
}

TEST(Camera, FitCoversNinetyPercentOfHalfTheImage) {
  Mesh m;
  m.positions = {{-0.5f, -0.2f, 0.1f}, {0.4f, 0.25f, -0.3f}, {0.0f, 0.1f, 0.45f}};
  m.faces = {{0, 1, 2}};
  const Camera c = fit_camera(m, 0, 0, 256, 256);
  double reach = 0;
  for (const auto& p : m.positions) {
    const Eigen::Vector2d px = world_to_pixel(c, p.cast<double>());
    reach = std::max({reach, std::abs(px.x() - 128), std::abs(px.y() - 128)});
  }
  EXPECT_NEAR(reach, 0.9 * 128, 1e-9);
}

}  // namespace
}  // namespace e3d
