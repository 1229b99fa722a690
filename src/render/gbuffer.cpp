#include "render/gbuffer.hpp"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <mutex>
#include <optional>
#include <string>

#include "core/error.hpp"
#include "render/texture_sample.hpp"

// Why Embree directly and not Open3D's t::geometry::RaycastingScene: Open3D 0.16.1 casts every
// ray with mask 0, and Debian 12 builds libembree3 with EMBREE_RAY_MASK=ON, under which a ray hits
// a geometry only when (ray mask & geometry mask) != 0. On these machines every CastRays ray
// misses (bench_render shows it). Calling Embree 3 ourselves also lets primary rays go as
// coherent 16-ray packets, which is what makes the G-buffer faster than Open3D's single rays.

namespace e3d {

namespace {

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

}  // namespace

struct MeshRenderer::Impl {
  std::unique_ptr<RTCDeviceTy, DeviceDeleter> device;
  std::unique_ptr<RTCSceneTy, SceneDeleter> scene;
  // Per-face shading records, gathered once from the mesh's index sets: one cache line per face
  // holds what every hit needs, instead of chasing faces → normal_faces → normals per corner.
  struct alignas(64) FaceRecord {
    float normal[9];  // unit (or zero) normals of corners 0, 1, 2
    float uv[6];      // UVs of corners 0, 1, 2 (0 when the mesh has none)
    std::int32_t material;
  };
  static_assert(sizeof(FaceRecord) == 64);
  std::vector<FaceRecord> records;      // F
  std::vector<float> corner_colors;     // F×9 or empty
  std::vector<MaterialInfo> materials;  // at least one
  bool has_uvs = false;  // RenderOptions::surface_color: only without UVs, or over the texture

  std::mutex error_mutex;  // Embree reports errors through a callback, possibly from its threads
  std::string error;

