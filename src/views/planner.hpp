#pragma once
// View planning for the refinement loop (DESIGN.md section 4; paper, supplementary A.3
// "Refinement View Selection").
//
// The loop refines the main schedule first (views/presets.hpp main_schedule(), 12 views), then
// greedily the best remaining view of a seeded pool of candidates drawn uniformly on the sphere,
// until every remaining candidate scores at or below the "negligible" threshold (0.02). A view's
// score measures how much of what it sees has not been refined yet, weighted by how frontally it
// sees it:
//
//   seen cosine   s(p) = max_j clamp(n(p) · d_j)   over refined views j that see p, counted only
//                        where it is ≥ 0.3 (else 0)                                  seen_cosine()
//   mask          m = dilate5(close5(fg ∧ s < τ)) ∧ fg,  τ = 0.5                refinement_mask()
//   score         r = Σ (m ⊙ c) / Σ fg,  c the view's own cosine map                  view_score()
//   type          r ≥ 0.5 significant, r > 0.1 minor, r > 0.02 negligible, else skip refine_type()
//
// n(p) is the surface normal seen at pixel p (world frame), d_j the unit direction from the
// surface toward camera j (orthographic: −view_direction(camera_j)).
//
// Typical use by the loop (one planner per run; the planner never refines anything itself):
//
//   ViewPlanner planner(mesh, renderer, options);
//   while (auto view = planner.next_view()) {
//     const Camera camera = planner.camera_for(view->angles, 1024, 1024);
//     GBuffer g = renderer->render(camera);
//     const ViewAssessment a = planner.assess(g);  // mask / score / type at 1024²
//     if (a.type == RefineType::kSkip) continue;
//     ... refine with a.mask ...
//     planner.mark_refined(camera, g.depth);  // depth of the mesh the view was rendered from
//     if (geometry changed) planner.set_mesh(fused, std::make_shared<MeshRenderer>(fused));
//   }

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "core/mesh.hpp"
#include "render/gbuffer.hpp"
#include "views/presets.hpp"

