#include "render/texture_sample.hpp"

#include <algorithm>
#include <cmath>

namespace e3d {

namespace {

// Brings a texture coordinate into one period of the wrap mode before it is scaled to texels, so
// that the float → int conversion below can never overflow, whatever the magnitude of the UV.
// The result selects the same texels as the original coordinate: repeat has period 1, mirror 2,
// and clamp is constant beyond the edges.
double reduce(float t, WrapMode mode) {
  double c = std::isfinite(t) ? static_cast<double>(t) : 0.0;
  switch (mode) {
    case WrapMode::kRepeat: c -= std::floor(c); break;
    case WrapMode::kMirror: c -= 2.0 * std::floor(0.5 * c); break;
    case WrapMode::kClamp: c = std::clamp(c, -1.0, 2.0); break;
  }
  return c;
}

Eigen::Vector4f texel(const Image& texture, int x, int y) {
  const float* p = texture.pixel(y, x);
  switch (texture.channels()) {
    case 1: return {p[0], p[0], p[0], 1.0f};
    case 3: return {p[0], p[1], p[2], 1.0f};
    default: return {p[0], p[1], p[2], p[3]};
  }
}

}  // namespace

int wrap_texel(int i, int size, WrapMode mode) {
  switch (mode) {
    case WrapMode::kRepeat: {
      const int r = i % size;
      return r < 0 ? r + size : r;
    }
    case WrapMode::kClamp: return std::clamp(i, 0, size - 1);
    case WrapMode::kMirror: {
      const int period = 2 * size;
      int r = i % period;
      if (r < 0) r += period;
      return r < size ? r : period - 1 - r;
    }
  }
  return std::clamp(i, 0, size - 1);
}

Eigen::Vector4f sample_bilinear(const Image& texture, const Eigen::Vector2f& uv, WrapMode wrap_u,
                                WrapMode wrap_v) {
  if (texture.empty()) return Eigen::Vector4f::Ones();
  const int w = texture.width();
  const int h = texture.height();
  // Continuous texel coordinates with texel centres on integers.
  const double x = reduce(uv.x(), wrap_u) * w - 0.5;
  const double y = reduce(uv.y(), wrap_v) * h - 0.5;
  const double fx0 = std::floor(x);
  const double fy0 = std::floor(y);
  const auto ax = static_cast<float>(x - fx0);
  const auto ay = static_cast<float>(y - fy0);
  const int x0 = static_cast<int>(fx0);
  const int y0 = static_cast<int>(fy0);
  const int xa = wrap_texel(x0, w, wrap_u);
  const int xb = wrap_texel(x0 + 1, w, wrap_u);
  const int ya = wrap_texel(y0, h, wrap_v);
  const int yb = wrap_texel(y0 + 1, h, wrap_v);
  const Eigen::Vector4f top = (1.0f - ax) * texel(texture, xa, ya) + ax * texel(texture, xb, ya);
  const Eigen::Vector4f bottom =
      (1.0f - ax) * texel(texture, xa, yb) + ax * texel(texture, xb, yb);
  return (1.0f - ay) * top + ay * bottom;
}

}  // namespace e3d
