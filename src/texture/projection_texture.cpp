#include "texture/projection_texture.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>
#include <utility>

#include "core/error.hpp"

namespace e3d {

namespace {

// Below this many points colors() stays on the calling thread: forking the team costs more.
constexpr std::size_t kParallelMinPoints = 2048;

void check_camera(const Camera& camera) {
  if (camera.width <= 0 || camera.height <= 0) {
    throw InputError("projection view: camera size must be positive, got " +
                     std::to_string(camera.width) + "x" + std::to_string(camera.height));
  }
  if (static_cast<std::size_t>(camera.width) * static_cast<std::size_t>(camera.height) >
      Image::kMaxPixels) {
    throw InputError("projection view: camera size " + std::to_string(camera.width) + "x" +
                     std::to_string(camera.height) + " exceeds the largest image size");
  }
  if (!(camera.half_extent > 0.0) || !std::isfinite(camera.half_extent) ||
      !std::isfinite(camera.distance) || !std::isfinite(camera.yaw_deg) ||
      !std::isfinite(camera.pitch_deg)) {
    throw InputError(
        "projection view: camera zoom (half_extent) must be positive and all camera parameters "
        "finite");
  }
}

std::string size_text(const Image& image) {
  return std::to_string(image.width()) + "x" + std::to_string(image.height()) + "x" +
         std::to_string(image.channels());
}

void check_image(const Camera& camera, const Image& image) {
  if (image.width() != camera.width || image.height() != camera.height || image.channels() != 4) {
    throw InputError("projection view: the image is " + size_text(image) + ", expected " +
                     std::to_string(camera.width) + "x" + std::to_string(camera.height) +
                     "x4 RGBA (the camera's size; convert RGB with convert_channels(image, 4))");
  }
  for (const float v : image.data()) {
    if (!std::isfinite(v)) {
      throw InputError("projection view: the image has a NaN or infinite value");
    }
  }
}

void check_depth(const Camera& camera, const Image& depth) {
  if (depth.width() != camera.width || depth.height() != camera.height || depth.channels() != 1) {
    throw InputError("projection view: the depth map is " + size_text(depth) + ", expected " +
                     std::to_string(camera.width) + "x" + std::to_string(camera.height) +
                     "x1 (the camera's size, view depth with +inf on the background)");
  }
  for (const float v : depth.data()) {
    if (std::isnan(v) || v == -std::numeric_limits<float>::infinity()) {
      throw InputError(
          "projection view: the depth map has a NaN or -inf value (background must be +inf)");
    }
  }
}

bool finite(double v) { return std::isfinite(v); }

void check_index(int index, std::size_t views) {
  if (index < 0 || static_cast<std::size_t>(index) >= views) {
    throw InputError("projection texture: view index " + std::to_string(index) + " out of range (" +
                     std::to_string(views) + " views)");
  }
}

// Catmull-Rom weights of the taps at −1, 0, 1, 2 for a sample at fraction t ∈ [0, 1) past tap 0
// (the cubic convolution kernel with a = −1/2, Keys 1981, eq. 15): reproduces linear images
// exactly, like bilinear, and keeps more of the frequencies near Nyquist.
void catmull_rom_weights(float t, float w[4]) {
  const float t2 = t * t;
  const float t3 = t2 * t;
  w[0] = 0.5f * (-t3 + 2.0f * t2 - t);
  w[1] = 0.5f * (3.0f * t3 - 5.0f * t2 + 2.0f);
  w[2] = 0.5f * (-3.0f * t3 + 4.0f * t2 + t);
  w[3] = 0.5f * (t3 - t2);
}

// The least coverage (alpha) of a base pixel whose change counts: the change of the composite
// is divided by it, which amplifies what the model changed there by up to 4×.
constexpr float kMinCoverage = 0.25f;

// One channel of a pixel's change of straight colour (header, residual blend). The refined image
// shows the surface composited over white (the loop's models see the render over white), the base
// its straight colour with coverage α: the composite of the base is α·base + (1 − α), and a
// change of the composite is α times the change of the straight colour under it. At α = 1 this
// is image − base exactly.
float residual_change(float image, float base, float coverage) {
  return (image - (coverage * base + (1.0f - coverage))) / coverage;
}

}  // namespace

// Replaces `rgb` (the bilinear colour) with the Catmull-Rom colour when all 16 taps of the 4×4
// footprint around (x0 + ax, y0 + ay) lie inside the image, are fully covered (alpha 1) and agree
// with the point's tangent plane (the bilinear rule of the header, per tap); otherwise — near a
// silhouette, an occluder or the image border — keeps the bilinear colour. Clamped to [0, 1]
// (the cubic overshoots at steps).
// A residual (delta) image is not clamped to [0, 1] but to [−1, 1], the range of a change.
void ProjectionTexture::catmull_rom(const Image& view_image, const Image& view_depth,
                                    const Frame& fr, float ax, float ay, int x0, int y0, float z,
                                    float gx, float gy, bool residual, float rgb[3]) {
  const int width = view_image.width();
  const int height = view_image.height();
  if (x0 < 1 || y0 < 1 || x0 + 2 >= width || y0 + 2 >= height) return;
  float wx[4];
  float wy[4];
  catmull_rom_weights(ax, wx);
  catmull_rom_weights(ay, wy);
  const float* image = view_image.data().data();
  const float* depth = view_depth.data().data();
  // Σ w (c − c_base) + c_base, with c_base the tap at (x0, y0): the weights sum to 1 only up to
  // rounding, and this way a uniform region stays exactly its colour.
  const float* base = image + 4 * (static_cast<std::size_t>(y0) * static_cast<std::size_t>(width) +
                                   static_cast<std::size_t>(x0));
  float sum[3] = {0.0f, 0.0f, 0.0f};
  for (int j = 0; j < 4; ++j) {
    const int yi = y0 - 1 + j;
    for (int i = 0; i < 4; ++i) {
      const int xi = x0 - 1 + i;
      const std::size_t idx = static_cast<std::size_t>(yi) * static_cast<std::size_t>(width) +
                              static_cast<std::size_t>(xi);
      const float* c = image + 4 * idx;
      if (!(c[3] >= 1.0f)) return;
      const float z_hat =
          z + gx * (static_cast<float>(i - 1) - ax) + gy * (static_cast<float>(j - 1) - ay);
      if (!(std::abs(depth[idx] - z_hat) <= fr.tolerance)) return;
      const float b = wx[i] * wy[j];
      sum[0] += b * (c[0] - base[0]);
      sum[1] += b * (c[1] - base[1]);
      sum[2] += b * (c[2] - base[2]);
    }
  }
  const float low = residual ? -1.0f : 0.0f;
  for (int ch = 0; ch < 3; ++ch) rgb[ch] = std::clamp(base[ch] + sum[ch], low, 1.0f);
}

double smoothstep(double edge0, double edge1, double x) {
  if (!(x > edge0)) return 0.0;  // also NaN
  if (x >= edge1) return 1.0;
  const double t = (x - edge0) / (edge1 - edge0);
  return t * t * (3.0 - 2.0 * t);
}

// DESIGN.md section 7: w_j = smoothstep(0.3, 1, n · d_j) × (1 if refined else 1e−8).
double view_weight(double cos_theta, bool refined, const ProjectionOptions& options) {
  return smoothstep(options.cos_low, options.cos_high, cos_theta) *
         (refined ? 1.0 : options.unrefined_weight);
}

ProjectionTexture::ProjectionTexture(ProjectionOptions options) : options_(options) {
  if (!finite(options.cos_low) || !finite(options.cos_high) || options.cos_low > options.cos_high) {
    throw InputError(
        "projection options: cos_low and cos_high must be finite with cos_low <= "
        "cos_high (defaults 0.3 and 1)");
  }
  if (!finite(options.unrefined_weight) || options.unrefined_weight < 0.0) {
    throw InputError("projection options: unrefined_weight must be finite and >= 0 (default 1e-8)");
  }
  if (!finite(options.depth_tolerance_pixels) || options.depth_tolerance_pixels < 0.0) {
    throw InputError(
        "projection options: depth_tolerance_pixels must be finite and >= 0 (default 2)");
  }
  if (options.threads < 0) {
    throw InputError("projection options: threads must be >= 0 (0: all)");
  }
  if (!finite(options.residual_floor) || options.residual_floor < 0.0) {
    throw InputError("projection options: residual_floor must be finite and >= 0 (default 1/510)");
  }
}

ProjectionTexture::Frame ProjectionTexture::make_frame(const Camera& camera,
                                                       double tolerance_pixels) {
  // px = W/2 + right·(p − c)/s, py = H/2 − up·(p − c)/s, depth = dir·(p − c) (core/camera.hpp).
  const Eigen::Matrix3d r = view_rotation(camera);
  const Eigen::Vector3d c = camera_position(camera);
  const double s = pixel_size(camera);
  const Eigen::Vector3d ax = r.row(0).transpose() / s;
  const Eigen::Vector3d ay = -r.row(1).transpose() / s;
  const Eigen::Vector3d az = view_direction(camera);
  Frame f{};
  for (int k = 0; k < 3; ++k) {
    f.px[k] = static_cast<float>(ax[k]);
    f.py[k] = static_cast<float>(ay[k]);
    f.depth[k] = static_cast<float>(az[k]);
    f.toward[k] = static_cast<float>(-az[k]);
  }
  f.px[3] = static_cast<float>(0.5 * camera.width - ax.dot(c));
  f.py[3] = static_cast<float>(0.5 * camera.height - ay.dot(c));
  f.depth[3] = static_cast<float>(-az.dot(c));
  f.tolerance = static_cast<float>(tolerance_pixels * s);
  f.pixel = static_cast<float>(s);
  return f;
}

int ProjectionTexture::add_view(ProjectionView view, const Image& base) {
  check_camera(view.camera);
  check_image(view.camera, view.image);
  check_depth(view.camera, view.depth);
  if (!base.empty()) check_image(view.camera, base);
  frames_.push_back(make_frame(view.camera, options_.depth_tolerance_pixels));
  views_.push_back(std::move(view));
  deltas_.emplace_back();
  set_delta(views_.size() - 1, base);
  return static_cast<int>(views_.size()) - 1;
}

// Δ_j's image (header, residual blend): the change of straight colour where the base covers at
// least kMinCoverage of the pixel and the image has colour, with the base's alpha; (0, 0, 0, 0)
// elsewhere. Empty for a view without a base.
void ProjectionTexture::set_delta(std::size_t index, const Image& base) {
  const ProjectionView& v = views_[index];
  Image& d = deltas_[index];
  if (base.empty()) {
    d = Image();
    return;
  }
  d = Image(v.image.height(), v.image.width(), 4, 0.0f);
  const float* a = v.image.data().data();
  const float* b = base.data().data();
  float* o = d.data().data();
  const auto floor = static_cast<float>(options_.residual_floor);
  for (std::size_t p = 0; p < v.image.pixel_count(); ++p) {
    const float coverage = b[4 * p + 3];
    if (!(coverage >= kMinCoverage && a[4 * p + 3] > 0.0f)) continue;
    for (std::size_t c = 0; c < 3; ++c) {
      const float change = residual_change(a[4 * p + c], b[4 * p + c], coverage);
      o[4 * p + c] = std::abs(change) < floor ? 0.0f : change;
    }
    o[4 * p + 3] = coverage;
  }
}

void ProjectionTexture::set_image(int index, Image image, bool refined, const Image& base) {
  check_index(index, views_.size());
  ProjectionView& v = views_[static_cast<std::size_t>(index)];
  check_image(v.camera, image);
  if (!base.empty()) check_image(v.camera, base);
  v.image = std::move(image);
  v.refined = refined;
  set_delta(static_cast<std::size_t>(index), base);
}

void ProjectionTexture::set_base(int index, const Image& base) {
  check_index(index, views_.size());
  if (!base.empty()) check_image(views_[static_cast<std::size_t>(index)].camera, base);
  set_delta(static_cast<std::size_t>(index), base);
}

bool ProjectionTexture::has_base(int index) const {
  check_index(index, views_.size());
  return !deltas_[static_cast<std::size_t>(index)].empty();
}

void ProjectionTexture::set_depth(int index, Image depth) {
  check_index(index, views_.size());
  ProjectionView& v = views_[static_cast<std::size_t>(index)];
  check_depth(v.camera, depth);
  v.depth = std::move(depth);
}

// The blend of DESIGN.md section 7 with the tap rule of the header. Float per tap (the image
// data is float and pixel coordinates need ~1e−4 px), double for the weight sums, where
// unrefined views add products of 1e−8 with small smoothstep values.
Eigen::Vector4f ProjectionTexture::shade(const Eigen::Vector3f& point,
                                         const Eigen::Vector3f& normal, Blend blend) const {
  const bool residual = blend == Blend::kResidual;
  const Eigen::Vector4f none = Eigen::Vector4f::Zero();
  if (!point.allFinite() || !normal.allFinite()) return none;
  const float len = normal.norm();
  if (!(len > 0.0f) || !std::isfinite(len)) return none;
  const Eigen::Vector3f n = normal / len;
  const float p0 = point.x();
  const float p1 = point.y();
  const float p2 = point.z();

  double w_sum = 0.0;
  double acc[3] = {0.0, 0.0, 0.0};
  for (std::size_t j = 0; j < views_.size(); ++j) {
    const Frame& fr = frames_[j];
    const float cos_theta = n.x() * fr.toward[0] + n.y() * fr.toward[1] + n.z() * fr.toward[2];
    const ProjectionView& view = views_[j];
    if (blend != Blend::kAll && !view.refined) continue;
    if (residual && deltas_[j].empty()) continue;
    const Image& image = residual ? deltas_[j] : view.image;
    const double w = view_weight(cos_theta, view.refined, options_);
    if (!(w > 0.0)) continue;

    const int width = view.camera.width;
    const int height = view.camera.height;
    const float px = fr.px[0] * p0 + fr.px[1] * p1 + fr.px[2] * p2 + fr.px[3];
    const float py = fr.py[0] * p0 + fr.py[1] * p1 + fr.py[2] * p2 + fr.py[3];
    if (!(px >= 0.0f && px <= static_cast<float>(width) && py >= 0.0f &&
          py <= static_cast<float>(height))) {
      continue;  // outside the image
    }
    const float z = fr.depth[0] * p0 + fr.depth[1] * p1 + fr.depth[2] * p2 + fr.depth[3];
    // Depth of the tangent plane per pixel step: d(depth)/d(px) = s²(n · ∂px/∂p)/(n · d_j), and
    // likewise for py (core/camera.hpp: the plane n_v · Δv = 0 with Δv = (sΔx, −sΔy, Δv_z)).
    const float k = fr.pixel * fr.pixel / cos_theta;
    const float gx = k * (n.x() * fr.px[0] + n.y() * fr.px[1] + n.z() * fr.px[2]);
    const float gy = k * (n.x() * fr.py[0] + n.y() * fr.py[1] + n.z() * fr.py[2]);

    const float fx = px - 0.5f;
    const float fy = py - 0.5f;
    const int x0 = static_cast<int>(std::floor(fx));
    const int y0 = static_cast<int>(std::floor(fy));
    const float ax = fx - static_cast<float>(x0);
    const float ay = fy - static_cast<float>(y0);
    const float* rgba = image.data().data();
    const float* depth = view.depth.data().data();
    float a_sum = 0.0f;
    float rgb[3] = {0.0f, 0.0f, 0.0f};
    for (int t = 0; t < 4; ++t) {
      const int dx = t & 1;
      const int dy = t >> 1;
      const int xi = x0 + dx;
      const int yi = y0 + dy;
      if (xi < 0 || xi >= width || yi < 0 || yi >= height) continue;
      const std::size_t idx = static_cast<std::size_t>(yi) * static_cast<std::size_t>(width) +
                              static_cast<std::size_t>(xi);
      const float* c = rgba + 4 * idx;
      if (!(c[3] > 0.0f)) continue;  // no colour here (background, cut-out)
      // The tap's centre relative to p, in pixels: (dx − ax, dy − ay).
      const float z_hat =
          z + gx * (static_cast<float>(dx) - ax) + gy * (static_cast<float>(dy) - ay);
      if (!(std::abs(depth[idx] - z_hat) <= fr.tolerance)) continue;  // occluder, or behind
      const float b = (dx != 0 ? ax : 1.0f - ax) * (dy != 0 ? ay : 1.0f - ay) * c[3];
      a_sum += b;
      rgb[0] += b * c[0];
      rgb[1] += b * c[1];
      rgb[2] += b * c[2];
    }
    if (!(a_sum > 0.0f)) continue;
    float out[3] = {rgb[0] / a_sum, rgb[1] / a_sum, rgb[2] / a_sum};
    // Inside the surface (the whole 4×4 footprint counts, fully covered), Catmull-Rom instead of
    // bilinear: a view image re-rendered through this texture with 2×2 supersampling otherwise
    // passes through the [1/8, 3/4, 1/8] kernel per axis (log power −1.39 at Nyquist, −0.58 at a
    // quarter cycle per pixel); Catmull-Rom's is −0.75 and −0.23.
    catmull_rom(image, view.depth, fr, ax, ay, x0, y0, z, gx, gy, residual, out);
    const double scale = w;
    for (int ch = 0; ch < 3; ++ch) acc[ch] += scale * static_cast<double>(out[ch]);
    w_sum += w;
  }
  if (!(w_sum > 0.0)) return none;
  return {static_cast<float>(acc[0] / w_sum), static_cast<float>(acc[1] / w_sum),
          static_cast<float>(acc[2] / w_sum), 1.0f};
}

Eigen::Vector4f ProjectionTexture::color_at(const Eigen::Vector3f& point,
                                            const Eigen::Vector3f& normal) const {
  return shade(point, normal, Blend::kAll);
}

void ProjectionTexture::colors(std::span<const Eigen::Vector3f> points,
                               std::span<const Eigen::Vector3f> normals,
                               std::span<Eigen::Vector4f> out) const {
  colors(points, normals, out, Blend::kAll);
}

void ProjectionTexture::colors(std::span<const Eigen::Vector3f> points,
                               std::span<const Eigen::Vector3f> normals,
                               std::span<Eigen::Vector4f> out, Blend blend) const {
  if (normals.size() != points.size() || out.size() != points.size()) {
    throw InputError("projection texture: colors() got " + std::to_string(points.size()) +
                     " points, " + std::to_string(normals.size()) + " normals and " +
                     std::to_string(out.size()) + " outputs; they must match");
  }
  const auto n = static_cast<std::ptrdiff_t>(points.size());
  // Nested teams would oversubscribe the cores when the renderer calls from its tile threads.
  const bool parallel = points.size() >= kParallelMinPoints && omp_in_parallel() == 0;
  const int threads = options_.threads > 0 ? options_.threads : omp_get_max_threads();
#pragma omp parallel for schedule(static) if (parallel) num_threads(threads)
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    const auto k = static_cast<std::size_t>(i);
    out[k] = shade(points[k], normals[k], blend);
  }
}

}  // namespace e3d