namespace e3d {

// What the loop does with a view, from its score (DESIGN.md section 4). Significant: full texture
// and geometry refinement. Minor: texture kept inside the mask only, plus geometry. Negligible:
// plain SDEdit at strength 0.4 inside the mask, no geometry update. Skip: nothing.
enum class RefineType { kSignificant, kMinor, kNegligible, kSkip };

// "significant", "minor", "negligible", "skip".
const char* to_string(RefineType type);

// A view that has been refined: its camera and the depth map (camera.height × camera.width × 1,
// view-space depth in world units, +inf on the background; GBuffer::depth) of the mesh seen from
// it. The depth map is what the visibility test of seen_cosine() reads.
struct RefinedView {
  Camera camera;
  Image depth;
};

struct SeenCosineOptions {
  // Cosines below this count as "not seen" (0).
  double min_cosine = 0.3;
  // Depth-test tolerance in world units. A point is visible from view j when one of the 2×2
  // depth-map pixel centres around its projection that hit the mesh is nearer than the point by at
  // most tolerance + tan θ · (image-plane distance from the point to that centre), θ the angle
  // between the point's normal and view j's direction: the first-order depth change across the
  // gap between the point and the sample, without which slanted surfaces fail the test at any
  // depth-map resolution. Visibility can spill about one depth-map pixel past an occluder's edge.
  double depth_tolerance = 1e-3;
};

struct MaskOptions {
  double tau = 0.5;     // seen cosine below tau counts as unrefined
  int close_size = 5;   // square structuring element of the morphological close; odd, 1 = none
  int dilate_size = 5;  // square structuring element of the dilation; odd, 1 = none
};

// Thresholds of refine_type(): 0 ≤ negligible ≤ minor ≤ significant ≤ 1.
struct RefineThresholds {
  double significant = 0.5;  // r ≥ significant
  double minor = 0.1;        // r > minor
  double negligible = 0.02;  // r > negligible; also where the greedy phase stops
};

// Seen-cosine map of the view of `gbuffer` (DESIGN.md section 4; paper supp. A.3): H×W×1, per
// foreground pixel max_j clamp(n · d_j) over the views j of `refined` from which the pixel's
// surface point (GBuffer::position) passes the depth test (see SeenCosineOptions), where that
// cosine is ≥ options.min_cosine; 0 elsewhere and on the background. n is GBuffer::normal (view
// space of the side seen) turned into the world frame. No refined views: all 0.
// Throws InputError when the G-buffer's position/normal/foreground layers do not match its camera's
// size, a refined depth map does not match its camera or has NaN, or options are out of range
// (min_cosine outside [0, 1], negative or non-finite tolerance).
Image seen_cosine(const GBuffer& gbuffer, std::span<const RefinedView> refined,
                  const SeenCosineOptions& options = {});

// Refinement mask (DESIGN.md section 4): H×W×1 with values {0, 1}. unrefined = foreground ∧
// (seen_cosine < tau); then a close_size² morphological close (dilate, then erode, by the square),
// then a dilate_size² dilation, then ∧ foreground. The image border neither adds nor removes
// pixels (no padding effect). Background pixels never seed the mask, so a fully refined view's
// silhouette does not leak into it. Note: a dilation by a square is already closed under that
// square, so with close_size ≤ dilate_size (the default 5/5) the close changes nothing except
// next to the image border; it matters only for close_size > dilate_size (a test pins both). Throws
// InputError for maps of different sizes or more than one channel, tau outside (0, 1], or even or
// non-positive kernel sizes (or above 255).
Image refinement_mask(const Image& seen_cosine, const Image& foreground,
                      const MaskOptions& options = {});

// Score r = Σ(mask ⊙ camera_cosine) / Σ(foreground) (DESIGN.md section 4; paper supp. A.3, the
// ratio r_n), over H×W×1 maps; camera_cosine is GBuffer::cosine of the view. A view without
// foreground scores 0. Throws InputError for maps of different sizes or channel counts ≠ 1.
double view_score(const Image& mask, const Image& camera_cosine, const Image& foreground);

// Refine type of a score (DESIGN.md section 4): score ≥ significant → kSignificant, > minor →
// kMinor, > negligible → kNegligible, else (NaN included) kSkip. Throws InputError for thresholds
// that are not 0 ≤ negligible ≤ minor ≤ significant ≤ 1.
RefineType refine_type(double score, const RefineThresholds& thresholds = {});

// `count` candidate views drawn uniformly on the sphere (DESIGN.md section 4): azimuth U[0, 2π),
// elevation asin(U[−1, 1]), returned as yaw = azimuth, pitch = elevation in degrees
// (core/camera.hpp: the camera direction is (−sin yaw cos pitch, sin pitch, −cos yaw cos pitch), so
// the world +Y coordinate of the directions is uniform on [−1, 1] and the azimuth about +Y is
// uniform). From std::mt19937_64 seeded with a mix of `seed` and a constant of this stream;
// uniforms are built from 53 bits by hand (not std::uniform_real_distribution, whose output differs
// between standard libraries), so a seed gives the same pool everywhere. Throws InputError for
// count ≤ 0 or above 1,000,000.
std::vector<ViewAngles> candidate_pool(std::uint64_t seed, int count);

struct PlannerOptions {
  std::uint64_t seed = 0;  // the run's seed: draws the candidate pool
  int pool_size = 100;     // candidates in the pool
  // Views refined before the greedy phase, in order.
  std::vector<ViewAngles> main_views = main_schedule();
  // Candidates are rendered and scored at scoring_resolution² (so that re-scoring the whole pool
  // after every view is cheap); the chosen view is refined at full resolution by the loop. The
  // mask kernels are in pixels, so the dilation band weighs more at low resolutions: on spot,
  // after the 12 main views the best candidate scores 0.036 at 96², 0.026 at 128², 0.013 at 256²
  // and 0.009 at 512², so the greedy phase stops at once from 256² up.
  int scoring_resolution = 256;
  // Depth maps of refined views that the planner renders itself (mark_refined without a depth map,
  // and every refined view after set_mesh) are visibility_resolution².
  int visibility_resolution = 512;
  double fill = 0.9;      // camera fit (fit_camera): object extent / half image
  double distance = 1.5;  // camera distance from the origin
  // Depth-test tolerance as a fraction of the largest extent of the mesh's bounding box (1e-3 of
  // the unit box for normalized meshes); becomes SeenCosineOptions::depth_tolerance.
  double relative_depth_tolerance = 1e-3;
  double min_seen_cosine = 0.3;  // SeenCosineOptions::min_cosine
  MaskOptions mask;
  RefineThresholds thresholds;
  // The greedy phase stops once no remaining candidate scores above this (DESIGN.md section 4:
  // 0.02, the negligible threshold, so that every view it proposes is refined).
  double stop_score = 0.02;
};

// A view proposed by next_view().
struct PlannedView {
  enum class Source { kMainSchedule, kCandidate };
  ViewAngles angles;
  Source source = Source::kMainSchedule;
  int index = 0;       // into options.main_views or candidates()
  double score = 0.0;  // view_score at the scoring resolution, against the views refined so far
  RefineType type = RefineType::kSkip;  // refine_type(score)
};

// Where a planner is in its schedule, for resuming a run: how many main views next_view() has
// proposed and which candidates (indices into candidates()) it has proposed. The refined set is
// not part of it: a resumed run re-marks its refined cameras (mark_refined) on its current mesh.
struct PlannerState {
  int main_views_done = 0;
  std::vector<int> proposed;  // ascending
  friend bool operator==(const PlannerState&, const PlannerState&) = default;
};

// A view's refinement mask and score at some resolution.
struct ViewAssessment {
  Camera camera;
  Image seen_cosine;  // H×W×1, seen_cosine()
  Image mask;         // H×W×1 {0, 1}, refinement_mask()
  double score = 0.0;
  RefineType type = RefineType::kSkip;
};

// The planner of one run: the candidate pool, the views proposed so far and the refined set (a
// list of refined cameras with the depth maps that the visibility test reads). Everything is
// reproducible for a seed: the pool comes from candidate_pool(seed, pool_size), scoring is
// deterministic, and ties between equal scores go to the lowest candidate index.
//
// Not thread-safe for concurrent calls on one planner; scoring itself runs over OpenMP threads.
class ViewPlanner {
 public:
  // `renderer` must have been built from `mesh` (the planner fits cameras to the mesh's vertices
  // and renders with the renderer); it is shared, not copied. Throws InputError for a mesh without
  // vertices or faces, a null renderer, or options out of range (each named in the message).
  ViewPlanner(const Mesh& mesh, std::shared_ptr<const MeshRenderer> renderer,
              PlannerOptions options = {});
  // The same with a renderer built here (MeshRenderer's throws).
  explicit ViewPlanner(const Mesh& mesh, PlannerOptions options = {});

