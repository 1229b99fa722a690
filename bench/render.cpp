// bench_render: G-buffer renderer throughput against bare ray casting, in one process.
//
//   bench_render [runs]      (default 5; each row reports the best of `runs`)
//
// Rows per mesh and resolution (camera fitted at yaw 30, pitch 20):
//   open3d CastRays    Open3D's RaycastingScene::CastRays on pre-built rays in image order. On
//                      Debian 12 every one of its rays misses (it casts with ray mask 0 and
//                      Debian's Embree honours masks): the "hit %" column shows it. Kept as the
//                      reference the design was measured with, not as a fair baseline.
//   embree 1M rows     the same work done right: pre-built rays in image order, converted per
//                      batch of 1024 and cast with rtcIntersect1M (incoherent, single rays), hit
//                      distance, primitive and (u, v) written out. What Open3D does, with mask ~0.
//   layers alloc       allocating and filling the G-buffer's layers alone (fresh memory)
//   gbuffer            MeshRenderer::render: rays, 4×4 packets, shading of every layer
//   gbuffer reused     the same into a GBuffer of the right size (render(camera, out)): no
//                      allocation
//   gbuffer ss2x2      2×2 supersampled colour (5 rays per pixel), fresh GBuffer
// "ratio" is the row's time over "embree 1M rows" at the same mesh and resolution.
//
// Meshes: the example asset examples/spot/spot.obj (5,856 faces, 1024² texture; normalized to the
// unit box as the pipeline does), a textured icosphere (20,480 faces, 1024² procedural texture,
// spherical UVs), and a 1.31M-face icosphere (8 subdivisions), textured the same way.

#include <embree3/rtcore.h>
#include <omp.h>
#include <open3d/core/Tensor.h>
#include <open3d/t/geometry/RaycastingScene.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "core/camera.hpp"
#include "core/primitives.hpp"
#include "core/transform.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"

namespace {

using Clock = std::chrono::steady_clock;

double best_of(int runs, const std::function<void()>& f) {
  double best = 1e30;
  for (int i = 0; i < runs; ++i) {
    const auto t0 = Clock::now();
    f();
    best = std::min(best, std::chrono::duration<double>(Clock::now() - t0).count());
  }
  return best;
}

// Per-corner spherical UVs and a smooth procedural texture, so that shading does real lookups.
e3d::Mesh textured(e3d::Mesh mesh, int texture_size) {
  mesh.uvs.clear();
  mesh.uv_faces.clear();
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f p =
          mesh.positions[static_cast<std::size_t>(mesh.faces[f][k])].normalized();
      const float u = 0.5f + std::atan2(p.z(), p.x()) / (2.0f * std::numbers::pi_v<float>);
      const float v = std::acos(std::clamp(p.y(), -1.0f, 1.0f)) / std::numbers::pi_v<float>;
      mesh.uvs.push_back({u, v});
    }
    const int b = static_cast<int>(3 * f);
    mesh.uv_faces.push_back({b, b + 1, b + 2});
  }
  auto tex = std::make_shared<e3d::Image>(texture_size, texture_size, 3);
  const float s = 2.0f * std::numbers::pi_v<float> / static_cast<float>(texture_size);
  for (int y = 0; y < texture_size; ++y) {
    for (int x = 0; x < texture_size; ++x) {
      tex->at(y, x, 0) = 0.5f + 0.4f * std::sin(8.0f * s * static_cast<float>(x));
      tex->at(y, x, 1) = 0.5f + 0.4f * std::cos(6.0f * s * static_cast<float>(y));
      tex->at(y, x, 2) = 0.5f;
    }
  }
  mesh.materials.at(0).base_color_texture = tex;
  return mesh;
}

// Rays through the pixel centres in image (row-major) order, N×6 floats (origin, direction).
std::vector<float> make_rays(const e3d::Camera& camera) {
  const int w = camera.width;
  const int h = camera.height;
  std::vector<float> rays(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 6);
  const Eigen::Vector3d dir = e3d::view_direction(camera);
  std::size_t i = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x, ++i) {
      const Eigen::Vector3d o = e3d::pixel_to_world(camera, {x + 0.5, y + 0.5}, 0.0);
      for (std::size_t k = 0; k < 3; ++k) {
        rays[6 * i + k] = static_cast<float>(o[static_cast<int>(k)]);
        rays[6 * i + 3 + k] = static_cast<float>(dir[static_cast<int>(k)]);
      }
    }
  }
  return rays;
}

// The single-ray baseline: what Open3D's CastRays does per batch, with a ray mask that hits.
struct EmbreeBaseline {
  RTCDevice device = rtcNewDevice(nullptr);
  RTCScene scene = rtcNewScene(device);

