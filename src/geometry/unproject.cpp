#include "geometry/unproject.hpp"

#include <cmath>
#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include "core/error.hpp"

namespace e3d {
namespace {

void check_layers(const Image& depth, const Image& normals, const Image& kept,
                  const Camera& camera) {
  const auto fits = [&](const Image& im, int channels) {
    return im.height() == camera.height && im.width() == camera.width && im.channels() == channels;
  };
  if (!fits(depth, 1) || !fits(normals, 3) || !fits(kept, 1)) {
    throw InputError("unproject: depth (HxWx1), normals (HxWx3) and kept (HxWx1) must match the " +
                     std::to_string(camera.width) + "x" + std::to_string(camera.height) +
                     " camera");
  }
}

// Index of the point of each pixel (−1: not usable), and the points themselves.
OrientedPoints collect(const Image& depth, const Image& normals, const Image& kept,
                       const Camera& camera, std::vector<int>* index) {
  check_layers(depth, normals, kept, camera);
  const Eigen::Matrix3d Rt = view_rotation(camera).transpose();
  OrientedPoints out;
  if (index) index->assign(static_cast<std::size_t>(camera.width) * camera.height, -1);
  for (int y = 0; y < camera.height; ++y) {
    for (int x = 0; x < camera.width; ++x) {
      if (!(kept.at(y, x) > 0.5f)) continue;
      const double d = depth.at(y, x);
      const Eigen::Vector3d n(normals.at(y, x, 0), normals.at(y, x, 1), normals.at(y, x, 2));
      if (!std::isfinite(d) || !n.allFinite() || n.norm() < 1e-6) continue;
      const Eigen::Vector3d p = pixel_to_world(camera, {x + 0.5, y + 0.5}, d);
      if (index) {
        (*index)[static_cast<std::size_t>(y) * camera.width + x] =
            static_cast<int>(out.positions.size());
      }
      out.positions.push_back(p.cast<float>());
      out.normals.push_back((Rt * n).normalized().cast<float>());
      out.pixels.emplace_back(x, y);
    }
  }
  return out;
}

}  // namespace

Eigen::Vector3d view_normal_to_world(const Camera& camera, const Eigen::Vector3d& view_normal) {
  return view_rotation(camera).transpose() * view_normal;
}

OrientedPoints unproject_points(const Image& depth, const Image& normals, const Image& kept,
                                const Camera& camera) {
  return collect(depth, normals, kept, camera, nullptr);
}

Mesh patch_mesh(const Image& depth, const Image& normals, const Image& kept, const Camera& camera) {
  std::vector<int> index;
  OrientedPoints points = collect(depth, normals, kept, camera, &index);
  Mesh mesh;
  mesh.positions = std::move(points.positions);
  mesh.normals = std::move(points.normals);
  const int W = camera.width;
  const auto at = [&](int x, int y) { return index[static_cast<std::size_t>(y) * W + x]; };
  for (int y = 0; y + 1 < camera.height; ++y) {
    for (int x = 0; x + 1 < W; ++x) {
      const int tl = at(x, y);
      const int tr = at(x + 1, y);
      const int bl = at(x, y + 1);
      const int br = at(x + 1, y + 1);
      if (tl < 0 || tr < 0 || bl < 0 || br < 0) continue;
      // Image rows grow downward while view y grows upward, so (TL, BL, BR) and (TL, BR, TR) are
      // counter-clockwise in the view's x–y plane, seen from +z (the camera side).
      mesh.faces.emplace_back(tl, bl, br);
      mesh.faces.emplace_back(tl, br, tr);
    }
  }
  mesh.normal_faces = mesh.faces;
  mesh.materials.push_back(Material{.name = "patch"});
  return mesh;
}

}  // namespace e3d
