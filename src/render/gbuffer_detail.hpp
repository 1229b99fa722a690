#pragma once
// Internal to the G-buffer renderer (render/gbuffer.hpp), shared by its three parts:
// gbuffer_scene.cpp builds the Embree scene and the per-face shading records, gbuffer_trace.cpp
// casts and shades one tile of rays, gbuffer.cpp sizes the layers and runs the tiles.

#include <embree3/rtcore.h>

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "render/gbuffer.hpp"
#include "render/texture_sample.hpp"

namespace e3d {
namespace gbuffer_detail {

// OpenMP threads take kTile × kTile pixel tiles; inside a tile, rays go as 4 × 4 pixel packets.
constexpr int kTile = 32;
constexpr int kPacket = 4;
constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr float kBackground[4] = {1.0f, 1.0f, 1.0f, 0.0f};

struct DeviceDeleter {
  void operator()(RTCDeviceTy* device) const { rtcReleaseDevice(device); }
};
struct SceneDeleter {
  void operator()(RTCSceneTy* scene) const { rtcReleaseScene(scene); }
};

// How a material gets its colour; decided once per material so that the per-pixel code only
// switches on a small enum.
enum class ColorSource { kTexture, kVertexColor, kFactor };

struct MaterialInfo {
  ColorSource source = ColorSource::kFactor;
  Eigen::Vector4f factor = Eigen::Vector4f::Ones();
  std::shared_ptr<const Image> texture;
  WrapMode wrap_u = WrapMode::kRepeat;
  WrapMode wrap_v = WrapMode::kRepeat;
};

// The orthographic ray of continuous pixel coordinates (px, py): origin o00 + px·ex + py·ey on the
// camera plane, direction dir. Equal to pixel_to_world(camera, {px, py}, 0), in closed form so
// that an origin costs a few multiply-adds (the same ones when rays are made and when hit points
// are reconstructed, so positions agree with the rays).
struct RayFrame {
  Eigen::Vector3d o00;
  Eigen::Vector3d ex;
  Eigen::Vector3d ey;
  Eigen::Vector3d dir;
  Eigen::Matrix3f rotation;  // world → view
  Eigen::Vector3f dir_f;

  explicit RayFrame(const Camera& camera) {
    const Eigen::Matrix3d r = view_rotation(camera);
    const double s = pixel_size(camera);
    const Eigen::Vector3d right = r.row(0).transpose();
    const Eigen::Vector3d up = r.row(1).transpose();
    o00 = camera_position(camera) - 0.5 * camera.width * s * right + 0.5 * camera.height * s * up;
    ex = s * right;
    ey = -s * up;
    dir = view_direction(camera);
    rotation = r.cast<float>();
    dir_f = dir.cast<float>();
  }

  [[nodiscard]] Eigen::Vector3d origin(double px, double py) const {
    return o00 + px * ex + py * ey;
  }
};

// A packet of up to 16 rays; lane l is valid when valid[l] == −1 (Embree's convention).
struct alignas(64) Packet {
  int valid[16];
  RTCRayHit16 rh;

  // Lane l gets the ray through continuous pixel coordinates (px, py), or is disabled.
  void set(int l, const RayFrame& frame, double px, double py, bool enabled) {
    valid[l] = enabled ? -1 : 0;
    const Eigen::Vector3d o = frame.origin(px, py);
    rh.ray.org_x[l] = static_cast<float>(o.x());
    rh.ray.org_y[l] = static_cast<float>(o.y());
    rh.ray.org_z[l] = static_cast<float>(o.z());
    rh.ray.dir_x[l] = frame.dir_f.x();
    rh.ray.dir_y[l] = frame.dir_f.y();
    rh.ray.dir_z[l] = frame.dir_f.z();
    rh.ray.tnear[l] = 0.0f;
    rh.ray.tfar[l] = kInf;
    rh.ray.time[l] = 0.0f;
    rh.ray.mask[l] = 0xFFFFFFFFu;  // Debian's Embree honours ray masks: all bits, hit everything
    rh.ray.id[l] = static_cast<unsigned>(l);
    rh.ray.flags[l] = 0;
    rh.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0][l] = RTC_INVALID_GEOMETRY_ID;
  }

