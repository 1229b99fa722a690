#include "views/planner.hpp"

// The per-view maps and numbers of the view planner (views/planner.hpp): seen cosine,
// refinement mask, view score and refine type.

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <string>
#include <utility>

#include "core/error.hpp"
#include "views/planner_detail.hpp"

namespace e3d {
namespace planner_detail {
namespace {

// The depth-test slack grows as tan θ; below this cosine (85°) it stops growing.
constexpr double kMinSlackCosine = 0.087;

// Depth test against view j's depth map (DESIGN.md section 4). The depth map samples the surface
// at pixel centres, not at the point, so on a surface slanted to view j the nearest sample can be
// nearer than the point by up to tan θ times their distance in the image plane (θ between the
// normal and view j's direction): a plain comparison with a 1e−3 tolerance would fail much of a
// slanted surface. So each of the 2×2 pixel centres around the projection that hit the mesh
// predicts the point's depth to first order, and the point is visible when one of them is not
// nearer than that by more than the tolerance. An occluder covering all four samples is nearer by
// far more; the price is that visibility can spill one depth-map pixel past an occluder's edge.
// Using any one of the four, not just the nearest, keeps silhouettes of view j (where some
// samples are background) visible too.
bool visible_in(const ViewProbe& probe, const Eigen::Vector3d& point, double tan_theta,
                double tolerance) {
  const Eigen::Vector3d v = probe.rotation * (point - probe.center);
  const Image& depth = *probe.depth;
  const int w = depth.width();
  const int h = depth.height();
  // Continuous pixel coordinates shifted by half a pixel, so that integers are pixel centres.
  const double px = 0.5 * w + v.x() * probe.inv_pixel - 0.5;
  const double py = 0.5 * h - v.y() * probe.inv_pixel - 0.5;
  if (!(px > -1.0 && py > -1.0 && px < w && py < h)) return false;
  const int x0 = static_cast<int>(std::floor(px));
  const int y0 = static_cast<int>(std::floor(py));
  const double point_depth = -v.z();
  const double slope = tan_theta * probe.pixel;  // depth change per pixel of image-plane distance
  for (int y = std::max(y0, 0); y <= std::min(y0 + 1, h - 1); ++y) {
    for (int x = std::max(x0, 0); x <= std::min(x0 + 1, w - 1); ++x) {
      const float d = depth.at(y, x);
      if (!std::isfinite(d)) continue;
      const double dx = px - x;
      const double dy = py - y;
      const double reach = slope * std::sqrt(dx * dx + dy * dy);
      if (point_depth <= static_cast<double>(d) + reach + tolerance) return true;
    }
  }
  return false;
}

cv::Mat square(int size) { return cv::getStructuringElement(cv::MORPH_RECT, {size, size}); }

}  // namespace

// Probes of the refined views for scoring the view of `camera`. Depth maps are validated by the
// public entry points, once, not on every scoring pass.
std::vector<ViewProbe> make_probes(const Camera& camera, std::span<const RefinedView> refined) {
  const Eigen::Matrix3d rotation = view_rotation(camera);
  std::vector<ViewProbe> probes;
  probes.reserve(refined.size());
  for (const RefinedView& r : refined) {
    ViewProbe p;
    p.rotation = view_rotation(r.camera);
    p.center = camera_position(r.camera);
    // The normal layer is in the scored view's frame; turn d_j into it instead of every normal
    // into the world frame.
    p.toward = rotation * (-view_direction(r.camera));
    p.pixel = pixel_size(r.camera);
    p.inv_pixel = 1.0 / p.pixel;
    p.depth = &r.depth;
    probes.push_back(p);
  }
  return probes;
}

// Seen cosine of foreground pixel (y, x) of `g` (the max of seen_cosine()), except that it stops
// as soon as the max reaches `enough`: scoring only asks whether it reaches tau.
double seen_at(const GBuffer& g, int y, int x, const std::vector<ViewProbe>& probes,
               const SeenCosineOptions& options, double enough) {
  const float* n = g.normal.pixel(y, x);
  const float* q = g.position.pixel(y, x);
  const Eigen::Vector3d normal(n[0], n[1], n[2]);
  const Eigen::Vector3d point(q[0], q[1], q[2]);
  double best = 0.0;
  for (const ViewProbe& p : probes) {
    const double c = std::min(normal.dot(p.toward), 1.0);
    // The cosine is free and the depth test is not: test only views that would raise the max.
    if (c < options.min_cosine || c <= best) continue;
    // tan θ from cos θ, bounded so that grazing views (min_cosine 0) keep a finite slack.
    const double tan_theta = std::sqrt(1.0 - c * c) / std::max(c, kMinSlackCosine);
    if (visible_in(p, point, tan_theta, options.depth_tolerance)) {
      best = c;
      if (best >= enough) break;
    }
  }
  return best;
}

// close, then dilate, `unrefined` (CV_8U, 0/1) into `out`; `tmp` is scratch. OpenCV's default
// border value for morphology is neutral (max for erosion, min for dilation), so the image edge
// neither erodes the mask nor grows it.
void close_and_dilate(const cv::Mat& unrefined, const MaskOptions& options, cv::Mat& tmp,
                      cv::Mat& out) {
  const cv::Mat* closed = &unrefined;
  if (options.close_size > 1) {
    cv::morphologyEx(unrefined, tmp, cv::MORPH_CLOSE, square(options.close_size));
    closed = &tmp;
  }
  if (options.dilate_size > 1) {
    cv::dilate(*closed, out, square(options.dilate_size));
  } else {
    closed->copyTo(out);
  }
}

}  // namespace planner_detail

namespace {

using planner_detail::check_camera;
using planner_detail::check_depth;
using planner_detail::check_gbuffer;
using planner_detail::check_mask_options;
using planner_detail::check_seen_options;
using planner_detail::check_thresholds;
using planner_detail::close_and_dilate;
using planner_detail::make_probes;
using planner_detail::require_single_channel;
using planner_detail::seen_at;
using planner_detail::ViewProbe;

}  // namespace

Image seen_cosine(const GBuffer& gbuffer, std::span<const RefinedView> refined,
                  const SeenCosineOptions& options) {
  check_seen_options(options);
  check_gbuffer(gbuffer);
  for (const RefinedView& r : refined) {
    check_camera(r.camera, "refined view");
    check_depth(r.depth, r.camera, "refined view depth map");
  }
  const std::vector<ViewProbe> probes = make_probes(gbuffer.camera, refined);
  const int h = gbuffer.camera.height;
  const int w = gbuffer.camera.width;
  Image out(h, w, 1, 0.0f);
  if (probes.empty()) return out;
  constexpr double kNoStop = 2.0;  // above any cosine: the full max
#pragma omp parallel for schedule(static)
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (gbuffer.foreground.at(y, x) < 0.5f) continue;
      out.at(y, x) = static_cast<float>(seen_at(gbuffer, y, x, probes, options, kNoStop));
    }
  }
  return out;
}

