#include "geometry/change_region.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "core/error.hpp"
#include "geometry/residual_integration.hpp"

namespace e3d {
namespace {

bool single_channel_of(const Image& im, int h, int w) {
  return im.height() == h && im.width() == w && im.channels() == 1;
}

}  // namespace

ChangeRegion change_region(const GBuffer& render, const Image& refine_mask,
                           const ChangeRegionOptions& options) {
  const int h = render.camera.height;
  const int w = render.camera.width;
  if (!single_channel_of(render.foreground, h, w) || !single_channel_of(render.depth, h, w) ||
      !single_channel_of(render.cosine, h, w) || render.normal.height() != h ||
      render.normal.width() != w || render.normal.channels() != 3) {
    throw InputError("change region: the G-buffer's layers do not match its camera's size");
  }
  if (!single_channel_of(refine_mask, h, w)) {
    throw InputError("change region: the refinement mask must be H×W×1 of the render's size (" +
                     std::to_string(h) + "×" + std::to_string(w) + ")");
  }
  if (options.margin_pixels < 0 || options.feather_pixels < 0 ||
      !(options.min_cosine >= 0.0 && options.min_cosine <= 1.0) ||
      !(options.discontinuity_pixels > 0.0) ||
      !(options.min_normal_z > 0.0 && options.min_normal_z <= 1.0)) {
    throw InputError(
        "change region: margin and feather must be ≥ 0, min_cosine in [0, 1], "
        "discontinuity_pixels > 0 and min_normal_z in (0, 1]");
  }
  const double ps = pixel_size(render.camera);
  const auto fg = [&](int y, int x) { return render.foreground.at(y, x) > 0.5f; };
  const auto slope = [&](int y, int x) {
    const float* n = render.normal.pixel(y, x);
    return depth_slope({n[0], n[1], n[2]}, options.min_normal_z).value_or(Eigen::Vector2d::Zero());
  };

  // Barriers: background, the image border (the padding ring) and both pixels of every
  // discontinuity edge are 0 in `clear`; the distance transform measures to the nearest 0.
  cv::Mat clear(h + 2, w + 2, CV_8U, cv::Scalar(0));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) clear.at<std::uint8_t>(y + 1, x + 1) = fg(y, x) ? 1 : 0;
  }
  ChangeRegion out;
  const auto jump = [&](int y0, int x0, int y1, int x1, bool horizontal) {
    const double dd = (double{render.depth.at(y1, x1)} - render.depth.at(y0, x0)) / ps;
    const Eigen::Vector2d a = slope(y0, x0);
    const Eigen::Vector2d b = slope(y1, x1);
    const double expected = horizontal ? 0.5 * (a.x() + b.x()) : 0.5 * (a.y() + b.y());
    return !(std::abs(dd - expected) <= options.discontinuity_pixels);
  };
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (!fg(y, x)) continue;
      if (x + 1 < w && fg(y, x + 1) && jump(y, x, y, x + 1, true)) {
        clear.at<std::uint8_t>(y + 1, x + 1) = 0;
        clear.at<std::uint8_t>(y + 1, x + 2) = 0;
      }
      if (y + 1 < h && fg(y + 1, x) && jump(y, x, y + 1, x, false)) {
        clear.at<std::uint8_t>(y + 1, x + 1) = 0;
        clear.at<std::uint8_t>(y + 2, x + 1) = 0;
      }
    }
  }
  cv::Mat barrier_distance;
  cv::distanceTransform(clear, barrier_distance, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);

  out.mask = Image(h, w, 1, 0.0f);
  out.weight = Image(h, w, 1, 0.0f);
  cv::Mat inside(h + 2, w + 2, CV_8U, cv::Scalar(0));
  const auto margin = static_cast<float>(options.margin_pixels);
  const auto min_cos = static_cast<float>(options.min_cosine);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (fg(y, x) && clear.at<std::uint8_t>(y + 1, x + 1) == 0) ++out.discontinuity_pixels;
      if (!fg(y, x) || !(render.cosine.at(y, x) >= min_cos) || !(refine_mask.at(y, x) > 0.5f) ||
          !(barrier_distance.at<float>(y + 1, x + 1) > margin)) {
        continue;
      }
      inside.at<std::uint8_t>(y + 1, x + 1) = 1;
      out.mask.at(y, x) = 1.0f;
      ++out.pixels;
    }
  }
  cv::Mat inside_distance;
  cv::distanceTransform(inside, inside_distance, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
  const double ramp = options.feather_pixels + 1.0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (out.mask.at(y, x) == 0.0f) continue;
      const double t = std::min(1.0, inside_distance.at<float>(y + 1, x + 1) / ramp);
      out.weight.at(y, x) =
          options.feather_pixels == 0 ? 1.0f : static_cast<float>(t * t * (3.0 - 2.0 * t));
    }
  }
  return out;
}

}  // namespace e3d
