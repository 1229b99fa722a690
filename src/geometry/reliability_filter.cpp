#include "geometry/reliability_filter.hpp"

#include <cmath>
#include <string>

#include "core/error.hpp"

namespace e3d {
namespace {

void check_inputs(const Image& w_u, const Image& w_v, const Image& foreground,
                  const ReliabilityOptions& options) {
  const auto single = [&](const Image& im) {
    return !im.empty() && im.channels() == 1 && im.height() == w_u.height() &&
           im.width() == w_u.width();
  };
  if (!single(w_u) || !single(w_v) || !single(foreground)) {
    throw InputError(
        "reliability filter: w_u, w_v and the foreground must be non-empty HxWx1 images of one "
        "size");
  }
  if (options.erosion < 1 || options.erosion % 2 == 0) {
    throw InputError("reliability filter: erosion size must be odd and >= 1, got " +
                     std::to_string(options.erosion));
  }
  if (!(options.low <= options.high)) {
    throw InputError("reliability filter: low must not exceed high");
  }
}

}  // namespace

Image reliable_weights(const Image& w_u, const Image& w_v, const Image& foreground,
                       const ReliabilityOptions& options) {
  check_inputs(w_u, w_v, foreground, options);
  Image out(w_u.height(), w_u.width(), 1, 0.0f);
  // Compared in float, the weights' precision: 0.6f (0.60000002) is in [0.4, 0.6].
  const float low = static_cast<float>(options.low);
  const float high = static_cast<float>(options.high);
  const auto in_range = [&](float w) { return std::isfinite(w) && w >= low && w <= high; };
  for (int y = 0; y < out.height(); ++y) {
    for (int x = 0; x < out.width(); ++x) {
      if (foreground.at(y, x) > 0.5f && in_range(w_u.at(y, x)) && in_range(w_v.at(y, x))) {
        out.at(y, x) = 1.0f;
      }
    }
  }
  return out;
}

Image reliability_mask(const Image& w_u, const Image& w_v, const Image& foreground,
                       const ReliabilityOptions& options) {
  const Image reliable = reliable_weights(w_u, w_v, foreground, options);
  const int H = reliable.height();
  const int W = reliable.width();
  const int r = options.erosion / 2;
  // What the erosion reads at (y, x): off-image and background pixels count as not kept unless
  // erode_silhouette is off, in which case they do not erode.
  const auto kept_for_erosion = [&](int y, int x) {
    if (y < 0 || y >= H || x < 0 || x >= W) return !options.erode_silhouette;
    if (!(foreground.at(y, x) > 0.5f)) return !options.erode_silhouette;
    return reliable.at(y, x) > 0.5f;
  };
  Image out(H, W, 1, 0.0f);
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      if (!(reliable.at(y, x) > 0.5f)) continue;
      bool keep = true;
      for (int dy = -r; dy <= r && keep; ++dy) {
        for (int dx = -r; dx <= r && keep; ++dx) keep = kept_for_erosion(y + dy, x + dx);
      }
      if (keep) out.at(y, x) = 1.0f;  // reliable ⇒ foreground, so the AND is implied
    }
  }
  return out;
}

}  // namespace e3d
