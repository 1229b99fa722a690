#include "views/planner.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <utility>

#include "core/error.hpp"

namespace e3d {

namespace {

constexpr int kMaxResolution = 16384;
constexpr int kMaxKernel = 255;
constexpr int kMaxPool = 1'000'000;
// The depth-test slack grows as tan θ; below this cosine (85°) it stops growing.
constexpr double kMinSlackCosine = 0.087;

std::string num(double v) {
  std::string s = std::to_string(v);
  // to_string prints six decimals; trim the zeros so messages read "0.5", not "0.500000".
  while (s.size() > 1 && s.back() == '0') s.pop_back();
  if (!s.empty() && s.back() == '.') s.pop_back();
  return s;
}

void require_single_channel(const Image& image, int height, int width, const char* what) {
  if (image.height() != height || image.width() != width || image.channels() != 1) {
    throw InputError(std::string(what) + " is " + std::to_string(image.height()) + "x" +
                     std::to_string(image.width()) + "x" + std::to_string(image.channels()) +
                     ", expected " + std::to_string(height) + "x" + std::to_string(width) + "x1");
  }
}

void require_layer(const Image& image, const Camera& camera, int channels, const char* what) {
  if (image.height() != camera.height || image.width() != camera.width ||
      image.channels() != channels) {
    throw InputError(std::string("G-buffer ") + what + " layer is " +
                     std::to_string(image.height()) + "x" + std::to_string(image.width()) + "x" +
                     std::to_string(image.channels()) + ", expected " +
                     std::to_string(camera.height) + "x" + std::to_string(camera.width) + "x" +
                     std::to_string(channels) + " (its camera's size)");
  }
}

void check_camera(const Camera& camera, const char* what) {
  if (camera.width <= 0 || camera.height <= 0 || camera.width > kMaxResolution ||
      camera.height > kMaxResolution) {
    throw InputError(std::string(what) + ": camera size " + std::to_string(camera.width) + "x" +
                     std::to_string(camera.height) + " must be within 1.." +
                     std::to_string(kMaxResolution));
  }
  if (!(camera.half_extent > 0.0) || !std::isfinite(camera.half_extent) ||
      !(camera.distance > 0.0) || !std::isfinite(camera.distance) ||
      !std::isfinite(camera.yaw_deg) || !std::isfinite(camera.pitch_deg)) {
    throw InputError(std::string(what) +
                     ": camera angles must be finite and its zoom and distance positive");
  }
}

void check_depth(const Image& depth, const Camera& camera, const char* what) {
  require_single_channel(depth, camera.height, camera.width, what);
  for (float d : depth.data()) {
    if (std::isnan(d)) throw InputError(std::string(what) + " has NaN depths");
  }
}

// Everything the visibility test needs of one refined view, unpacked once per scored view.
struct ViewProbe {
  Eigen::Matrix3d rotation;  // world → view j
  Eigen::Vector3d center;    // camera j position
  Eigen::Vector3d toward;    // direction toward camera j, in the frame of the view being scored
  double pixel = 1.0;        // world units per pixel of view j
  double inv_pixel = 1.0;
  const Image* depth = nullptr;
};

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

void check_kernel(int size, const char* what) {
  if (size < 1 || size > kMaxKernel || size % 2 == 0) {
    throw InputError(std::string("refinement mask ") + what + " size " + std::to_string(size) +
                     " must be odd and within 1.." + std::to_string(kMaxKernel));
  }
}

void check_thresholds(const RefineThresholds& t) {
  const bool finite =
      std::isfinite(t.negligible) && std::isfinite(t.minor) && std::isfinite(t.significant);
  if (!finite || t.negligible < 0.0 || t.negligible > t.minor || t.minor > t.significant ||
      t.significant > 1.0) {
    const std::string got = "negligible " + num(t.negligible) + ", minor " + num(t.minor) +
                            ", significant " + num(t.significant);
    const std::string rule = "0 <= negligible <= minor <= significant <= 1";
    throw InputError("refine thresholds must satisfy " + rule + " (got " + got + ")");
  }
}

void check_mask_options(const MaskOptions& o) {
  if (!(o.tau > 0.0 && o.tau <= 1.0)) {
    throw InputError("refinement mask tau " + num(o.tau) + " must be in (0, 1]");
  }
  check_kernel(o.close_size, "close");
  check_kernel(o.dilate_size, "dilation");
}

void check_seen_options(const SeenCosineOptions& o) {
  if (!(o.min_cosine >= 0.0 && o.min_cosine <= 1.0)) {
    throw InputError("seen-cosine minimum " + num(o.min_cosine) + " must be in [0, 1]");
  }
  if (!(o.depth_tolerance >= 0.0) || !std::isfinite(o.depth_tolerance)) {
    throw InputError("depth-test tolerance " + num(o.depth_tolerance) +
                     " must be finite and non-negative");
  }
}

void check_resolution(int r, const char* what) {
  if (r < 1 || r > kMaxResolution) {
    throw InputError(std::string("planner ") + what + " " + std::to_string(r) +
                     " must be within 1.." + std::to_string(kMaxResolution));
  }
}

void check_options(const PlannerOptions& o) {
  if (o.pool_size < 1 || o.pool_size > kMaxPool) {
    throw InputError("planner pool size " + std::to_string(o.pool_size) + " must be within 1.." +
                     std::to_string(kMaxPool));
  }
  check_resolution(o.scoring_resolution, "scoring resolution");
  check_resolution(o.visibility_resolution, "visibility resolution");
  if (!(o.fill > 0.0 && o.fill <= 1.0)) {
    throw InputError("planner camera fill " + num(o.fill) + " must be in (0, 1]");
  }
  if (!(o.distance > 0.0) || !std::isfinite(o.distance)) {
    throw InputError("planner camera distance " + num(o.distance) + " must be positive");
  }
  if (!(o.relative_depth_tolerance >= 0.0) || !std::isfinite(o.relative_depth_tolerance)) {
    throw InputError("planner relative depth tolerance " + num(o.relative_depth_tolerance) +
                     " must be finite and non-negative");
  }
  check_seen_options({o.min_seen_cosine, 0.0});
  check_mask_options(o.mask);
  check_thresholds(o.thresholds);
  for (const ViewAngles& v : o.main_views) {
    if (!std::isfinite(v.yaw_deg) || !std::isfinite(v.pitch_deg) || std::abs(v.pitch_deg) > 90.0) {
      throw InputError("planner main view (" + num(v.yaw_deg) + ", " + num(v.pitch_deg) +
                       ") must have finite angles and |pitch| <= 90");
    }
  }
}

void check_mesh(const Mesh& mesh, const std::shared_ptr<const MeshRenderer>& renderer) {
  if (mesh.positions.empty() || mesh.faces.empty()) {
    throw InputError("view planner needs a mesh with vertices and faces (got " +
                     std::to_string(mesh.positions.size()) + " vertices, " +
                     std::to_string(mesh.faces.size()) + " faces)");
  }
  if (!renderer) throw InputError("view planner needs a renderer (got a null MeshRenderer)");
}

// splitmix64 finalizer: spreads nearby seeds (0, 1, 2, ...) over unrelated generator states.
std::uint64_t mix(std::uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// U[0, 1) from the top 53 bits of a 64-bit draw (portable, unlike uniform_real_distribution).
double uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

}  // namespace

const char* to_string(RefineType type) {
  switch (type) {
    case RefineType::kSignificant:
      return "significant";
    case RefineType::kMinor:
      return "minor";
    case RefineType::kNegligible:
      return "negligible";
    case RefineType::kSkip:
      return "skip";
  }
  return "unknown";
}

namespace {

void check_gbuffer(const GBuffer& gbuffer) {
  const Camera& camera = gbuffer.camera;
  check_camera(camera, "G-buffer");
  require_layer(gbuffer.position, camera, 3, "position");
  require_layer(gbuffer.normal, camera, 3, "normal");
  require_layer(gbuffer.foreground, camera, 1, "foreground");
}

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

std::vector<ViewAngles> candidate_pool(std::uint64_t seed, int count) {
  if (count < 1 || count > kMaxPool) {
    throw InputError("candidate pool size " + std::to_string(count) + " must be within 1.." +
                     std::to_string(kMaxPool));
  }
  // A constant of this stream, so that the pool and other draws from the run's seed differ.
  constexpr std::uint64_t kPoolStream = 0x706F6F6C76696577ull;  // "poolview"
  std::mt19937_64 rng(mix(seed ^ kPoolStream));
  std::vector<ViewAngles> views;
  views.reserve(static_cast<std::size_t>(count));
  for (int i = 0; i < count; ++i) {
    const double azimuth = 2.0 * std::numbers::pi * uniform01(rng);
    const double elevation = std::asin(2.0 * uniform01(rng) - 1.0);
    views.push_back({azimuth * 180.0 / std::numbers::pi, elevation * 180.0 / std::numbers::pi});
  }
  return views;
}

ViewPlanner::ViewPlanner(const Mesh& mesh, std::shared_ptr<const MeshRenderer> renderer,
                         PlannerOptions options)
    : options_(std::move(options)) {
  check_options(options_);
  candidates_ = candidate_pool(options_.seed, options_.pool_size);
  proposed_.assign(candidates_.size(), false);
  set_geometry(mesh, std::move(renderer));
}

ViewPlanner::ViewPlanner(const Mesh& mesh, PlannerOptions options)
    : ViewPlanner(mesh, mesh.faces.empty() ? nullptr : std::make_shared<const MeshRenderer>(mesh),
                  std::move(options)) {}

void ViewPlanner::set_geometry(const Mesh& mesh, std::shared_ptr<const MeshRenderer> renderer) {
  check_mesh(mesh, renderer);
  Mesh fit;
  fit.positions = mesh.positions;
  const Bounds box = bounding_box(fit);
  const double extent = box.extent().maxCoeff();
  if (!(extent > 0.0) || !std::isfinite(extent)) {
    throw InputError("view planner needs a mesh of finite, non-zero size");
  }
  std::vector<Camera> cameras;
  cameras.reserve(candidates_.size());
  const int r = options_.scoring_resolution;
  for (const ViewAngles& v : candidates_) {
    cameras.push_back(
        fit_camera(fit, v.yaw_deg, v.pitch_deg, r, r, options_.fill, options_.distance));
  }
  fit_mesh_ = std::move(fit);
  depth_tolerance_ = options_.relative_depth_tolerance * extent;
  renderer_ = std::move(renderer);
  scoring_cameras_ = std::move(cameras);
}

void ViewPlanner::set_mesh(const Mesh& mesh, std::shared_ptr<const MeshRenderer> renderer) {
  // All or nothing: a failed render leaves the planner on the old mesh.
  Mesh old_fit = fit_mesh_;
  auto old_renderer = renderer_;
  auto old_cameras = scoring_cameras_;
  const double old_tolerance = depth_tolerance_;
  try {
    set_geometry(mesh, std::move(renderer));
    std::vector<RefinedView> rendered;
    rendered.reserve(refined_cameras_.size());
    GBuffer scratch;
    for (const Camera& c : refined_cameras_) rendered.push_back(render_depth(c, scratch));
    refined_ = std::move(rendered);
  } catch (...) {
    fit_mesh_ = std::move(old_fit);
    renderer_ = std::move(old_renderer);
    scoring_cameras_ = std::move(old_cameras);
    depth_tolerance_ = old_tolerance;
    throw;
  }
}

PlannerState ViewPlanner::state() const {
  PlannerState st;
  st.main_views_done = static_cast<int>(next_main_);
  for (std::size_t i = 0; i < proposed_.size(); ++i) {
    if (proposed_[i]) st.proposed.push_back(static_cast<int>(i));
  }
  return st;
}

void ViewPlanner::restore(const PlannerState& state) {
  const auto main_count = static_cast<int>(options_.main_views.size());
  if (state.main_views_done < 0 || state.main_views_done > main_count) {
    throw InputError("planner state: " + std::to_string(state.main_views_done) +
                     " main views done, but the schedule has " + std::to_string(main_count));
  }
  std::vector<bool> proposed(candidates_.size(), false);
  for (int i : state.proposed) {
    if (i < 0 || i >= static_cast<int>(candidates_.size())) {
      throw InputError("planner state: candidate " + std::to_string(i) + " is not in the pool of " +
                       std::to_string(candidates_.size()) +
                       " (was the pool size or seed changed?)");
    }
    proposed[static_cast<std::size_t>(i)] = true;
  }
  next_main_ = static_cast<std::size_t>(state.main_views_done);
  proposed_ = std::move(proposed);
}

Camera ViewPlanner::camera_for(const ViewAngles& view, int width, int height) const {
  if (width < 1 || height < 1 || width > kMaxResolution || height > kMaxResolution) {
    throw InputError("planner view size " + std::to_string(width) + "x" + std::to_string(height) +
                     " must be within 1.." + std::to_string(kMaxResolution));
  }
  return fit_camera(fit_mesh_, view.yaw_deg, view.pitch_deg, width, height, options_.fill,
                    options_.distance);
}

SeenCosineOptions ViewPlanner::seen_options() const {
  return {options_.min_seen_cosine, depth_tolerance_};
}

RefinedView ViewPlanner::render_depth(const Camera& camera, GBuffer& scratch) const {
  const int r = options_.visibility_resolution;
  const Camera vis =
      fit_camera(fit_mesh_, camera.yaw_deg, camera.pitch_deg, r, r, options_.fill, camera.distance);
  renderer_->render(vis, scratch);
  return {vis, scratch.depth};
}

void ViewPlanner::mark_refined(const Camera& camera) {
  check_camera(camera, "mark_refined");
  GBuffer scratch;
  RefinedView view = render_depth(camera, scratch);
  refined_.push_back(std::move(view));
  refined_cameras_.push_back(camera);
}

void ViewPlanner::mark_refined(const Camera& camera, Image depth) {
  check_camera(camera, "mark_refined");
  check_depth(depth, camera, "mark_refined depth map");
  refined_.push_back({camera, std::move(depth)});
  refined_cameras_.push_back(camera);
}

ViewAssessment ViewPlanner::assess(const GBuffer& gbuffer) const {
  require_layer(gbuffer.cosine, gbuffer.camera, 1, "cosine");
  ViewAssessment a;
  a.camera = gbuffer.camera;
  a.seen_cosine = seen_cosine(gbuffer, refined_, seen_options());
  a.mask = refinement_mask(a.seen_cosine, gbuffer.foreground, options_.mask);
  a.score = view_score(a.mask, gbuffer.cosine, gbuffer.foreground);
  a.type = refine_type(a.score, options_.thresholds);
  return a;
}

ViewAssessment ViewPlanner::assess(const ViewAngles& view, int width, int height) const {
  const Camera camera = camera_for(view, width, height);
  GBuffer g;
  renderer_->render(camera, g);
  return assess(g);
}

struct ViewPlanner::ScoringScratch {
  GBuffer gbuffer;
  cv::Mat unrefined;
  cv::Mat closed;
  cv::Mat mask;
};

// The scoring pass of one view: the same maps as seen_cosine → refinement_mask → view_score
// (a test checks that the numbers agree exactly), without materializing the seen-cosine map, with
// the per-pixel max stopped at tau, and into buffers reused from view to view.
double ViewPlanner::score_at(const Camera& camera, ScoringScratch& scratch) const {
  GBuffer& g = scratch.gbuffer;
  renderer_->render(camera, g);
  const std::vector<ViewProbe> probes = make_probes(camera, refined_);
  const SeenCosineOptions seen = seen_options();
  const double tau = options_.mask.tau;
  const int h = camera.height;
  const int w = camera.width;
  scratch.unrefined.create(h, w, CV_8U);
  for (int y = 0; y < h; ++y) {
    auto* row = scratch.unrefined.ptr<std::uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      row[x] = g.foreground.at(y, x) >= 0.5f && seen_at(g, y, x, probes, seen, tau) < tau ? 1 : 0;
    }
  }
  close_and_dilate(scratch.unrefined, options_.mask, scratch.closed, scratch.mask);
  double covered = 0.0;
  double area = 0.0;
  for (int y = 0; y < h; ++y) {
    const auto* row = scratch.mask.ptr<std::uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      const double f = g.foreground.at(y, x);
      area += f;
      if (row[x] != 0 && f >= 0.5) covered += static_cast<double>(g.cosine.at(y, x));
    }
  }
  return area > 0.0 ? covered / area : 0.0;
}

std::vector<double> ViewPlanner::candidate_scores() const {
  const auto n = static_cast<std::ptrdiff_t>(candidates_.size());
  std::vector<double> scores(candidates_.size(), std::numeric_limits<double>::quiet_NaN());
  std::exception_ptr error;
  // One candidate per thread at a time, each thread reusing its G-buffer: at the scoring
  // resolution a render is too small to keep both cores busy on its own (the renderer's inner
  // parallel loop runs serially here), and reusing the layers skips their allocation.
#pragma omp parallel
  {
    ScoringScratch scratch;
#pragma omp for schedule(dynamic)
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      const auto k = static_cast<std::size_t>(i);
      if (proposed_[k]) continue;
      try {
        scores[k] = score_at(scoring_cameras_[k], scratch);
      } catch (...) {
#pragma omp critical(e3d_planner_error)
        if (!error) error = std::current_exception();
      }
    }
  }
  if (error) std::rethrow_exception(error);
  return scores;
}

