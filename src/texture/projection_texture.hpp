#pragma once
// Projection mapping (DESIGN.md section 7; paper section 4.2, last paragraph): the colour of the
// mesh while the loop runs, without UVs. Every view keeps an image — at the start the render of the
// input, replaced by the refined image when the view is refined — with its camera and the depth map
// of the mesh it was made from. The colour of a surface point p with unit normal n is
//     c(p, n) = Σ_j w_j c_j(p) / Σ_j w_j,
//     w_j = smoothstep(cos_low, cos_high, n · d_j) × (1 if view j is refined else unrefined_weight)
// with d_j the unit direction from the surface toward camera j (−view_direction(camera_j)) and
// c_j(p) view j's colour at p's pixel (below). w_j = 0 when n · d_j ≤ cos_low, when p projects
// outside view j's image, and when no pixel around p in view j shows p's surface (occluded, or
// on the background). No contributing view: (0, 0, 0, 0), transparent.
//
// Sampling a view: the silhouette and occlusion rule. p projects to continuous pixel coordinates
// (px, py) at view depth z. The four pixels of the bilinear footprint (centres around (px, py))
// are its taps; a tap k counts when
//   - it lies inside the image,
//   - the image has colour there (alpha_k > 0; refined images are cut out with the foreground),
//   - the depth map there is finite and agrees with p:  |depth_k − ẑ_k| ≤ tol, where ẑ_k is the
//     depth of p's tangent plane (from n) at the tap's centre and tol = depth_tolerance_pixels ×
//     pixel_size(camera_j). A tap whose depth map is nearer than that sees an occluder; one that
//     is farther (or +inf) sees what lies behind p's silhouette.
// c_j(p) is the alpha-premultiplied bilinear blend of the counting taps, renormalized:
//     c_j = Σ_k b_k α_k rgb_k / Σ_k b_k α_k      (b_k the bilinear weights, k over counting taps)
// and the view contributes when the counting taps have Σ_k b_k α_k > 0. So a point near a
// silhouette takes the colour of the neighbouring object pixels instead of blending in the white
// background (plain bilinear alpha < 1 there), and a supersampled silhouette pixel (alpha
// 0.25–0.75, straight colour of the covered samples) still counts with its own colour: edge texels
// are neither black nor washed out. A point whose own surface is hidden in view j at all four taps
// (the depth map is nearer everywhere) gets nothing from view j.
//
// Inside the surface the blend is sharper: when all 16 pixels of the 4×4 footprint around
// (px, py) lie inside the image, have alpha 1 and pass the depth rule above, c_j(p) is their
// Catmull-Rom (cubic convolution, Keys 1981, a = −½) interpolation instead, clamped to [0, 1].
// Both reproduce images linear in the pixel index exactly (and a uniform region exactly); the
// cubic keeps more of the high frequencies. Why it matters: a view image re-rendered through
// this texture at its own camera with 2×2 supersampling went through bilinear's
// [1/8, 3/4, 1/8] kernel per axis (power ×0.25 at Nyquist, ×0.56 at ¼ cycle per pixel; the
// cubic's: ×0.47 and ×0.79). Measured on spot (refine loop at 256 px, the original's renders in
// place of the sampler output): RAPSD high-band gap of the final GLB's renders to the original's
// 0.54 / 1.21 / 1.00 → 0.36 / 0.87 / 0.83 for the views at yaw 0 / 90 / 180; the 12-view round
// trip of the tests 32.39 → 33.10 dB.
//
// Residual blend (ResidualProjection below; the loop's "keeps what it is given"). Over a mesh
// with its own colour (a textured mesh that keeps its UVs), a refined view with a base image
// changes that colour instead of replacing it:
//     Δ(p, n) = Σ_j w_j Δ_j(p) / Σ_j w_j,   Δ_j = view j's (image − base) sampled at p,
// over the refined views with a base, the same weights and the same tap rule, with the delta
// image in place of the image: the change of straight colour per pixel, where the base covers
// at least a quarter of the pixel and the image has colour. The image (the models' output) shows
// the surface composited over white, the base its straight colour c_b with coverage α_b, so
// Δ_pixel = (image − (α_b c_b + 1 − α_b)) / α_b, image − base where α_b = 1; its alpha is α_b
// (partly covered taps weigh less), a channel's change below options.residual_floor in magnitude
// is 0, and the cubic is not clamped (Δ has either sign). The surface then shows
// own(p) + Δ(p). A view whose image equals its base (a model that says "no change") gives
// Δ_j = 0 exactly, and a surface all of whose views say so keeps its own colour bit for bit.
// Every Δ_j is measured against the own colour (not against the render the view was refined
// from, which holds earlier views' changes), so views that agree on a change do not dilute it.
//
// Alpha. View images are taken to show opaque surfaces: their alpha is coverage (1 on the object,
// 0 on the background, fractional at supersampled silhouettes), used for validity and
// premultiplication only. The output alpha is 1 where some view contributes, else 0.
//
// Thread safety: all const members may be called concurrently; add_view / set_image / set_depth
// may not run concurrently with anything else.