  void intersect(RTCScene scene) {
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    rtcIntersect16(valid, scene, &context, &rh);
  }

  [[nodiscard]] bool hit(int l) const {
    return valid[l] == -1 && rh.hit.geomID[l] != RTC_INVALID_GEOMETRY_ID;
  }
};

}  // namespace gbuffer_detail

struct MeshRenderer::Impl {
  std::unique_ptr<RTCDeviceTy, gbuffer_detail::DeviceDeleter> device;
  std::unique_ptr<RTCSceneTy, gbuffer_detail::SceneDeleter> scene;
  // Per-face shading records, gathered once from the mesh's index sets: one cache line per face
  // holds what every hit needs, instead of chasing faces → normal_faces → normals per corner.
  struct alignas(64) FaceRecord {
    float normal[9];  // unit (or zero) normals of corners 0, 1, 2
    float uv[6];      // UVs of corners 0, 1, 2 (0 when the mesh has none)
    std::int32_t material;
  };
  static_assert(sizeof(FaceRecord) == 64);
  std::vector<FaceRecord> records;                      // F
  std::vector<float> corner_colors;                     // F×9 or empty
  std::vector<gbuffer_detail::MaterialInfo> materials;  // at least one
  bool has_uvs = false;  // RenderOptions::surface_color: only without UVs, or over the texture

  std::mutex error_mutex;  // Embree reports errors through a callback, possibly from its threads
  std::string error;

  // Colour of face f at corner weights (w0, w1, w2), straight alpha, into rgba[0..3]. Scalar
  // writes: Eigen temporaries returned through memory stalled on store forwarding here.
  void shade_color(std::size_t f, float w0, float w1, float w2, float* rgba) const {
    const FaceRecord& r = records[f];
    const gbuffer_detail::MaterialInfo& m = materials[static_cast<std::size_t>(r.material)];
    switch (m.source) {
      case gbuffer_detail::ColorSource::kTexture: {
        const float* t = r.uv;
        sample_bilinear(*m.texture, w0 * t[0] + w1 * t[2] + w2 * t[4],
                        w0 * t[1] + w1 * t[3] + w2 * t[5], m.wrap_u, m.wrap_v, rgba);
        for (int k = 0; k < 4; ++k) rgba[k] *= m.factor[k];
        return;
      }
      case gbuffer_detail::ColorSource::kVertexColor: {
        const float* c = &corner_colors[9 * f];
        for (int k = 0; k < 3; ++k)
          rgba[k] = m.factor[k] * (w0 * c[k] + w1 * c[3 + k] + w2 * c[6 + k]);
        rgba[3] = m.factor[3];
        return;
      }
      case gbuffer_detail::ColorSource::kFactor:
        break;
    }
    for (int k = 0; k < 4; ++k) rgba[k] = m.factor[k];
  }

  // World-space unit normal of the side seen at corner weights (w0, w1, w2) of face f; face_n is
  // Embree's unnormalized geometric normal of the hit, dir the ray direction.
  [[nodiscard]] Eigen::Vector3f seen_normal(std::size_t f, float w0, float w1, float w2,
                                            const Eigen::Vector3f& face_n,
                                            const Eigen::Vector3f& dir) const {
    const float* cn = records[f].normal;
    Eigen::Vector3f n(w0 * cn[0] + w1 * cn[3] + w2 * cn[6], w0 * cn[1] + w1 * cn[4] + w2 * cn[7],
                      w0 * cn[2] + w1 * cn[5] + w2 * cn[8]);
    float len = n.norm();
    if (!(len > 1e-12f)) {  // opposite corner normals cancel: use the face's normal
      n = face_n;
      len = n.norm();
      if (!(len > 0.0f)) {  // degenerate face too: face the camera
        n = -dir;
        len = 1.0f;
      }
    }
    n /= len;
    if (face_n.dot(dir) > 0.0f) n = -n;  // back-facing: shade the side that is seen
    return n;
  }

  void render_tile(const gbuffer_detail::RayFrame& frame, int x0, int y0, bool supersample,
                   const SurfaceColorSource* source, bool over_texture, GBuffer& g) const;
  void throw_if_error(const char* what);
  static void on_error(void* user, RTCError code, const char* message);
};

}  // namespace e3d