  // Colour of face f at corner weights (w0, w1, w2), straight alpha, into rgba[0..3]. Scalar
  // writes: Eigen temporaries returned through memory stalled on store forwarding here.
  void shade_color(std::size_t f, float w0, float w1, float w2, float* rgba) const {
    const FaceRecord& r = records[f];
    const MaterialInfo& m = materials[static_cast<std::size_t>(r.material)];
    switch (m.source) {
      case ColorSource::kTexture: {
        const float* t = r.uv;
        sample_bilinear(*m.texture, w0 * t[0] + w1 * t[2] + w2 * t[4],
                        w0 * t[1] + w1 * t[3] + w2 * t[5], m.wrap_u, m.wrap_v, rgba);
        for (int k = 0; k < 4; ++k) rgba[k] *= m.factor[k];
        return;
      }
      case ColorSource::kVertexColor: {
        const float* c = &corner_colors[9 * f];
        for (int k = 0; k < 3; ++k)
          rgba[k] = m.factor[k] * (w0 * c[k] + w1 * c[3 + k] + w2 * c[6 + k]);
        rgba[3] = m.factor[3];
        return;
      }
      case ColorSource::kFactor:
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

  void render_tile(const RayFrame& frame, int x0, int y0, bool supersample,
                   const SurfaceColorSource* source, bool over_texture, GBuffer& g) const;
  void throw_if_error(const char* what);
  static void on_error(void* user, RTCError code, const char* message);
};

namespace {

void check_mesh(const Mesh& mesh) {
  const std::size_t f_count = mesh.faces.size();
  if (f_count == 0) throw InputError("cannot render a mesh with no faces");
  if (mesh.positions.size() > static_cast<std::size_t>(std::numeric_limits<int>::max()) ||
      f_count > static_cast<std::size_t>(std::numeric_limits<int>::max())) {
    throw InputError("mesh too large to render (more than 2^31 vertices or faces)");
  }
  for (const auto& p : mesh.positions) {
    if (!p.allFinite()) throw InputError("cannot render a mesh with NaN or infinite positions");
  }
  auto check_index_set = [f_count](const std::vector<Eigen::Vector3i>& idx, std::size_t n,
                                   const char* what) {
    if (idx.size() != f_count) {
      throw InputError(std::string("mesh ") + what + " has " + std::to_string(idx.size()) +
                       " entries for " + std::to_string(f_count) + " faces");
    }
    for (const auto& t : idx) {
      if ((t.array() < 0).any() || (t.array() >= static_cast<int>(n)).any()) {
        throw InputError(std::string("mesh ") + what + " index out of range");
      }
    }
  };
  check_index_set(mesh.faces, mesh.positions.size(), "faces");
  if (mesh.has_normals()) check_index_set(mesh.normal_faces, mesh.normals.size(), "normal_faces");
  if (mesh.has_uvs()) check_index_set(mesh.uv_faces, mesh.uvs.size(), "uv_faces");
  if (mesh.has_colors() && mesh.colors.size() != mesh.positions.size()) {
    throw InputError("mesh has " + std::to_string(mesh.colors.size()) + " vertex colours for " +
                     std::to_string(mesh.positions.size()) + " positions");
  }
  if (!mesh.face_materials.empty()) {
    if (mesh.face_materials.size() != f_count) {
      throw InputError("mesh has " + std::to_string(mesh.face_materials.size()) +
                       " face materials for " + std::to_string(f_count) + " faces");
    }
    const auto count = static_cast<int>(std::max<std::size_t>(mesh.materials.size(), 1));
    for (int m : mesh.face_materials) {
      if (m < 0 || m >= count) throw InputError("mesh face material index out of range");
    }
  }
}

}  // namespace

void MeshRenderer::Impl::on_error(void* user, RTCError code, const char* message) {
  auto* impl = static_cast<Impl*>(user);
  const std::lock_guard lock(impl->error_mutex);
  if (impl->error.empty()) {
    impl->error = "Embree error " + std::to_string(static_cast<int>(code)) + ": " +
                  (message != nullptr ? message : "(no message)");
  }
}

void MeshRenderer::Impl::throw_if_error(const char* what) {
  const std::lock_guard lock(error_mutex);
  if (!error.empty()) throw BackendError(std::string(what) + ": " + error);
}

MeshRenderer::MeshRenderer(const Mesh& mesh) : impl_(std::make_unique<Impl>()) {
  check_mesh(mesh);
  Impl& d = *impl_;
  const std::size_t f_count = mesh.faces.size();

  const Mesh* shading = &mesh;
  Mesh with_normals;
  if (!mesh.has_normals()) {
    with_normals.positions = mesh.positions;
    with_normals.faces = mesh.faces;
    compute_vertex_normals(with_normals);
    shading = &with_normals;
  }

  d.records.resize(f_count);
  if (mesh.has_colors()) d.corner_colors.resize(9 * f_count);
  const auto faces = static_cast<std::ptrdiff_t>(f_count);
#pragma omp parallel for schedule(static)
  for (std::ptrdiff_t fi = 0; fi < faces; ++fi) {
    const auto f = static_cast<std::size_t>(fi);
    const Eigen::Vector3i& t = mesh.faces[f];
    const Eigen::Vector3i& tn = shading->normal_faces[f];
    Impl::FaceRecord& rec = d.records[f];
    rec.material = static_cast<std::int32_t>(mesh.material_of(f));
    for (std::size_t k = 0; k < 3; ++k) {
      const auto kk = static_cast<int>(k);
      Eigen::Vector3f n = shading->normals[static_cast<std::size_t>(tn[kk])];
      const float len = n.norm();
      n = len > 0.0f && std::isfinite(len) ? Eigen::Vector3f(n / len) : Eigen::Vector3f::Zero();
      std::memcpy(&rec.normal[3 * k], n.data(), 3 * sizeof(float));
      const Eigen::Vector2f uv = mesh.has_uvs()
                                     ? mesh.uvs[static_cast<std::size_t>(mesh.uv_faces[f][kk])]
                                     : Eigen::Vector2f::Zero();
      rec.uv[2 * k] = uv.x();
      rec.uv[2 * k + 1] = uv.y();
      if (mesh.has_colors()) {
        const Eigen::Vector3f& c = mesh.colors[static_cast<std::size_t>(t[kk])];
        std::memcpy(&d.corner_colors[9 * f + 3 * k], c.data(), 3 * sizeof(float));
      }
    }
  }

  d.has_uvs = mesh.has_uvs();
  d.materials.resize(std::max<std::size_t>(mesh.materials.size(), 1));
  if (mesh.materials.empty() && mesh.has_colors())
    d.materials[0].source = ColorSource::kVertexColor;
  for (std::size_t m = 0; m < mesh.materials.size(); ++m) {
    const Material& src = mesh.materials[m];
    MaterialInfo& info = d.materials[m];
    info.factor = src.base_color_factor;
    info.wrap_u = src.wrap_u;
    info.wrap_v = src.wrap_v;
    if (src.base_color_texture && !src.base_color_texture->empty() && mesh.has_uvs()) {
      info.source = ColorSource::kTexture;
      info.texture = src.base_color_texture;
    } else if (mesh.has_colors()) {
      info.source = ColorSource::kVertexColor;
    }
  }

  d.device.reset(rtcNewDevice(nullptr));
  if (!d.device) {
    throw BackendError("Embree could not create a device (error " +
                       std::to_string(static_cast<int>(rtcGetDeviceError(nullptr))) + ")");
  }
  rtcSetDeviceErrorFunction(d.device.get(), Impl::on_error, &d);
  d.scene.reset(rtcNewScene(d.device.get()));
  d.throw_if_error("creating the ray-casting scene");
  // Robust traversal: no cracks along shared edges (a quad's diagonal) at some cost in speed.
  rtcSetSceneFlags(d.scene.get(), RTC_SCENE_FLAG_ROBUST);
  // Medium (Embree's default): HIGH built no faster-to-trace BVH here (1.3M faces, 1024²), and
  // the pipeline rebuilds the renderer for every fused mesh.
  rtcSetSceneBuildQuality(d.scene.get(), RTC_BUILD_QUALITY_MEDIUM);
  RTCGeometry geometry = rtcNewGeometry(d.device.get(), RTC_GEOMETRY_TYPE_TRIANGLE);
  d.throw_if_error("creating the ray-casting geometry");
  // Embree pads and aligns buffers it allocates itself; both are copied in.
  auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_VERTEX, 0,
                                                               RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                                               mesh.positions.size()));
  auto* triangles = static_cast<std::uint32_t*>(rtcSetNewGeometryBuffer(
      geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(std::uint32_t), f_count));
  if (vertices == nullptr || triangles == nullptr) {
    rtcReleaseGeometry(geometry);
    d.throw_if_error("allocating the ray-casting buffers");
    throw BackendError("Embree could not allocate the geometry buffers");
  }
  for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
    std::memcpy(vertices + 3 * v, mesh.positions[v].data(), 3 * sizeof(float));
  }
  for (std::size_t f = 0; f < f_count; ++f) {
    for (std::size_t k = 0; k < 3; ++k) {
      triangles[3 * f + k] = static_cast<std::uint32_t>(mesh.faces[f][static_cast<int>(k)]);
    }
  }
  rtcCommitGeometry(geometry);
  rtcAttachGeometry(d.scene.get(), geometry);
  rtcReleaseGeometry(geometry);
  rtcCommitScene(d.scene.get());
  d.throw_if_error("building the ray-casting scene");
}

