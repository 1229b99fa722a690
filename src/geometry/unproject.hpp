#pragma once
// Unprojection of the kept pixels of an integrated view to world space (DESIGN.md section 6, after
// the reliability filter): oriented points for the fusion's Poisson reconstruction, and a
// triangulated patch mesh of the same pixels (two triangles per 2×2 block of kept pixels).
//
// Inputs, all of camera.height × camera.width (DESIGN.md section 2):
//   depth   H×W×1 view-space depth in world units (distance in front of the camera plane)
//   normals H×W×3 view-space unit normals (x right, y up, z toward the camera)
//   kept    H×W×1 mask, kept where > 0.5 (e.g. reliability_mask AND foreground)
// A kept pixel whose depth or normal is non-finite (e.g. +inf background depth), or whose normal
// has zero length, is skipped (as if not kept).
//
// Pixel (x, y) lands at pixel_to_world(camera, {x + 0.5, y + 0.5}, depth) (its centre); its world
// normal is view_rotation(camera)ᵀ · n (the view axes are the rows of view_rotation), normalized.

#include <Eigen/Core>
#include <vector>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "core/mesh.hpp"

namespace e3d {

struct OrientedPoints {
  std::vector<Eigen::Vector3f> positions;  // world space
  std::vector<Eigen::Vector3f> normals;    // world space, unit
  std::vector<Eigen::Vector2i> pixels;     // (x, y) of the source pixel, row-major order
};

// The world-space normal of a view-space normal: view_rotation(camera)ᵀ n.
Eigen::Vector3d view_normal_to_world(const Camera& camera, const Eigen::Vector3d& view_normal);

// Every usable kept pixel, in row-major order. Throws InputError when a layer's size does not
// match the camera or its channel count is wrong.
OrientedPoints unproject_points(const Image& depth, const Image& normals, const Image& kept,
                                const Camera& camera);

// The patch mesh: one vertex per usable kept pixel (the points above, same order), per-vertex
// normals (normal_faces = faces), and for every 2×2 block of pixels (x, y), (x+1, y), (x, y+1),
// (x+1, y+1) that are all usable two triangles, split along the (x, y)–(x+1, y+1) diagonal and
// wound counter-clockwise as seen from the camera (the face normal points toward the camera:
// face_normal · view_direction < 0 for any depths, since the orthographic projection of each
// triangle keeps its counter-clockwise order). No UVs or colours. Same throws.
Mesh patch_mesh(const Image& depth, const Image& normals, const Image& kept, const Camera& camera);

}  // namespace e3d