#include <Eigen/Core>
#include <span>
#include <vector>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "render/surface_color.hpp"

namespace e3d {

struct ProjectionView {
  Camera camera;
  Image image;  // camera.height × camera.width × 4, straight-alpha RGBA in [0, 1], finite
  Image depth;  // camera.height × camera.width × 1, view depth in world units, +inf background
  bool refined = false;
};

struct ProjectionOptions {
  double cos_low = 0.3;  // smoothstep edges of the view weight (DESIGN.md section 7)
  double cos_high = 1.0;
  double unrefined_weight = 1e-8;  // weight factor of views that are not refined yet
  // Depth agreement of a tap with the point's tangent plane, in pixels of the view (see the rule
  // above). 2 px absorbs float rounding, the facets of the mesh the depth map was rendered from
  // and a normal that differs from that mesh's; occluders nearer than this are not detected.
  double depth_tolerance_pixels = 2.0;
  int threads = 0;  // OpenMP threads for colors() over many points (0: all)
  // How the refinement loop shows and bakes the refined views over a mesh that keeps its texture
  // (UVs, no vertex colours): true, the residual blend (ResidualProjection: own colour + Δ, so a
  // view that says "no change" changes nothing); false, their colours replace the texture where
  // they see it (RefinedProjection). Not used by this class itself.
  bool residual = true;
  // The residual blend's floor: a pixel's change (image − base) below this on a channel counts as
  // none (0). Half a step of an 8-bit texture, the least change the exported texture can hold:
  // a model that returns its input up to float rounding (the identity backend through the
  // sampler's steps and the codec) changes nothing, bit for bit.
  double residual_floor = 0.5 / 255.0;
};

class ProjectionTexture final : public SurfaceColorSource {
 public:
  // Throws InputError for options out of range: non-finite values, cos_low > cos_high, a negative
  // unrefined_weight, depth_tolerance_pixels or threads.
  explicit ProjectionTexture(ProjectionOptions options = {});

  // Adds a view and returns its index. Throws InputError when the camera is invalid (size or
  // zoom not positive, a non-finite parameter), the image or depth does not have the camera's
  // size and the expected channel count (4 and 1), the image has a non-finite value, or the depth
  // has a NaN or −inf.
  // `base` (optional, empty: none) is the render of the mesh's own colour at this camera that
  // `view.image` was refined from, the null of the residual blend (ResidualProjection); only the
  // change it implies is kept (image − base, one image), and it is refused as add_view refuses
  // an image.
  int add_view(ProjectionView view, const Image& base = {});
  // Replaces view `index`'s image (same size and 4 channels), refined flag and base (empty:
  // none); keeps its depth. Throws InputError for an index out of range or an image or base
  // add_view would refuse.
  void set_image(int index, Image image, bool refined, const Image& base = {});
  // Replaces view `index`'s base (empty: none, the view then adds no change). Throws InputError
  // as set_image.
  void set_base(int index, const Image& base);
  // Whether view `index` has a base (so a change for the residual blend).
  [[nodiscard]] bool has_base(int index) const;
  // Replaces view `index`'s depth map (same size, 1 channel), e.g. after the mesh changed.
  // Throws InputError for an index out of range or a depth map add_view would refuse.
  void set_depth(int index, Image depth);

  [[nodiscard]] const std::vector<ProjectionView>& views() const { return views_; }
  [[nodiscard]] const ProjectionOptions& options() const { return options_; }