  // The next view to consider: options.main_views in order (each proposed whatever its score; the
  // loop skips those its assessment types kSkip), then the best-scoring candidate not proposed yet,
  // scored at the scoring resolution against the views refined so far. A proposed candidate leaves
  // the pool whether or not the loop refines it. Returns nullopt once the main views are done and
  // no remaining candidate scores above options.stop_score nor is typed other than kSkip (or none
  // remains).
  std::optional<PlannedView> next_view();

  // The camera at `view` fitted to the current mesh at width × height (fit_camera with options.fill
  // and options.distance). Throws InputError for a non-positive size.
  [[nodiscard]] Camera camera_for(const ViewAngles& view, int width, int height) const;

  // Seen cosine, mask, score and type of `view` at width × height against the refined set, rendered
  // with the current renderer. Throws InputError for a non-positive size.
  [[nodiscard]] ViewAssessment assess(const ViewAngles& view, int width, int height) const;
  // The same for a G-buffer the caller rendered from the current mesh (any camera and size).
  // Throws InputError for a G-buffer whose layers do not match its camera.
  [[nodiscard]] ViewAssessment assess(const GBuffer& gbuffer) const;

  // Scores of every candidate at the scoring resolution against the refined set, in candidates()
  // order; NaN for candidates already proposed.
  [[nodiscard]] std::vector<double> candidate_scores() const;

  // Records that the view of `camera` was refined. With a depth map (camera.height × camera.width
  // × 1, GBuffer::depth of the mesh it was rendered from) that map is used until the next
  // set_mesh(); without one the planner renders the current mesh from the camera's yaw, pitch and
  // distance at visibility_resolution². Throws InputError for a camera with a non-positive or
  // non-finite size, zoom or distance, or a depth map of the wrong shape or with NaN.
  void mark_refined(const Camera& camera);
  void mark_refined(const Camera& camera, Image depth);

  // The mesh changed (after a fusion): cameras are fitted to `mesh` and rendered with `renderer`
  // from now on, and the depth maps of all refined views are re-rendered from it at
  // visibility_resolution², so that seen cosines are recomputed against the new surface. Same
  // throws as the constructor (and the renderer's); on a throw the planner keeps the old mesh.
  void set_mesh(const Mesh& mesh, std::shared_ptr<const MeshRenderer> renderer);

  // The schedule position, and its restoration in a planner made with the same options (seed, pool
  // size, main views): next_view() then continues as the saved planner would have, given the same
  // refined set and mesh. restore() throws InputError for a state that does not fit the pool or
  // the main schedule.
  [[nodiscard]] PlannerState state() const;
  void restore(const PlannerState& state);

  [[nodiscard]] const std::vector<ViewAngles>& candidates() const { return candidates_; }
  // The refined set as the visibility test sees it: cameras with their depth maps (for views whose
  // depth the planner rendered, the visibility camera, not the one passed to mark_refined).
  [[nodiscard]] const std::vector<RefinedView>& refined() const { return refined_; }
  // The cameras as passed to mark_refined, in order.
  [[nodiscard]] const std::vector<Camera>& refined_cameras() const { return refined_cameras_; }
  [[nodiscard]] const PlannerOptions& options() const { return options_; }

 private:
  void set_geometry(const Mesh& mesh, std::shared_ptr<const MeshRenderer> renderer);
  [[nodiscard]] RefinedView render_depth(const Camera& camera, GBuffer& scratch) const;
  struct ScoringScratch;  // per-thread buffers of score_at, defined in the .cpp
  [[nodiscard]] double score_at(const Camera& camera, ScoringScratch& scratch) const;
  [[nodiscard]] SeenCosineOptions seen_options() const;

  PlannerOptions options_;
  Mesh fit_mesh_;  // positions only: what fit_camera reads
  double depth_tolerance_ = 1e-3;
  std::shared_ptr<const MeshRenderer> renderer_;
  std::vector<ViewAngles> candidates_;
  std::vector<Camera> scoring_cameras_;  // candidates at the scoring resolution, fitted
  std::vector<bool> proposed_;
  std::size_t next_main_ = 0;
  std::vector<RefinedView> refined_;
  std::vector<Camera> refined_cameras_;
};

}  // namespace e3d
