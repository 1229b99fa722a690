#pragma once
// The texture tests' colour field: affine in the position, so that interpolating a triangle's
// corners and evaluating at the interpolated point agree exactly. Shared by bake_test.cpp and
// export_test.cpp.

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <functional>
#include <span>

#include "render/gbuffer.hpp"
#include "render/surface_color.hpp"

namespace e3d::testing_fixture {

inline Eigen::Vector3f affine_color(const Eigen::Vector3f& p) {
  return Eigen::Vector3f(0.5f + 0.4f * p.x(), 0.5f + 0.3f * p.y() - 0.1f * p.z(),
                         0.5f + 0.4f * p.z() + 0.1f * p.x());
}

// A SurfaceColorSource with that colour, alpha 0 (unseen) where `unseen` says so.
class PositionColor final : public SurfaceColorSource {
 public:
  std::function<bool(const Eigen::Vector3f&)> unseen;
  void colors(std::span<const Eigen::Vector3f> points, std::span<const Eigen::Vector3f>,
              std::span<Eigen::Vector4f> out) const override {
    for (std::size_t i = 0; i < points.size(); ++i) {
      const bool hidden = unseen && unseen(points[i]);
      const Eigen::Vector3f c = affine_color(points[i]);
      out[i] = hidden ? Eigen::Vector4f::Zero() : Eigen::Vector4f(c.x(), c.y(), c.z(), 1.0f);
    }
  }
};

// PSNR over the foreground of a rendered colour layer against affine_color at each hit point.
inline double psnr_against_affine(const GBuffer& g) {
  double se = 0.0;
  std::int64_t n = 0;
  for (int y = 0; y < g.camera.height; ++y) {
    for (int x = 0; x < g.camera.width; ++x) {
      if (g.foreground.at(y, x) < 0.5f) continue;
      const float* p = g.position.pixel(y, x);
      const Eigen::Vector3f want = affine_color({p[0], p[1], p[2]});
      for (int c = 0; c < 3; ++c) se += std::pow(g.color.at(y, x, c) - want[c], 2.0);
      n += 3;
    }
  }
  return 10.0 * std::log10(static_cast<double>(n) / se);
}

}  // namespace e3d::testing_fixture
