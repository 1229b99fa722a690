#pragma once
// Fixtures of the displacement tests (residual_integration_test, subdivision_test,
// displacement_test): meshes written in view coordinates of a camera, and target normal maps made
// from an analytic depth change, so that the expected displacement is known in closed form.

#include <Eigen/Geometry>
#include <cmath>
#include <functional>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "core/mesh.hpp"
#include "render/gbuffer.hpp"

namespace e3d::test {

// Positions given in view coordinates (x right, y up, depth along the view direction) of `camera`.
inline Eigen::Vector3f at_view(const Camera& camera, double x, double y, double depth) {
  return view_to_world(camera, {x, y, -depth}).cast<float>();
}

// An n×n grid of quads over [x0, x1] × [y0, y1] (view x, y) at `depth`, wound counter-clockwise
// seen from the camera, with per-position normals toward the camera and UVs (u along x, v along
// −y, in [0, 1]).
inline Mesh view_rect(const Camera& camera, double x0, double x1, double y0, double y1, int n,
                      double depth) {
  Mesh m;
  const Eigen::Vector3f toward = (-view_direction(camera)).cast<float>();
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      const double x = x0 + (x1 - x0) * i / n;
      const double y = y1 - (y1 - y0) * j / n;
      m.positions.push_back(at_view(camera, x, y, depth));
      m.normals.push_back(toward);
      m.uvs.emplace_back(static_cast<float>(i) / n, static_cast<float>(j) / n);
    }
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const int a = j * (n + 1) + i;  // top left
      const int b = a + 1;            // top right
      const int c = a + n + 1;        // bottom left
      const int d = c + 1;            // bottom right
      // Seen from the camera x goes right and y up: (c, d, b) and (c, b, a) are counter-clockwise.
      m.faces.emplace_back(c, d, b);
      m.faces.emplace_back(c, b, a);
    }
  }
  m.normal_faces = m.faces;
  m.uv_faces = m.faces;
  m.materials.push_back(Material{.name = "grid"});
  return m;
}

// The square grid over [−half, half]².
inline Mesh view_grid(const Camera& camera, double half, int n, double depth) {
  return view_rect(camera, -half, half, -half, half, n, depth);
}

// `b` appended to `a` (positions, faces and every attribute set both have).
inline void append(Mesh& a, const Mesh& b) {
  const Eigen::Vector3i p = Eigen::Vector3i::Constant(static_cast<int>(a.positions.size()));
  const Eigen::Vector3i t = Eigen::Vector3i::Constant(static_cast<int>(a.uvs.size()));
  const Eigen::Vector3i n = Eigen::Vector3i::Constant(static_cast<int>(a.normals.size()));
  a.positions.insert(a.positions.end(), b.positions.begin(), b.positions.end());
  a.uvs.insert(a.uvs.end(), b.uvs.begin(), b.uvs.end());
  a.normals.insert(a.normals.end(), b.normals.begin(), b.normals.end());
  for (const auto& f : b.faces) a.faces.push_back(f + p);
  for (const auto& f : b.uv_faces) a.uv_faces.push_back(f + t);
  for (const auto& f : b.normal_faces) a.normal_faces.push_back(f + n);
}

// Target normals for a depth change Δz(px, py) (pixel units, larger = farther; px, py continuous
// pixel coordinates) on top of `base` (H×W×3 view normals): per foreground pixel the base's slopes
// plus ∂Δz/∂c, ∂Δz/∂r at the pixel centre (central differences), turned back into a unit normal.
inline Image normals_with_depth_change(const GBuffer& g, const Image& base,
                                       const std::function<double(double, double)>& dz) {
  Image out = base;
  constexpr double kStep = 1e-3;
  for (int y = 0; y < g.camera.height; ++y) {
    for (int x = 0; x < g.camera.width; ++x) {
      if (!(g.foreground.at(y, x) > 0.5f)) continue;
      const float* n = base.pixel(y, x);
      const double cx = x + 0.5;
      const double cy = y + 0.5;
      const double su = n[0] / n[2] + (dz(cx + kStep, cy) - dz(cx - kStep, cy)) / (2 * kStep);
      const double sv = -n[1] / n[2] + (dz(cx, cy + kStep) - dz(cx, cy - kStep)) / (2 * kStep);
      const Eigen::Vector3d r = Eigen::Vector3d(su, -sv, 1.0).normalized();
      for (int k = 0; k < 3; ++k) out.at(y, x, k) = static_cast<float>(r[k]);
    }
  }
  return out;
}

// A Gaussian bump of `amplitude` pixels (negative: toward the camera) and σ `sigma` pixels at
// pixel (cx, cy).
inline std::function<double(double, double)> gaussian(double cx, double cy, double amplitude,
                                                      double sigma) {
  return [=](double x, double y) {
    const double r2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
    return amplitude * std::exp(-r2 / (2 * sigma * sigma));
  };
}

}  // namespace e3d::test