  explicit EmbreeBaseline(const e3d::Mesh& mesh) {
    rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
    RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(
        g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 12, mesh.positions.size()));
    auto* t = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
        g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 12, mesh.faces.size()));
    std::copy_n(mesh.positions.data()->data(), 3 * mesh.positions.size(), v);
    for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
      for (int k = 0; k < 3; ++k)
        t[3 * f + static_cast<std::size_t>(k)] = static_cast<unsigned>(mesh.faces[f][k]);
    }
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene, g);
    rtcReleaseGeometry(g);
    rtcCommitScene(scene);
  }
  ~EmbreeBaseline() {
    rtcReleaseScene(scene);
    rtcReleaseDevice(device);
  }
  EmbreeBaseline(const EmbreeBaseline&) = delete;
  EmbreeBaseline& operator=(const EmbreeBaseline&) = delete;

  // Returns the number of hits; outputs go to t_hit / prim / uv, sized by the caller.
  std::size_t cast(const std::vector<float>& rays, std::vector<float>& t_hit,
                   std::vector<unsigned>& prim, std::vector<float>& uv) const {
    const auto n = static_cast<std::ptrdiff_t>(rays.size() / 6);
    constexpr std::ptrdiff_t kBatch = 1024;
    std::size_t hits = 0;
#pragma omp parallel reduction(+ : hits)
    {
      std::vector<RTCRayHit> rh(kBatch);
#pragma omp for schedule(dynamic, 1)
      for (std::ptrdiff_t b = 0; b < n; b += kBatch) {
        const std::ptrdiff_t e = std::min(n, b + kBatch);
        for (std::ptrdiff_t i = b; i < e; ++i) {
          RTCRayHit& r = rh[static_cast<std::size_t>(i - b)];
          const float* s = &rays[6 * static_cast<std::size_t>(i)];
          r.ray.org_x = s[0];
          r.ray.org_y = s[1];
          r.ray.org_z = s[2];
          r.ray.dir_x = s[3];
          r.ray.dir_y = s[4];
          r.ray.dir_z = s[5];
          r.ray.tnear = 0.0f;
          r.ray.tfar = std::numeric_limits<float>::infinity();
          r.ray.time = 0.0f;
          r.ray.mask = 0xFFFFFFFFu;
          r.ray.id = static_cast<unsigned>(i - b);
          r.ray.flags = 0;
          r.hit.geomID = RTC_INVALID_GEOMETRY_ID;
          r.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
        }
        RTCIntersectContext context;
        rtcInitIntersectContext(&context);
        rtcIntersect1M(scene, &context, rh.data(), static_cast<unsigned>(e - b), sizeof(RTCRayHit));
        for (std::ptrdiff_t i = b; i < e; ++i) {
          const RTCRayHit& r = rh[static_cast<std::size_t>(i - b)];
          const auto o = static_cast<std::size_t>(i);
          t_hit[o] = r.ray.tfar;
          prim[o] = r.hit.primID;
          uv[2 * o] = r.hit.u;
          uv[2 * o + 1] = r.hit.v;
          hits += r.hit.geomID != RTC_INVALID_GEOMETRY_ID ? 1 : 0;
        }
      }
    }
    return hits;
  }
};

void row(const char* mesh, std::size_t faces, int res, const char* mode, std::size_t rays,
         double hit_fraction, double seconds, double baseline) {
  std::printf("| %-15s | %9zu | %5d² | %-15s | %9zu | %5.1f | %8.4f | %8.2f | %5.2f |\n", mesh,
              faces, res, mode, rays, 100.0 * hit_fraction, seconds,
              static_cast<double>(rays) / std::max(seconds, 1e-9) * 1e-6, seconds / baseline);
}

// A row that casts no rays (the allocation alone): rays, hit % and M rays/s are not applicable.
void row_no_rays(const char* mesh, std::size_t faces, int res, const char* mode, double seconds,
                 double baseline) {
  std::printf("| %-15s | %9zu | %5d² | %-15s | %9s | %5s | %8.4f | %8s | %5.2f |\n", mesh, faces,
              res, mode, "-", "-", seconds, "-", seconds / baseline);
}

}  // namespace

