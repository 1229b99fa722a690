#pragma once
// Projection mapping (DESIGN.md section 7; paper section 4.2, last paragraph): the colour of the
// mesh while the loop runs, without UVs. Every view keeps an image — at the start the render of the
// input, replaced by the refined image when the view is refined — with its camera and the depth map
// of the mesh it was made from. The colour of a surface point p with unit normal n is
//     c(p, n) = Σ_j w_j c_j(p) / Σ_j w_j,
//     w_j = smoothstep(cos_low, cos_high, n · d_j) × (1 if view j is refined else unrefined_weight)
// with d_j the unit direction from the surface toward camera j (−view_direction), c_j(p) the
// bilinear sample of view j's image at p's pixel; w_j = 0 when p is outside view j's image, lands
// on its background (sampled alpha < 1), or is occluded in view j: its view depth exceeds the
// depth map there by more than the tolerance (see ProjectionOptions). No contributing view: the
// colour is transparent (alpha 0).

#include <Eigen/Core>
#include <span>
#include <vector>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "render/surface_color.hpp"

namespace e3d {

struct ProjectionView {
  Camera camera;
  Image image;  // camera.height × camera.width × 4, straight-alpha RGBA in [0, 1]
  Image depth;  // camera.height × camera.width × 1, view depth in world units, +inf background
  bool refined = false;
};

struct ProjectionOptions {
  double cos_low = 0.3;            // smoothstep edges of the view weight (DESIGN.md section 7)
  double cos_high = 1.0;
  double unrefined_weight = 1e-8;  // weight factor of views that are not refined yet
  // Occlusion: a point is visible in view j when its view depth ≤ depth map + tolerance, with
  // tolerance = depth_tolerance_pixels × pixel_size(camera_j) (the depth map is sampled at the
  // nearest pixel and its 4-neighbours, taking the largest finite one, so that silhouettes and
  // steep slopes are not self-occluded).
  double depth_tolerance_pixels = 2.0;
  int threads = 0;  // OpenMP threads for colors() over many points (0: all)
};

class ProjectionTexture final : public SurfaceColorSource {
 public:
  explicit ProjectionTexture(ProjectionOptions options = {});

  // Adds a view and returns its index. Throws InputError when the image or depth does not have
  // the camera's size and the expected channel count (4 and 1), or the camera is invalid.
  int add_view(ProjectionView view);
  // Replaces view `index`'s image (same size and 4 channels) and refined flag; keeps its depth.
  void set_image(int index, Image image, bool refined);
  // Replaces view `index`'s depth map (same size, 1 channel), e.g. after the mesh changed.
  void set_depth(int index, Image depth);

  [[nodiscard]] const std::vector<ProjectionView>& views() const { return views_; }
  [[nodiscard]] const ProjectionOptions& options() const { return options_; }

  // One point (world position, world unit normal).
  [[nodiscard]] Eigen::Vector4f color_at(const Eigen::Vector3f& point,
                                         const Eigen::Vector3f& normal) const;
  // Many points, parallel over OpenMP threads (SurfaceColorSource).
  void colors(std::span<const Eigen::Vector3f> points, std::span<const Eigen::Vector3f> normals,
              std::span<Eigen::Vector4f> out) const override;

 private:
  ProjectionOptions options_;
  std::vector<ProjectionView> views_;
};

// smoothstep(e0, e1, x) = t²(3 − 2t), t = clamp((x − e0)/(e1 − e0), 0, 1) — the view weight's ramp.
double smoothstep(double edge0, double edge1, double x);

}  // namespace e3d
