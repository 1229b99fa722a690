#pragma once
// Orthographic camera looking at the origin (DESIGN.md section 2).
//
// Placement. A view is (yaw, pitch) in degrees. The camera sits on a sphere of radius `distance`
// (default 1.5) at
//     c = distance · (−sin(yaw)·cos(pitch),  sin(pitch),  −cos(yaw)·cos(pitch))
// so (0, 0) is at (0, 0, −distance) looking along +Z (the authors' convention), positive pitch
// is above the object looking down, and yaw = 90 is at −X looking along +X (yaw turns the camera
// about +Y by the right-hand rule). Up is +Y; at pitch ±90 the up vector is the yaw direction.
//
// View frame: x to the right of the image, y up, z toward the camera (right-handed), origin at the
// camera centre. A world point p has view coordinates v = R (p − c) with R's rows = the axes.
// Depth is the distance in front of the camera plane, depth = −v.z (larger is farther).
//
// Pixels: the image is width × height; pixel (i, j) (column i, row j, row 0 at the top) covers
// [i, i+1) × [j, j+1) and its centre is (i + 0.5, j + 0.5). The window is square-pixelled with
// half_extent world units from the image centre to the nearer image edge:
//     px = W/2 + v.x / s,   py = H/2 − v.y / s,   s = 2·half_extent / min(W, H) world units/pixel.

#include <Eigen/Core>

#include "core/mesh.hpp"

namespace e3d {

struct Camera {
  double yaw_deg = 0.0;
  double pitch_deg = 0.0;
  double distance = 1.5;     // from the origin, world units
  double half_extent = 0.5;  // the "zoom": world units from image centre to the nearer edge
  int width = 512;
  int height = 512;
};

// Camera centre in world coordinates.
Eigen::Vector3d camera_position(const Camera& camera);
// Rows: view x (right), y (up), z (toward the camera) expressed in world coordinates.
Eigen::Matrix3d view_rotation(const Camera& camera);
// Unit direction the camera looks along (world), = −(row 2 of view_rotation).
Eigen::Vector3d view_direction(const Camera& camera);

Eigen::Vector3d world_to_view(const Camera& camera, const Eigen::Vector3d& world);
Eigen::Vector3d view_to_world(const Camera& camera, const Eigen::Vector3d& view);
// Continuous pixel coordinates (x right, y down) of a view-space point.
Eigen::Vector2d view_to_pixel(const Camera& camera, const Eigen::Vector3d& view);
// The view-space point at continuous pixel coordinates `pixel` and depth `depth`.
Eigen::Vector3d pixel_to_view(const Camera& camera, const Eigen::Vector2d& pixel, double depth);
Eigen::Vector2d world_to_pixel(const Camera& camera, const Eigen::Vector3d& world);
Eigen::Vector3d pixel_to_world(const Camera& camera, const Eigen::Vector2d& pixel, double depth);
// World units per pixel.
double pixel_size(const Camera& camera);

// A camera at (yaw, pitch) whose half_extent is fitted to `mesh` (DESIGN.md section 2): the largest
// projected distance of a vertex from the image centre along x or y covers `fill` (0.9) of half
// the image. Throws InputError for an empty mesh or non-positive size.
Camera fit_camera(const Mesh& mesh, double yaw_deg, double pitch_deg, int width, int height,
                  double fill = 0.9, double distance = 1.5);

}  // namespace e3d
