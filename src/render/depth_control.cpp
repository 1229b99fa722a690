#include "render/depth_control.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.hpp"

namespace e3d {

Image disparity_control(const Image& depth) {
  if (depth.empty() || depth.channels() != 1) {
    throw InputError("disparity_control takes an H×W×1 depth map");
  }
  Image out(depth.height(), depth.width(), 1, 0.0f);
  const auto in = depth.data();
  const auto o = out.data();
  const auto valid = [](float z) { return std::isfinite(z) && z > 0.0f; };
  double lo = std::numeric_limits<double>::infinity();
  double hi = -std::numeric_limits<double>::infinity();
  for (const float z : in) {
    if (!valid(z)) continue;
    const double d = 1.0 / static_cast<double>(z);
    lo = std::min(lo, d);
    hi = std::max(hi, d);
  }
  if (!(lo <= hi)) return out;  // no foreground
  const double range = hi - lo;
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (!valid(in[i])) continue;
    const double d = 1.0 / static_cast<double>(in[i]);
    o[i] = range > 0.0 ? static_cast<float>((d - lo) / range) : 1.0f;
  }
  return out;
}

}  // namespace e3d