int main(int argc, char** argv) {
  const int runs = argc > 1 ? std::max(1, std::atoi(argv[1])) : 5;
  std::printf("bench_render: best of %d runs, %d OpenMP threads\n\n", runs, omp_get_max_threads());

  struct Case {
    const char* name;
    e3d::Mesh mesh;
  };
  std::vector<Case> cases;
  {
    e3d::Mesh spot = e3d::read_mesh(E3D_EXAMPLES_DIR "/spot/spot.obj");
    e3d::normalize_mesh(spot);
    cases.push_back({"spot", std::move(spot)});
  }
  cases.push_back({"textured sphere", textured(e3d::make_icosphere(5), 1024)});
  cases.push_back({"icosphere(8)", textured(e3d::make_icosphere(8), 1024)});

  std::printf(
      "| mesh            |     faces |  res   | mode            |      rays | hit %% |  seconds "
      "| M rays/s | ratio |\n");
  std::printf(
      "|-----------------|-----------|--------|-----------------|-----------|-------|----------"
      "|----------|-------|\n");
  for (const Case& c : cases) {
    auto t0 = Clock::now();
    const e3d::MeshRenderer renderer(c.mesh);
    const double build = std::chrono::duration<double>(Clock::now() - t0).count();
    const EmbreeBaseline embree(c.mesh);

    open3d::t::geometry::RaycastingScene o3d_scene;
    {
      namespace o3c = open3d::core;
      o3c::Tensor v({static_cast<std::int64_t>(c.mesh.positions.size()), 3}, o3c::Float32);
      std::copy_n(c.mesh.positions.data()->data(), 3 * c.mesh.positions.size(),
                  v.GetDataPtr<float>());
      o3c::Tensor t({static_cast<std::int64_t>(c.mesh.faces.size()), 3}, o3c::UInt32);
      auto* tp = t.GetDataPtr<std::uint32_t>();
      for (std::size_t f = 0; f < c.mesh.faces.size(); ++f) {
        for (int k = 0; k < 3; ++k)
          tp[3 * f + static_cast<std::size_t>(k)] = static_cast<std::uint32_t>(c.mesh.faces[f][k]);
      }
      o3d_scene.AddTriangles(v, t);
    }

    const std::size_t faces = c.mesh.faces.size();
    for (int res : {256, 512, 1024, 2048}) {
      const e3d::Camera camera = e3d::fit_camera(c.mesh, 30.0, 20.0, res, res);
      const std::size_t n = static_cast<std::size_t>(res) * static_cast<std::size_t>(res);
      const std::vector<float> rays = make_rays(camera);

      open3d::core::Tensor o3d_rays({static_cast<std::int64_t>(n), 6}, open3d::core::Float32);
      std::copy(rays.begin(), rays.end(), o3d_rays.GetDataPtr<float>());
      std::size_t o3d_hits = 0;
      auto o3d_cast = [&] {
        auto result = o3d_scene.CastRays(o3d_rays);
        const float* t = result.at("t_hit").GetDataPtr<float>();
        o3d_hits = static_cast<std::size_t>(
            std::count_if(t, t + n, [](float v) { return std::isfinite(v); }));
      };
      o3d_cast();
      const double o3d = best_of(runs, o3d_cast);

      std::vector<float> t_hit(n);
      std::vector<unsigned> prim(n);
      std::vector<float> uv(2 * n);
      std::size_t hits = embree.cast(rays, t_hit, prim, uv);  // also warms the outputs
      const double base = best_of(runs, [&] { hits = embree.cast(rays, t_hit, prim, uv); });

      const double alloc = best_of(runs, [&] {
        e3d::GBuffer g;
#pragma omp parallel for schedule(dynamic, 1)
        for (int layer = 0; layer < 8; ++layer) {
          switch (layer) {
            case 0:
              g.color = e3d::Image(res, res, 4, 1.0f);
              break;
            case 1:
              g.barycentric = e3d::Image(res, res, 3, 0.0f);
              break;
            case 2:
              g.position = e3d::Image(res, res, 3, 0.0f);
              break;
            case 3:
              g.normal = e3d::Image(res, res, 3, 0.0f);
              break;
            case 4:
              g.depth = e3d::Image(res, res, 1, 0.0f);
              break;
            case 5:
              g.foreground = e3d::Image(res, res, 1, 0.0f);
              break;
            case 6:
              g.cosine = e3d::Image(res, res, 1, 0.0f);
              break;
            default:
              g.face_id.assign(n, -1);
              break;
          }
        }
      });

      double covered = 0.0;
      {
        const e3d::GBuffer g = renderer.render(camera);
        for (float f : g.foreground.data()) covered += f;
      }
      const double gb = best_of(runs, [&] { (void)renderer.render(camera); });
      e3d::GBuffer reused = renderer.render(camera);
      const double gb_reused = best_of(runs, [&] { renderer.render(camera, reused); });
      const double ss =
          best_of(runs, [&] { (void)renderer.render(camera, {.supersample = true}); });

      const double nn = static_cast<double>(n);
      row(c.name, faces, res, "open3d CastRays", n, static_cast<double>(o3d_hits) / nn, o3d, base);
      row(c.name, faces, res, "embree 1M rows", n, static_cast<double>(hits) / nn, base, base);
      row_no_rays(c.name, faces, res, "layers alloc", alloc, base);
      row(c.name, faces, res, "gbuffer", n, covered / nn, gb, base);
      row(c.name, faces, res, "gbuffer reused", n, covered / nn, gb_reused, base);
      row(c.name, faces, res, "gbuffer ss2x2", 5 * n, covered / nn, ss, base);
    }
    std::printf("| %-15s | %9zu | MeshRenderer build (BVH + shading records): %.3f s |\n", c.name,
                faces, build);
  }
  return 0;
}