MeshRenderer::~MeshRenderer() = default;
MeshRenderer::MeshRenderer(MeshRenderer&&) noexcept = default;
MeshRenderer& MeshRenderer::operator=(MeshRenderer&&) noexcept = default;

namespace {

// The hits of one tile whose colour comes from a SurfaceColorSource: gathered while the tile is
// cast, coloured by one colors() call (a virtual call per pixel would cost more than the lookup of
// a textured mesh), then written out. `pixel` is the tile-local index (y − y0)·kTile + (x − x0).
// With a fallback (RenderOptions::surface_color_over_texture on a mesh with UVs), each hit also
// carries the mesh's own colour, which it keeps where the source has none (alpha 0).
struct SurfaceBatch {
  std::vector<Eigen::Vector3f> points;
  std::vector<Eigen::Vector3f> normals;
  std::vector<Eigen::Vector4f> colors;
  std::vector<Eigen::Vector4f> fallback;
  std::vector<int> pixel;

  explicit SurfaceBatch(std::size_t capacity) {
    points.reserve(capacity);
    normals.reserve(capacity);
    pixel.reserve(capacity);
  }
  void add(int tile_pixel, const Eigen::Vector3f& p, const Eigen::Vector3f& n) {
    pixel.push_back(tile_pixel);
    points.push_back(p);
    normals.push_back(n);
  }
  void add(int tile_pixel, const Eigen::Vector3f& p, const Eigen::Vector3f& n, const float own[4]) {
    add(tile_pixel, p, n);
    fallback.emplace_back(own[0], own[1], own[2], own[3]);
  }
  void shade(const SurfaceColorSource& source) {
    colors.resize(points.size());
    source.colors(points, normals, colors);
    for (std::size_t i = 0; i < fallback.size(); ++i) {
      if (!(colors[i][3] > 0.0f)) colors[i] = fallback[i];
    }
  }
};

}  // namespace

