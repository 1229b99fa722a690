// One tile of the G-buffer renderer (render/gbuffer_detail.hpp): primary rays cast as 4 × 4
// packets, hits shaded into every layer, optionally 2 × 2 supersampled colour.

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

namespace e3d {

namespace {

using gbuffer_detail::ColorSource;
using gbuffer_detail::kBackground;
using gbuffer_detail::kInf;
using gbuffer_detail::kPacket;
using gbuffer_detail::kTile;
using gbuffer_detail::Packet;
using gbuffer_detail::RayFrame;

// The hits of one tile whose colour comes from a SurfaceColorSource: gathered while the tile is
// cast, coloured by one colors() call (a virtual call per pixel would cost more than the lookup of
// a textured mesh), then written out. `pixel` is the tile-local index (y − y0)·kTile + (x − x0).
// With a fallback (RenderOptions::surface_color_over_texture on a mesh with UVs, or a residual
// source on any mesh), each hit also carries the mesh's own colour, which it keeps where the
// source has none (alpha 0); a residual source's colour is added to it.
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
    if (source.residual()) {
      // own + change where the source has one (surface_color.hpp), the own colour bit for bit
      // where it has none.
      for (std::size_t i = 0; i < fallback.size(); ++i) {
        Eigen::Vector4f c = fallback[i];
        if (colors[i][3] > 0.0f) {
          for (int k = 0; k < 3; ++k) c[k] = std::clamp(c[k] + colors[i][k], 0.0f, 1.0f);
        }
        colors[i] = c;
      }
      return;
    }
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

}  // namespace e3d
