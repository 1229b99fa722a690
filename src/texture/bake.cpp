#include "texture/bake.hpp"

#include <omp.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <deque>
#include <exception>
#include <limits>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "core/error.hpp"
#include "render/texture_sample.hpp"
#include "texture/bake_detail.hpp"

namespace e3d {
namespace {

using bake_detail::BakeTarget;
using bake_detail::CornerNormals;
using bake_detail::dilate;
using bake_detail::fill_anywhere;
using bake_detail::fill_from_faces;
using bake_detail::fill_targets;
using bake_detail::rasterize_and_color;
using bake_detail::RasterResult;
using bake_detail::TexelWrap;

void check_mesh(const Mesh& mesh, const char* what) {
  if (mesh.faces.empty()) {
    throw InputError(std::string(what) + ": the mesh has no faces; nothing to bake");
  }
  if (!mesh.has_uvs()) {
    throw InputError(std::string(what) +
                     ": the mesh has no UVs (uv_faces is empty); build an atlas first "
                     "(texture/atlas.hpp) or bake into a new atlas with make_export_mesh");
  }
  if (mesh.uv_faces.size() != mesh.faces.size()) {
    throw InputError(std::string(what) + ": uv_faces has " + std::to_string(mesh.uv_faces.size()) +
                     " entries for " + std::to_string(mesh.faces.size()) + " faces");
  }
  const auto in_range = [](const Eigen::Vector3i& f, std::size_t n) {
    return f.minCoeff() >= 0 && static_cast<std::size_t>(f.maxCoeff()) < n;
  };
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    if (!in_range(mesh.faces[f], mesh.positions.size()) ||
        !in_range(mesh.uv_faces[f], mesh.uvs.size())) {
      throw InputError(std::string(what) + ": face " + std::to_string(f) +
                       " has a position or UV index out of range");
    }
  }
  if (mesh.has_normals()) {
    if (mesh.normal_faces.size() != mesh.faces.size()) {
      throw InputError(std::string(what) + ": normal_faces and faces differ in size");
    }
    for (const auto& f : mesh.normal_faces) {
      if (!in_range(f, mesh.normals.size())) {
        throw InputError(std::string(what) + ": a normal index is out of range");
      }
    }
  }
  if (!mesh.face_materials.empty() && mesh.face_materials.size() != mesh.faces.size()) {
    throw InputError(std::string(what) + ": face_materials and faces differ in size");
  }
  for (const auto& p : mesh.positions) {
    if (!p.allFinite()) throw InputError(std::string(what) + ": a position is NaN or infinite");
  }
  for (const auto& t : mesh.uvs) {
    if (!t.allFinite()) throw InputError(std::string(what) + ": a UV is NaN or infinite");
  }
}

void check_options(const BakeOptions& options, const char* what) {
  if (options.resolution <= 0 || static_cast<double>(options.resolution) * options.resolution >
                                     static_cast<double>(Image::kMaxPixels)) {
    throw InputError(std::string(what) + ": texture resolution " +
                     std::to_string(options.resolution) + " is outside 1 … 16384");
  }
  if (options.padding_passes < 0) {
    throw InputError(std::string(what) + ": padding_passes must be ≥ 0, got " +
                     std::to_string(options.padding_passes));
  }
  if (options.threads < 0) {
    throw InputError(std::string(what) + ": threads must be ≥ 0 (0: all)");
  }
}

CornerNormals corner_normals(const Mesh& mesh) {
  if (mesh.has_normals()) return {mesh.normals, mesh.normal_faces};
  Mesh bare;
  bare.positions = mesh.positions;
  bare.faces = mesh.faces;
  compute_vertex_normals(bare);
  return {std::move(bare.normals), std::move(bare.normal_faces)};
}

// A residual bake's texel (bake.hpp): the own texel (white for an untextured material; a grey
// texture's one channel for all three) plus the change the source saw there, divided by the
// factor the renderer multiplies it with; the own texel bit for bit where the source saw none
// (alpha 0) or the factor is 0.
void own_plus_change(const Image* own, int y, int x, const float change[4],
                     const Eigen::Vector4f& factor, float out[3]) {
  for (int c = 0; c < 3; ++c) {
    out[c] = own == nullptr ? 1.0f : own->at(y, x, own->channels() >= 3 ? c : 0);
    const float k = factor[c];
    if (change[3] > 0.0f && k > 1e-6f) out[c] = std::clamp(out[c] + change[c] / k, 0.0f, 1.0f);
  }
}

// The whole bake of one target: rasterize and colour, fill the unseen texels (in-region dilation,
// then mesh adjacency, then nearest anywhere, `none` where the source saw nothing), pad.
Image bake_target(const Mesh& mesh, const CornerNormals& normals, const BakeTarget& target,
                  const SurfaceColorSource& source, const BakeOptions& options, BakeStats& stats,
                  float none = 0.5f) {
  const auto t0 = std::chrono::steady_clock::now();
  RasterResult r = rasterize_and_color(mesh, normals, target, source, options.threads);
  stats.covered_texels += r.covered_texels;
  stats.unseen_texels += static_cast<std::int64_t>(r.unseen_texel.size());
  const auto t1 = std::chrono::steady_clock::now();
  if (options.fill_unseen && !r.unseen_texel.empty()) {
    dilate(r.rgba, fill_targets(r.rgba, r.covered, true), -1, options.threads);
    fill_from_faces(mesh, target, r);
    fill_anywhere(r.rgba, r.covered, none);
  }
  const auto t2 = std::chrono::steady_clock::now();
  dilate(r.rgba, fill_targets(r.rgba, r.covered, false), options.padding_passes, options.threads);
  const auto t3 = std::chrono::steady_clock::now();
  const auto sec = [](auto a, auto b) { return std::chrono::duration<double>(b - a).count(); };
  stats.seconds_raster += sec(t0, t1);
  stats.seconds_fill += sec(t1, t2);
  stats.seconds_pad += sec(t2, t3);
  return std::move(r.rgba);
}

}  // namespace