std::optional<PlannedView> ViewPlanner::next_view() {
  if (next_main_ < options_.main_views.size()) {
    PlannedView v;
    v.angles = options_.main_views[next_main_];
    v.source = PlannedView::Source::kMainSchedule;
    v.index = static_cast<int>(next_main_);
    const int r = options_.scoring_resolution;
    ScoringScratch scratch;
    v.score = score_at(camera_for(v.angles, r, r), scratch);
    v.type = refine_type(v.score, options_.thresholds);
    ++next_main_;
    return v;
  }
  const std::vector<double> scores = candidate_scores();
  std::optional<std::size_t> best;
  for (std::size_t i = 0; i < scores.size(); ++i) {
    if (std::isnan(scores[i])) continue;
    if (!best || scores[i] > scores[*best]) best = i;  // strict: ties keep the lowest index
  }
  if (!best) return std::nullopt;
  const RefineType type = refine_type(scores[*best], options_.thresholds);
  if (type == RefineType::kSkip) return std::nullopt;
  proposed_[*best] = true;
  PlannedView v;
  v.angles = candidates_[*best];
  v.source = PlannedView::Source::kCandidate;
  v.index = static_cast<int>(*best);
  v.score = scores[*best];
  v.type = type;
  return v;
}

}  // namespace e3d