void MeshRenderer::Impl::render_tile(const RayFrame& frame, int x0, int y0, bool supersample,
                                     const SurfaceColorSource* source, bool over_texture,
                                     GBuffer& g) const {
  const int w = g.camera.width;
  const int h = g.camera.height;
  const int x1 = std::min(w, x0 + kTile);
  const int y1 = std::min(h, y0 + kTile);
  const auto width = static_cast<std::size_t>(w);
  float* bary = g.barycentric.data().data();
  float* pos = g.position.data().data();
  float* nrm = g.normal.data().data();
  float* depth = g.depth.data().data();
  float* fg = g.foreground.data().data();
  float* col = g.color.data().data();
  float* cosine = g.cosine.data().data();
  std::int32_t* ids = g.face_id.data();
  const Eigen::Matrix3f rot = frame.rotation;
  const Eigen::Vector3f dir = frame.dir_f;
  RTCScene rtc_scene = scene.get();
  std::optional<SurfaceBatch> batch;
  if (source != nullptr)
    batch.emplace(static_cast<std::size_t>(kTile * kTile * (supersample ? 4 : 1)));

  Packet packet;
  for (int by = y0; by < y1; by += kPacket) {
    for (int bx = x0; bx < x1; bx += kPacket) {
      // Centre rays of a 4 × 4 pixel block, lane = 4·row + column.
      for (int l = 0; l < 16; ++l) {
        const int x = bx + l % kPacket;
        const int y = by + l / kPacket;
        packet.set(l, frame, x + 0.5, y + 0.5, x < x1 && y < y1);
      }
      packet.intersect(rtc_scene);
      for (int l = 0; l < 16; ++l) {
        if (packet.valid[l] != -1) continue;
        const int x = bx + l % kPacket;
        const int y = by + l / kPacket;
        const std::size_t p = static_cast<std::size_t>(y) * width + static_cast<std::size_t>(x);
        if (!packet.hit(l)) {  // background; every pixel is written, so buffers can be reused
          ids[p] = -1;
          std::fill_n(&bary[3 * p], 3, 0.0f);
          std::fill_n(&pos[3 * p], 3, 0.0f);
          std::fill_n(&nrm[3 * p], 3, 0.0f);
          depth[p] = kInf;
          fg[p] = 0.0f;
          cosine[p] = 0.0f;
          if (!supersample) std::copy_n(kBackground, 4, &col[4 * p]);
          continue;
        }
        const std::size_t f = packet.rh.hit.primID[l];
        const float t = packet.rh.ray.tfar[l];
        // Embree's hit is (1 − u − v)·P0 + u·P1 + v·P2 (the barycentric test checks it).
        const float w1 = packet.rh.hit.u[l];
        const float w2 = packet.rh.hit.v[l];
        const float w0 = 1.0f - w1 - w2;
        ids[p] = static_cast<std::int32_t>(f);
        bary[3 * p] = w0;
        bary[3 * p + 1] = w1;
        bary[3 * p + 2] = w2;
        const Eigen::Vector3f hit =
            (frame.origin(x + 0.5, y + 0.5) + static_cast<double>(t) * frame.dir).cast<float>();
        pos[3 * p] = hit.x();
        pos[3 * p + 1] = hit.y();
        pos[3 * p + 2] = hit.z();
        depth[p] = t;
        fg[p] = 1.0f;

        // Embree's geometric normal (P1 − P0) × (P2 − P0), unnormalized: the winding's front.
        const Eigen::Vector3f face_n(packet.rh.hit.Ng_x[l], packet.rh.hit.Ng_y[l],
                                     packet.rh.hit.Ng_z[l]);
        const Eigen::Vector3f n = seen_normal(f, w0, w1, w2, face_n, dir);
        const Eigen::Vector3f nv = rot * n;
        nrm[3 * p] = nv.x();
        nrm[3 * p + 1] = nv.y();
        nrm[3 * p + 2] = nv.z();
        cosine[p] = std::clamp(nv.z(), 0.0f, 1.0f);
        if (supersample) continue;
        if (batch) {
          if (over_texture) {
            float own[4];
            shade_color(f, w0, w1, w2, own);
            batch->add((y - y0) * kTile + (x - x0), hit, n, own);
          } else {
            batch->add((y - y0) * kTile + (x - x0), hit, n);
          }
        } else {
          shade_color(f, w0, w1, w2, &col[4 * p]);
        }
      }
      if (!supersample) continue;

      // 2 × 2 sub-samples per pixel at (x + 0.25|0.75, y + 0.25|0.75): the block's 8 × 8 grid of
      // sub-samples, cast as four packets of 4 × 4 (each covers 2 × 2 pixels).
      float rgb[16][3] = {};
      float alpha[16] = {};
      for (int q = 0; q < 4; ++q) {
        const int qx = 2 * (q % 2);
        const int qy = 2 * (q / 2);
        for (int l = 0; l < 16; ++l) {
          const int sx = l % 4;
          const int sy = l / 4;
          const int x = bx + qx + sx / 2;
          const int y = by + qy + sy / 2;
          packet.set(l, frame, bx + qx + 0.25 + 0.5 * sx, by + qy + 0.25 + 0.5 * sy,
                     x < x1 && y < y1);
        }
        packet.intersect(rtc_scene);
        for (int l = 0; l < 16; ++l) {
          if (!packet.hit(l)) continue;
          const int pl = (qy + (l / 4) / 2) * kPacket + qx + (l % 4) / 2;  // the pixel's lane
          const float v1 = packet.rh.hit.u[l];
          const float v2 = packet.rh.hit.v[l];
          if (batch) {
            const double sx = bx + qx + 0.25 + 0.5 * (l % 4);
            const double sy = by + qy + 0.25 + 0.5 * (l / 4);
            const Eigen::Vector3f hit =
                (frame.origin(sx, sy) + static_cast<double>(packet.rh.ray.tfar[l]) * frame.dir)
                    .cast<float>();
            const Eigen::Vector3f face_n(packet.rh.hit.Ng_x[l], packet.rh.hit.Ng_y[l],
                                         packet.rh.hit.Ng_z[l]);
            const int x = bx + pl % kPacket;
            const int y = by + pl / kPacket;
            const Eigen::Vector3f n =
                seen_normal(packet.rh.hit.primID[l], 1.0f - v1 - v2, v1, v2, face_n, dir);
            if (over_texture) {
              float own[4];
              shade_color(packet.rh.hit.primID[l], 1.0f - v1 - v2, v1, v2, own);
              batch->add((y - y0) * kTile + (x - x0), hit, n, own);
            } else {
              batch->add((y - y0) * kTile + (x - x0), hit, n);
            }
            continue;
          }
          float c[4];
          shade_color(packet.rh.hit.primID[l], 1.0f - v1 - v2, v1, v2, c);
          for (int k = 0; k < 3; ++k) rgb[pl][k] += c[3] * c[k];
          alpha[pl] += c[3];
        }
      }
      if (batch) continue;  // averaged once the tile's sub-samples are coloured, below
      for (int l = 0; l < 16; ++l) {
        const int x = bx + l % kPacket;
        const int y = by + l / kPacket;
        if (x >= x1 || y >= y1) continue;
        const std::size_t p = static_cast<std::size_t>(y) * width + static_cast<std::size_t>(x);
        for (int k = 0; k < 3; ++k) {  // straight colour of the covered samples, or white
          col[4 * p + static_cast<std::size_t>(k)] = alpha[l] > 0.0f ? rgb[l][k] / alpha[l] : 1.0f;
        }
        col[4 * p + 3] = 0.25f * alpha[l];
      }
    }
  }
  if (!batch) return;

  batch->shade(*source);
  const std::size_t count = batch->pixel.size();
  if (!supersample) {
    for (std::size_t i = 0; i < count; ++i) {
      const int tp = batch->pixel[i];
      const std::size_t p = static_cast<std::size_t>(y0 + tp / kTile) * width +
                            static_cast<std::size_t>(x0 + tp % kTile);
      std::copy_n(batch->colors[i].data(), 4, &col[4 * p]);
    }
    return;
  }
  // The same premultiplied average of the four sub-samples as for textured meshes above.
  std::vector<float> rgba_sum(static_cast<std::size_t>(4 * kTile * kTile), 0.0f);
  for (std::size_t i = 0; i < count; ++i) {
    const Eigen::Vector4f& c = batch->colors[i];
    float* acc = &rgba_sum[4 * static_cast<std::size_t>(batch->pixel[i])];
    for (int k = 0; k < 3; ++k) acc[k] += c[3] * c[k];
    acc[3] += c[3];
  }
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) {
      const float* acc = &rgba_sum[4 * static_cast<std::size_t>((y - y0) * kTile + (x - x0))];
      const std::size_t p = static_cast<std::size_t>(y) * width + static_cast<std::size_t>(x);
      for (int k = 0; k < 3; ++k) {
        col[4 * p + static_cast<std::size_t>(k)] = acc[3] > 0.0f ? acc[k] / acc[3] : 1.0f;
      }
      col[4 * p + 3] = 0.25f * acc[3];
    }
  }
}

