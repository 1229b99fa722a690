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
#include "views/planner_detail.hpp"

namespace e3d {

namespace {

using planner_detail::check_camera;
using planner_detail::check_depth;
using planner_detail::check_mesh;
using planner_detail::check_options;
using planner_detail::close_and_dilate;
using planner_detail::kMaxPool;
using planner_detail::kMaxResolution;
using planner_detail::make_probes;
using planner_detail::require_layer;
using planner_detail::seen_at;
using planner_detail::ViewProbe;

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
  if (!best || !(scores[*best] > options_.stop_score)) return std::nullopt;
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