void fill_and_pad(Image& rgba, const Image& covered, int passes) {
  if (rgba.channels() != 4 || rgba.empty()) {
    throw InputError("fill_and_pad: expected a non-empty RGBA image, got " +
                     std::to_string(rgba.channels()) + " channels");
  }
  if (covered.height() != rgba.height() || covered.width() != rgba.width() ||
      covered.channels() != 1) {
    throw InputError("fill_and_pad: the coverage mask must be " + std::to_string(rgba.height()) +
                     "×" + std::to_string(rgba.width()) + "×1");
  }
  if (passes < 0) throw InputError("fill_and_pad: passes must be ≥ 0");
  dilate(rgba, fill_targets(rgba, covered, true), -1, 0);
  fill_anywhere(rgba, covered);
  dilate(rgba, fill_targets(rgba, covered, false), passes, 0);
}

Image bake_texture(const Mesh& mesh, const SurfaceColorSource& source, const BakeOptions& options,
                   BakeStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  check_options(options, "bake_texture");
  check_mesh(mesh, "bake_texture");
  BakeTarget target;
  target.width = target.height = options.resolution;
  target.faces.resize(mesh.faces.size());
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) target.faces[f] = static_cast<int>(f);
  BakeStats s;
  Image out = bake_target(mesh, corner_normals(mesh), target, source, options, s);
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (stats != nullptr) *stats = s;
  return out;
}

Mesh bake_into_input_uvs(const Mesh& mesh, const SurfaceColorSource& source,
                         const BakeOptions& options, BakeStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  check_options(options, "bake_into_input_uvs");
  check_mesh(mesh, "bake_into_input_uvs");
  Mesh out = mesh;
  if (out.materials.empty()) {
    out.materials.emplace_back();
    out.materials.back().name = "baked";
  }
  std::vector<std::vector<int>> faces_of(out.materials.size());
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    const int m = mesh.material_of(f);
    if (m < 0 || static_cast<std::size_t>(m) >= out.materials.size()) {
      throw InputError("bake_into_input_uvs: face " + std::to_string(f) + " uses material " +
                       std::to_string(m) + " of " + std::to_string(out.materials.size()));
    }
    faces_of[static_cast<std::size_t>(m)].push_back(static_cast<int>(f));
  }
  const CornerNormals normals = corner_normals(mesh);
  // A residual source's change is baked like a colour (its unseen texels filled from the seen
  // ones around them, 0 where the source saw nothing) and added to the texels below.
  const bool residual = source.residual();
  BakeStats s;
  for (std::size_t m = 0; m < out.materials.size(); ++m) {
    if (faces_of[m].empty()) continue;
    Material& material = out.materials[m];
    const Image* old = material.base_color_texture.get();
    if (old != nullptr && old->empty()) old = nullptr;  // an empty texture counts as none
    BakeTarget target;
    target.width = old != nullptr ? old->width() : options.resolution;
    target.height = old != nullptr ? old->height() : options.resolution;
    target.wrap = {true, material.wrap_u, material.wrap_v};
    target.faces = std::move(faces_of[m]);
    const Image baked =
        bake_target(mesh, normals, target, source, options, s, residual ? 0.0f : 0.5f);

    // The renderer shows texel × factor, and the source gives that product: divide the factor
    // out so that the material (kept as it is) shows the baked colour. Colour only: an RGBA
    // texture keeps its own alpha, which is transparency and not what the views saw.
    const int channels = old != nullptr && old->channels() == 4 ? 4 : 3;
    auto texture = std::make_shared<Image>(target.height, target.width, channels, 1.0f);
    for (int y = 0; y < target.height; ++y) {
      for (int x = 0; x < target.width; ++x) {
        const float* b = baked.pixel(y, x);
        float* t = texture->pixel(y, x);
        if (residual) {
          own_plus_change(old, y, x, b, material.base_color_factor, t);
        } else {
          for (int c = 0; c < 3; ++c) {
            const float k = material.base_color_factor[c];
            t[c] = k > 1e-6f ? std::clamp(b[c] / k, 0.0f, 1.0f) : 0.0f;
          }
        }
        if (channels == 4) t[3] = old->at(y, x, 3);
      }
    }
    if (old == nullptr && material.texture_name.empty()) {
      material.texture_name =
          (material.name.empty() ? std::string("material") : material.name) + "_baked";
    }
    material.base_color_texture = std::move(texture);
  }
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (stats != nullptr) *stats = s;
  return out;
}
}  // namespace e3d
