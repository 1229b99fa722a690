#include "render/gbuffer.hpp"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <mutex>
#include <numbers>
#include <optional>
#include <string>

#include "core/error.hpp"
#include "render/gbuffer_detail.hpp"
#include "render/texture_sample.hpp"

namespace e3d {

namespace {

using gbuffer_detail::kInf;
using gbuffer_detail::kTile;
using gbuffer_detail::RayFrame;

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
  // A residual source always needs the mesh's own colour (surface_color.hpp).
  const bool residual = options.surface_color != nullptr && options.surface_color->residual();
  const SurfaceColorSource* source =
      impl_->has_uvs && !options.surface_color_over_texture && !residual ? nullptr
                                                                         : options.surface_color;
  const bool over_texture = source != nullptr && (impl_->has_uvs || residual);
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
Image face_normal_image(const GBuffer& g, const Mesh& mesh) {
  Image out(g.normal.height(), g.normal.width(), 3, 0.0f);
  const Eigen::Matrix3d r = view_rotation(g.camera);
  const float* shading = g.normal.data().data();
  float* o = out.data().data();
  for (std::size_t i = 0; i < g.face_id.size(); ++i) {
    const std::int32_t f = g.face_id[i];
    if (f < 0) continue;
    Eigen::Vector3d n = r * face_normal(mesh, static_cast<std::size_t>(f)).cast<double>();
    const Eigen::Vector3d s(shading[3 * i], shading[3 * i + 1], shading[3 * i + 2]);
    if (n.dot(s) < 0.0) n = -n;
    for (int c = 0; c < 3; ++c) o[3 * i + c] = static_cast<float>(n[c]);
  }
  return out;
}

Image crease_limited_normal_image(const GBuffer& g, const Mesh& mesh, double crease_deg) {
  if (!std::isfinite(crease_deg) || crease_deg < 0.0 || crease_deg > 180.0) {
    throw InputError("crease angle must be within [0, 180] degrees, got " +
                     std::to_string(crease_deg));
  }
  std::optional<Mesh> with_normals;
  if (!mesh.has_normals()) {
    with_normals.emplace(mesh);
    compute_vertex_normals(*with_normals);
  }
  const Mesh& m = with_normals ? *with_normals : mesh;
  const double min_cos = std::cos(crease_deg * std::numbers::pi / 180.0);
  const double same_cos = std::cos(1e-3);  // 0.06°
  Image out(g.normal.height(), g.normal.width(), 3, 0.0f);
  const Eigen::Matrix3d r = view_rotation(g.camera);
  const float* shading = g.normal.data().data();
  const float* bary = g.barycentric.data().data();
  float* o = out.data().data();
  for (std::size_t i = 0; i < g.face_id.size(); ++i) {
    const std::int32_t f = g.face_id[i];
    if (f < 0) continue;
    const auto fi = static_cast<std::size_t>(f);
    Eigen::Vector3d face = face_normal(m, fi).cast<double>();
    const Eigen::Vector3i& nf = m.normal_faces[fi];
    Eigen::Vector3d corners[3];
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k) {
      corners[k] = m.normals[static_cast<std::size_t>(nf[k])].cast<double>();
      mean += corners[k];
    }
    if (face.dot(mean) < 0.0) face = -face;  // the side the corner normals face
    Eigen::Vector3d n = Eigen::Vector3d::Zero();
    int creases = 0;
    for (int k = 0; k < 3; ++k) {
      const double len = corners[k].norm();
      // A crease, or the face's own normal to within rounding: either way the face normal.
      const double c = len > 0.0 ? corners[k].dot(face) / len : -1.0;
      const bool crease = c < min_cos || c > same_cos;
      creases += crease;
      n += double{bary[3 * i + k]} * (crease ? face : corners[k] / len);
    }
    // Every corner a crease: face_normal_image's value, bit for bit (the residual against it is 0).
    n = creases == 3 || !(n.norm() > 0.0) ? Eigen::Vector3d(r * face_normal(m, fi).cast<double>())
                                          : Eigen::Vector3d(r * n.normalized());
    const Eigen::Vector3d s(shading[3 * i], shading[3 * i + 1], shading[3 * i + 2]);
    if (n.dot(s) < 0.0) n = -n;
    for (int c = 0; c < 3; ++c) o[3 * i + c] = static_cast<float>(n[c]);
  }
  return out;
}

}  // namespace e3d