namespace {

// Gives every layer of g the size h × w: buffers of the right size are kept as they are (the tile
// loop writes every pixel of every layer), others are allocated anew, in parallel (first touches
// of fresh pages are a large part of a render's cost on these machines).
void size_layers(GBuffer& g, int h, int w) {
  struct Layer {
    Image* image;
    int channels;
  };
  const Layer layers[] = {{&g.color, 4}, {&g.barycentric, 3}, {&g.position, 3}, {&g.normal, 3},
                          {&g.depth, 1}, {&g.foreground, 1},  {&g.cosine, 1}};
  const std::size_t pixels = static_cast<std::size_t>(h) * static_cast<std::size_t>(w);
  bool keep = g.face_id.size() == pixels;
  for (const Layer& l : layers) {
    keep = keep && l.image->height() == h && l.image->width() == w &&
           l.image->channels() == l.channels;
  }
  if (keep) return;
  // An exception may not leave an OpenMP region (std::bad_alloc here): kept and rethrown after.
  std::exception_ptr error;
#pragma omp parallel for schedule(dynamic, 1)
  for (int i = 0; i < 8; ++i) {
    try {
      if (i < 7) {
        *layers[i].image = Image(h, w, layers[i].channels);
      } else {
        g.face_id.assign(pixels, -1);
      }
    } catch (...) {
#pragma omp critical(e3d_size_layers)
      if (!error) error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);
}

}  // namespace

void MeshRenderer::render(const Camera& camera, GBuffer& out, const RenderOptions& options) const {
  if (camera.width <= 0 || camera.height <= 0) {
    throw InputError("render: camera size must be positive, got " + std::to_string(camera.width) +
                     "x" + std::to_string(camera.height));
  }
  if (!(camera.half_extent > 0.0) || !std::isfinite(camera.half_extent) ||
      !std::isfinite(camera.distance) || !std::isfinite(camera.yaw_deg) ||
      !std::isfinite(camera.pitch_deg)) {
    throw InputError("render: camera zoom must be positive and all camera parameters finite");
  }
  const int h = camera.height;
  const int w = camera.width;
  if (static_cast<std::size_t>(h) * static_cast<std::size_t>(w) > Image::kMaxPixels) {
    throw InputError("render: " + std::to_string(w) + "x" + std::to_string(h) +
                     " exceeds the largest image size");
  }
  size_layers(out, h, w);
  out.camera = camera;

  const RayFrame frame(camera);
  const SurfaceColorSource* source =
      impl_->has_uvs && !options.surface_color_over_texture ? nullptr : options.surface_color;
  const bool over_texture = impl_->has_uvs && source != nullptr;
  const int tiles_x = (w + kTile - 1) / kTile;
  const int tiles = tiles_x * ((h + kTile - 1) / kTile);
  // A surface-colour source may throw (or std::bad_alloc in the batch); an exception may not
  // leave an OpenMP region, so the first is kept and rethrown after it.
  std::exception_ptr error;
#pragma omp parallel for schedule(dynamic, 1)
  for (int tile = 0; tile < tiles; ++tile) {
    try {
      impl_->render_tile(frame, (tile % tiles_x) * kTile, (tile / tiles_x) * kTile,
                         options.supersample, source, over_texture, out);
    } catch (...) {
#pragma omp critical(e3d_render_tile_error)
      if (!error) error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);
  impl_->throw_if_error("ray casting");
}

GBuffer MeshRenderer::render(const Camera& camera, const RenderOptions& options) const {
  GBuffer g;
  render(camera, g, options);
  return g;
}

GBuffer render_gbuffer(const Mesh& mesh, const Camera& camera, const RenderOptions& options) {
  return MeshRenderer(mesh).render(camera, options);
}

Image normal_to_color(const GBuffer& gbuffer) {
  const int h = gbuffer.normal.height();
  const int w = gbuffer.normal.width();
  Image out(h, w, 3, 1.0f);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (gbuffer.foreground.at(y, x) < 0.5f) continue;
      for (int c = 0; c < 3; ++c) out.at(y, x, c) = 0.5f * (gbuffer.normal.at(y, x, c) + 1.0f);
    }
  }
  return out;
}

Image depth_to_gray(const GBuffer& gbuffer) {
  const int h = gbuffer.depth.height();
  const int w = gbuffer.depth.width();
  float near = kInf;
  float far = -kInf;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (gbuffer.foreground.at(y, x) < 0.5f) continue;
      near = std::min(near, gbuffer.depth.at(y, x));
      far = std::max(far, gbuffer.depth.at(y, x));
    }
  }
  Image out(h, w, 1, 1.0f);
  const float range = far - near;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (gbuffer.foreground.at(y, x) < 0.5f) continue;
      out.at(y, x) = range > 0.0f ? (gbuffer.depth.at(y, x) - near) / range : 0.0f;
    }
  }
  return out;
}

}  // namespace e3d
