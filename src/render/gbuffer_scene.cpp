// The G-buffer renderer's scene (render/gbuffer_detail.hpp): the mesh checked, its per-face
// shading records and materials gathered, its triangles handed to Embree.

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
#include "render/gbuffer_detail.hpp"
#include "render/texture_sample.hpp"

// Why Embree directly and not Open3D's t::geometry::RaycastingScene: Open3D 0.16.1 casts every
// ray with mask 0, and Debian 12 builds libembree3 with EMBREE_RAY_MASK=ON, under which a ray hits
// a geometry only when (ray mask & geometry mask) != 0. On these machines every CastRays ray
// misses (bench_render shows it). Calling Embree 3 ourselves also lets primary rays go as
// coherent 16-ray packets, which is what makes the G-buffer faster than Open3D's single rays.

namespace e3d {

namespace {

using gbuffer_detail::ColorSource;
using gbuffer_detail::MaterialInfo;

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

}  // namespace e3d
