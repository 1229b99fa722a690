#pragma once
// Internal to the view planner (views/planner.hpp), shared by its three parts: planner_checks.cpp
// (validation of options, cameras and images, with messages a user can act on),
// planner_maps.cpp (seen cosine, refinement mask, view score: the per-view maps and numbers) and
// planner.cpp (ViewPlanner and the candidate pool).

#include <Eigen/Core>
#include <memory>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "core/mesh.hpp"
#include "render/gbuffer.hpp"
#include "views/planner.hpp"

namespace e3d::planner_detail {

// Largest camera side in pixels.
constexpr int kMaxResolution = 16384;
// Largest candidate pool.
constexpr int kMaxPool = 1'000'000;

// Input checks (planner_checks.cpp); each throws InputError naming `what`.
void require_single_channel(const Image& image, int height, int width, const char* what);
void require_layer(const Image& image, const Camera& camera, int channels, const char* what);
void check_camera(const Camera& camera, const char* what);
void check_depth(const Image& depth, const Camera& camera, const char* what);
void check_thresholds(const RefineThresholds& t);
void check_mask_options(const MaskOptions& o);
void check_seen_options(const SeenCosineOptions& o);
void check_options(const PlannerOptions& o);
void check_mesh(const Mesh& mesh, const std::shared_ptr<const MeshRenderer>& renderer);
void check_gbuffer(const GBuffer& gbuffer);

// Everything the visibility test needs of one refined view, unpacked once per scored view.
struct ViewProbe {
  Eigen::Matrix3d rotation;  // world → view j
  Eigen::Vector3d center;    // camera j position
  Eigen::Vector3d toward;    // direction toward camera j, in the frame of the view being scored
  double pixel = 1.0;        // world units per pixel of view j
  double inv_pixel = 1.0;
  const Image* depth = nullptr;
};

// Probes of the refined views for scoring the view of `camera`. Depth maps are validated by the
// public entry points, once, not on every scoring pass.
std::vector<ViewProbe> make_probes(const Camera& camera, std::span<const RefinedView> refined);

// Seen cosine of foreground pixel (y, x) of `g` (the max of seen_cosine()), except that it stops
// as soon as the max reaches `enough`: scoring only asks whether it reaches tau.
double seen_at(const GBuffer& g, int y, int x, const std::vector<ViewProbe>& probes,
               const SeenCosineOptions& options, double enough);

// close, then dilate, `unrefined` (CV_8U, 0/1) into `out`; `tmp` is scratch. OpenCV's default
// border value for morphology is neutral (max for erosion, min for dilation), so the image edge
// neither erodes the mask nor grows it.
void close_and_dilate(const cv::Mat& unrefined, const MaskOptions& options, cv::Mat& tmp,
                      cv::Mat& out);

}  // namespace e3d::planner_detail
