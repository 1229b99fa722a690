#include "render/texture_sample.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace e3d {

namespace {

// floor() without a libm call (the baseline x86-64 target has no SSE4.1 rounding instruction):
// this runs once per axis for every textured pixel the renderer shades.
double fast_floor(double v) {
  if (!(std::abs(v) < 4503599627370496.0)) return v;  // |v| ≥ 2^52 is integral already
  const auto t = static_cast<double>(static_cast<std::int64_t>(v));
  return t > v ? t - 1.0 : t;
}

// Brings a texture coordinate into one period of the wrap mode before it is scaled to texels, so
// that the float → int conversion below cannot overflow whatever the magnitude of the UV, and
// every tap index lands within one texture size of [0, size): repeat has period 1, mirror 2,
// and clamp is constant beyond the edges.
double reduce(float t, WrapMode mode) {
  double c = std::isfinite(t) ? static_cast<double>(t) : 0.0;
  switch (mode) {
    case WrapMode::kRepeat:
      c -= fast_floor(c);
      break;
    case WrapMode::kMirror:
      c -= 2.0 * fast_floor(0.5 * c);
      break;
    case WrapMode::kClamp:
      c = std::clamp(c, -1.0, 2.0);
      break;
  }
  return c;
}

// wrap_texel for the taps of a reduced coordinate: i ∈ [−1, size] (repeat), [−1, 2·size]
// (mirror) or anything (clamp). No integer division.
int wrap_near(int i, int size, WrapMode mode) {
  switch (mode) {
    case WrapMode::kRepeat:
      if (i < 0) return i + size;
      return i >= size ? i - size : i;
    case WrapMode::kMirror:
      if (i >= size) i = 2 * size - 1 - i;
      return i < 0 ? -1 - i : i;
    case WrapMode::kClamp:
      break;
  }
  return std::clamp(i, 0, size - 1);
}

// The weighted sum of the four taps, channel by channel in scalars, into out: assembling Eigen
// vectors from scalar loads here stalled on store-to-load forwarding and cost more than the
// lookups themselves.
template <int C>
void blend(const Image& texture, int xa, int xb, int ya, int yb, float ax, float ay, float* out) {
  const float* base = texture.data().data();
  const auto stride = static_cast<std::size_t>(texture.width()) * C;
  const float* row_a = base + static_cast<std::size_t>(ya) * stride;
  const float* row_b = base + static_cast<std::size_t>(yb) * stride;
  const float* t00 = row_a + static_cast<std::size_t>(xa) * C;
  const float* t10 = row_a + static_cast<std::size_t>(xb) * C;
  const float* t01 = row_b + static_cast<std::size_t>(xa) * C;
  const float* t11 = row_b + static_cast<std::size_t>(xb) * C;
  const float w00 = (1.0f - ax) * (1.0f - ay);
  const float w10 = ax * (1.0f - ay);
  const float w01 = (1.0f - ax) * ay;
  const float w11 = ax * ay;
  for (int k = 0; k < C; ++k) out[k] = w00 * t00[k] + w10 * t10[k] + w01 * t01[k] + w11 * t11[k];
  if constexpr (C == 1) out[1] = out[2] = out[0];
  if constexpr (C != 4) out[3] = 1.0f;
}

}  // namespace

int wrap_texel(int i, int size, WrapMode mode) {
  switch (mode) {
    case WrapMode::kRepeat: {
      const int r = i % size;
      return r < 0 ? r + size : r;
    }
    case WrapMode::kClamp:
      return std::clamp(i, 0, size - 1);
    case WrapMode::kMirror: {
      const int period = 2 * size;
      int r = i % period;
      if (r < 0) r += period;
      return r < size ? r : period - 1 - r;
    }
  }
  return std::clamp(i, 0, size - 1);
}

void sample_bilinear(const Image& texture, float u, float v, WrapMode wrap_u, WrapMode wrap_v,
                     float rgba[4]) {
  if (texture.empty()) {
    rgba[0] = rgba[1] = rgba[2] = rgba[3] = 1.0f;
    return;
  }
  const int w = texture.width();
  const int h = texture.height();
  // Continuous texel coordinates with texel centres on integers.
  const double x = reduce(u, wrap_u) * w - 0.5;
  const double y = reduce(v, wrap_v) * h - 0.5;
  const double fx0 = fast_floor(x);
  const double fy0 = fast_floor(y);
  const auto ax = static_cast<float>(x - fx0);
  const auto ay = static_cast<float>(y - fy0);
  const int x0 = static_cast<int>(fx0);
  const int y0 = static_cast<int>(fy0);
  const int xa = wrap_near(x0, w, wrap_u);
  const int xb = wrap_near(x0 + 1, w, wrap_u);
  const int ya = wrap_near(y0, h, wrap_v);
  const int yb = wrap_near(y0 + 1, h, wrap_v);
  switch (texture.channels()) {
    case 1:
      blend<1>(texture, xa, xb, ya, yb, ax, ay, rgba);
      break;
    case 3:
      blend<3>(texture, xa, xb, ya, yb, ax, ay, rgba);
      break;
    default:
      blend<4>(texture, xa, xb, ya, yb, ax, ay, rgba);
      break;
  }
}

Eigen::Vector4f sample_bilinear(const Image& texture, const Eigen::Vector2f& uv, WrapMode wrap_u,
                                WrapMode wrap_v) {
  Eigen::Vector4f rgba;
  sample_bilinear(texture, uv.x(), uv.y(), wrap_u, wrap_v, rgba.data());
  return rgba;
}

}  // namespace e3d
