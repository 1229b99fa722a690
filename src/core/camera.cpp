#include "core/camera.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/error.hpp"

namespace e3d {

namespace {

double radians(double degrees) { return degrees * std::numbers::pi / 180.0; }

}  // namespace

Eigen::Vector3d camera_position(const Camera& camera) {
  const double yaw = radians(camera.yaw_deg);
  const double pitch = radians(camera.pitch_deg);
  return camera.distance * Eigen::Vector3d(-std::sin(yaw) * std::cos(pitch), std::sin(pitch),
                                           -std::cos(yaw) * std::cos(pitch));
}

Eigen::Matrix3d view_rotation(const Camera& camera) {
  const Eigen::Vector3d back = camera_position(camera).normalized();  // view +z
  const double yaw = radians(camera.yaw_deg);
  Eigen::Vector3d up(0.0, 1.0, 0.0);
  if (std::abs(back.dot(up)) > 1.0 - 1e-9) {
    // Straight above or below: take "up" as the horizontal direction the yaw faces.
    const double s = camera.pitch_deg > 0.0 ? 1.0 : -1.0;
    up = s * Eigen::Vector3d(std::sin(yaw), 0.0, std::cos(yaw));
  }
  const Eigen::Vector3d right = up.cross(back).normalized();
  const Eigen::Vector3d true_up = back.cross(right);
  Eigen::Matrix3d r;
  r.row(0) = right;
  r.row(1) = true_up;
  r.row(2) = back;
  return r;
}

Eigen::Vector3d view_direction(const Camera& camera) {
  return -view_rotation(camera).row(2).transpose();
}

Eigen::Vector3d world_to_view(const Camera& camera, const Eigen::Vector3d& world) {
  return view_rotation(camera) * (world - camera_position(camera));
}

Eigen::Vector3d view_to_world(const Camera& camera, const Eigen::Vector3d& view) {
  return view_rotation(camera).transpose() * view + camera_position(camera);
}

double pixel_size(const Camera& camera) {
  return 2.0 * camera.half_extent / static_cast<double>(std::min(camera.width, camera.height));
}

Eigen::Vector2d view_to_pixel(const Camera& camera, const Eigen::Vector3d& view) {
  const double s = pixel_size(camera);
  return {0.5 * camera.width + view.x() / s, 0.5 * camera.height - view.y() / s};
}

Eigen::Vector3d pixel_to_view(const Camera& camera, const Eigen::Vector2d& pixel, double depth) {
  const double s = pixel_size(camera);
  return {(pixel.x() - 0.5 * camera.width) * s, (0.5 * camera.height - pixel.y()) * s, -depth};
}

Eigen::Vector2d world_to_pixel(const Camera& camera, const Eigen::Vector3d& world) {
  return view_to_pixel(camera, world_to_view(camera, world));
}

Eigen::Vector3d pixel_to_world(const Camera& camera, const Eigen::Vector2d& pixel, double depth) {
  return view_to_world(camera, pixel_to_view(camera, pixel, depth));
}

Camera fit_camera(const Mesh& mesh, double yaw_deg, double pitch_deg, int width, int height,
                  double fill, double distance) {
  if (width <= 0 || height <= 0) throw InputError("camera resolution must be positive");
  if (!(fill > 0.0 && fill <= 1.0)) throw InputError("camera fill must be in (0, 1]");
  if (mesh.positions.empty()) throw InputError("cannot fit a camera to an empty mesh");
  Camera camera;
  camera.yaw_deg = yaw_deg;
  camera.pitch_deg = pitch_deg;
  camera.distance = distance;
  camera.width = width;
  camera.height = height;
  const Eigen::Matrix3d r = view_rotation(camera);
  double reach = 0.0;
  for (const auto& p : mesh.positions) {
    const Eigen::Vector3d v = r * p.cast<double>();  // the centre projects to the image centre
    reach = std::max({reach, std::abs(v.x()), std::abs(v.y())});
  }
  if (!(reach > 0.0)) throw InputError("cannot fit a camera to a mesh of zero size");
  camera.half_extent = reach / fill;
  return camera;
}

}  // namespace e3d
