// Input checks of the view planner (views/planner_detail.hpp).

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <string>
#include <utility>

#include "core/error.hpp"
#include "views/planner_detail.hpp"

namespace e3d::planner_detail {
namespace {

constexpr int kMaxKernel = 255;

std::string num(double v) {
  std::string s = std::to_string(v);
  // to_string prints six decimals; trim the zeros so messages read "0.5", not "0.500000".
  while (s.size() > 1 && s.back() == '0') s.pop_back();
  if (!s.empty() && s.back() == '.') s.pop_back();
  return s;
}

}  // namespace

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

void check_gbuffer(const GBuffer& gbuffer) {
  const Camera& camera = gbuffer.camera;
  check_camera(camera, "G-buffer");
  require_layer(gbuffer.position, camera, 3, "position");
  require_layer(gbuffer.normal, camera, 3, "normal");
  require_layer(gbuffer.foreground, camera, 1, "foreground");
}

}  // namespace e3d::planner_detail