Image refinement_mask(const Image& seen, const Image& foreground, const MaskOptions& options) {
  check_mask_options(options);
  if (seen.empty()) throw InputError("refinement mask: the seen-cosine map is empty");
  require_single_channel(seen, seen.height(), seen.width(), "seen-cosine map");
  require_single_channel(foreground, seen.height(), seen.width(), "foreground map");
  const int h = seen.height();
  const int w = seen.width();
  cv::Mat unrefined(h, w, CV_8U);
  for (int y = 0; y < h; ++y) {
    auto* row = unrefined.ptr<std::uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      row[x] = foreground.at(y, x) >= 0.5f && seen.at(y, x) < options.tau ? 1 : 0;
    }
  }
  cv::Mat tmp;
  cv::Mat dilated;
  close_and_dilate(unrefined, options, tmp, dilated);
  Image mask(h, w, 1, 0.0f);
  for (int y = 0; y < h; ++y) {
    const auto* row = dilated.ptr<std::uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      if (row[x] != 0 && foreground.at(y, x) >= 0.5f) mask.at(y, x) = 1.0f;
    }
  }
  return mask;
}

double view_score(const Image& mask, const Image& camera_cosine, const Image& foreground) {
  if (mask.empty()) throw InputError("view score: the mask is empty");
  require_single_channel(mask, mask.height(), mask.width(), "view score mask");
  require_single_channel(camera_cosine, mask.height(), mask.width(), "view score cosine map");
  require_single_channel(foreground, mask.height(), mask.width(), "view score foreground");
  double covered = 0.0;
  double area = 0.0;
  const auto m = mask.data();
  const auto c = camera_cosine.data();
  const auto f = foreground.data();
  for (std::size_t i = 0; i < m.size(); ++i) {
    covered += static_cast<double>(m[i]) * static_cast<double>(c[i]);
    area += static_cast<double>(f[i]);
  }
  return area > 0.0 ? covered / area : 0.0;
}

RefineType refine_type(double score, const RefineThresholds& t) {
  check_thresholds(t);
  if (score >= t.significant) return RefineType::kSignificant;
  if (score > t.minor) return RefineType::kMinor;
  if (score > t.negligible) return RefineType::kNegligible;
  return RefineType::kSkip;
}

}  // namespace e3d