  // One point (world position, world normal; the normal is normalized here, and a zero or
  // non-finite point or normal gives transparent).
  [[nodiscard]] Eigen::Vector4f color_at(const Eigen::Vector3f& point,
                                         const Eigen::Vector3f& normal) const;
  // Many points (SurfaceColorSource), parallel over OpenMP threads unless called from inside a
  // parallel region (the renderer calls it per tile from its own threads) or for few points.
  // Throws InputError when the spans differ in length.
  void colors(std::span<const Eigen::Vector3f> points, std::span<const Eigen::Vector3f> normals,
              std::span<Eigen::Vector4f> out) const override;
  // Which views colours() blends: all of them, the refined ones (RefinedProjection), or the
  // residual Δ of the refined ones with a base (ResidualProjection; RGB a change, alpha 1 where
  // some view contributes).
  enum class Blend { kAll, kRefined, kResidual };
  void colors(std::span<const Eigen::Vector3f> points, std::span<const Eigen::Vector3f> normals,
              std::span<Eigen::Vector4f> out, Blend blend) const;

 private:
  // Per-view projection in closed form (px, py, depth as affine functions of the world point),
  // precomputed so that a point costs a few multiply-adds per view.
  struct Frame {
    float px[4];      // px = px[0..2] · p + px[3]
    float py[4];      // py = py[0..2] · p + py[3]
    float depth[4];   // depth = depth[0..2] · p + depth[3]
    float toward[3];  // d_j: unit direction from the surface toward the camera
    float tolerance;  // depth_tolerance_pixels × pixel_size, world units
    float pixel;      // pixel_size, world units
  };
  [[nodiscard]] Eigen::Vector4f shade(const Eigen::Vector3f& point, const Eigen::Vector3f& normal,
                                      Blend blend) const;
  [[nodiscard]] static Frame make_frame(const Camera& camera, double tolerance_pixels);
  static void catmull_rom(const Image& image, const Image& depth, const Frame& fr, float ax,
                          float ay, int x0, int y0, float z, float gx, float gy, bool residual,
                          float rgb[3]);
  void set_delta(std::size_t index, const Image& base);

  ProjectionOptions options_;
  std::vector<ProjectionView> views_;
  std::vector<Frame> frames_;  // one per view
  std::vector<Image> deltas_;  // one per view: image − base where both are covered, or empty
};

// The colours of a ProjectionTexture's refined views only: transparent where no refined view
// contributes. Shown over a textured mesh (RenderOptions::surface_color_over_texture), the
// surfaces no refined view has seen keep the mesh's own texture exactly, instead of the coarse
// renders' resampled copy of it. Holds a reference: `projection` must outlive it.
class RefinedProjection final : public SurfaceColorSource {
 public:
  explicit RefinedProjection(const ProjectionTexture& projection) : projection_(projection) {}
  void colors(std::span<const Eigen::Vector3f> points, std::span<const Eigen::Vector3f> normals,
              std::span<Eigen::Vector4f> out) const override {
    projection_.colors(points, normals, out, ProjectionTexture::Blend::kRefined);
  }

 private:
  const ProjectionTexture& projection_;
};

// The residual blend of a ProjectionTexture (header above): a residual SurfaceColorSource whose
// RGB is the change Δ its refined views with a base make to the mesh's own colour, alpha 1 where
// one contributes and 0 (Δ = 0) elsewhere. Holds a reference: `projection` must outlive it.
class ResidualProjection final : public SurfaceColorSource {
 public:
  explicit ResidualProjection(const ProjectionTexture& projection) : projection_(projection) {}
  void colors(std::span<const Eigen::Vector3f> points, std::span<const Eigen::Vector3f> normals,
              std::span<Eigen::Vector4f> out) const override {
    projection_.colors(points, normals, out, ProjectionTexture::Blend::kResidual);
  }
  [[nodiscard]] bool residual() const override { return true; }

 private:
  const ProjectionTexture& projection_;
};

// smoothstep(e0, e1, x) = t²(3 − 2t), t = clamp((x − e0)/(e1 − e0), 0, 1) — the view weight's ramp.
// For e0 = e1 a step (0 below, 1 from e0 on); NaN x gives 0.
double smoothstep(double edge0, double edge1, double x);

// The weight of a view seen at cosine `cos_theta` = n · d_j (DESIGN.md section 7):
// smoothstep(cos_low, cos_high, cos_theta) × (1 if refined else unrefined_weight).
double view_weight(double cos_theta, bool refined, const ProjectionOptions& options);

}  // namespace e3d
