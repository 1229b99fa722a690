#include "geometry/normal_blend.hpp"

#include <cmath>
#include <string>

#include "core/error.hpp"

namespace e3d {

Eigen::Vector3d clamp_toward_view(const Eigen::Vector3d& n, double min_z) {
  const double len = n.norm();
  if (!(len >= 1e-6)) return {0.0, 0.0, 1.0};
  const Eigen::Vector3d u = n / len;
  if (u.z() >= min_z) return u;
  const double xy = std::hypot(u.x(), u.y());
  if (xy < 1e-12) return {0.0, 0.0, 1.0};
  const double s = std::sqrt(1.0 - min_z * min_z) / xy;
  return {u.x() * s, u.y() * s, min_z};
}

Eigen::Vector3d blend_udn(const Eigen::Vector3d& base, const Eigen::Vector3d& detail) {
  return Eigen::Vector3d(base.x() + detail.x(), base.y() + detail.y(), base.z()).normalized();
}

Eigen::Vector3d blend_whiteout(const Eigen::Vector3d& base, const Eigen::Vector3d& detail) {
  return Eigen::Vector3d(base.x() + detail.x(), base.y() + detail.y(), base.z() * detail.z())
      .normalized();
}

Eigen::Vector3d blend_rnm(const Eigen::Vector3d& base, const Eigen::Vector3d& detail) {
  const Eigen::Vector3d t(base.x(), base.y(), base.z() + 1.0);
  const Eigen::Vector3d u(-detail.x(), -detail.y(), detail.z());
  return (t * (t.dot(u) / t.z()) - u).normalized();
}

Image blend_normals(const Image& base, const Image& detail, const Image* foreground,
                    const NormalBlendOptions& options) {
  if (!(options.min_z > 0.0 && options.min_z < 1.0)) {
    throw InputError("normal blend: min_z must be in (0, 1), got " + std::to_string(options.min_z));
  }
  if (base.empty() || base.channels() != 3 || detail.channels() != 3 ||
      base.height() != detail.height() || base.width() != detail.width()) {
    throw InputError("normal blend: base and detail must be non-empty HxWx3 maps of one size");
  }
  if (foreground && (foreground->height() != base.height() || foreground->width() != base.width() ||
                     foreground->channels() != 1)) {
    throw InputError("normal blend: the foreground mask must be HxWx1 of the normal maps' size");
  }
  Image out(base.height(), base.width(), 3, 0.0f);
  for (int y = 0; y < base.height(); ++y) {
    for (int x = 0; x < base.width(); ++x) {
      if (foreground && !(foreground->at(y, x) > 0.5f)) continue;
      const float* pb = base.pixel(y, x);
      const float* pd = detail.pixel(y, x);
      for (int c = 0; c < 3; ++c) {
        if (!std::isfinite(pb[c]) || !std::isfinite(pd[c])) {
          throw InputError("normal blend: non-finite normal at pixel (" + std::to_string(x) + ", " +
                           std::to_string(y) + ")");
        }
      }
      const Eigen::Vector3d b = clamp_toward_view({pb[0], pb[1], pb[2]}, options.min_z);
      const Eigen::Vector3d d = clamp_toward_view({pd[0], pd[1], pd[2]}, options.min_z);
      Eigen::Vector3d r;
      switch (options.method) {
        case NormalBlendMethod::kUdn:
          r = blend_udn(b, d);
          break;
        case NormalBlendMethod::kWhiteout:
          r = blend_whiteout(b, d);
          break;
        case NormalBlendMethod::kRnm:
          r = blend_rnm(b, d);
          break;
      }
      r = clamp_toward_view(r, options.min_z);
      float* po = out.pixel(y, x);
      for (int c = 0; c < 3; ++c) po[c] = static_cast<float>(r[c]);
    }
  }
  return out;
}

}  // namespace e3d
