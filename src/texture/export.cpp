#include "texture/export.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <string>
#include <utility>

#include "core/error.hpp"
#include "core/mesh_check.hpp"
#include "geometry/simplify.hpp"

namespace e3d {
namespace {

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// Positions and faces (and the mesh's own normals, whose creases the simplifier keeps): the
// export builds its own UVs and material, so the input's are dropped before decimating.
Mesh bare_geometry(const Mesh& mesh) {
  Mesh bare;
  bare.positions = mesh.positions;
  bare.faces = mesh.faces;
  if (mesh.has_normals()) {
    bare.normals = mesh.normals;
    bare.normal_faces = mesh.normal_faces;
  }
  sanitize_mesh(bare, "make_export_mesh input");
  return bare;
}

// meshopt may stop a little above its target: retry from the input with the target lowered by
// the overshoot, a few times.
Mesh decimate(const Mesh& mesh, std::int64_t export_faces) {
  const auto faces = static_cast<double>(mesh.faces.size());
  double fraction = static_cast<double>(export_faces) / faces;
  Mesh out;
  for (int attempt = 0; attempt < 4; ++attempt) {
    SimplifyOptions options;
    options.face_fraction = std::clamp(fraction, 1.0 / faces, 1.0);
    options.refit_uvs = false;  // no UVs yet
    out = simplify_mesh(mesh, options);
    if (static_cast<std::int64_t>(out.faces.size()) <= export_faces) return out;
    fraction *= 0.98 * static_cast<double>(export_faces) / static_cast<double>(out.faces.size());
  }
  spdlog::warn("make_export_mesh: decimation stopped at {} faces, above the {} asked for",
               out.faces.size(), export_faces);
  return out;
}

}  // namespace

Mesh make_export_mesh(const Mesh& mesh, const SurfaceColorSource& source,
                      const Similarity& to_original, const ExportOptions& options,
                      ExportStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  if (options.export_faces < 1) {
    throw InputError("make_export_mesh: export_faces must be ≥ 1, got " +
                     std::to_string(options.export_faces));
  }
  if (!(to_original.scale > 0.0f) || !std::isfinite(to_original.scale) ||
      !to_original.translation.allFinite()) {
    throw InputError(
        "make_export_mesh: the transform to the original frame needs a finite "
        "positive scale and a finite translation");
  }
  if (mesh.faces.empty()) throw InputError("make_export_mesh: the mesh has no faces");
  // Checked here as bake_texture would, so that bad options fail before the decimation and atlas.
  const int r = options.bake.resolution;
  if (r <= 0 || static_cast<double>(r) * r > static_cast<double>(Image::kMaxPixels)) {
    throw InputError("make_export_mesh: texture resolution " + std::to_string(r) +
                     " is outside 1 … 16384");
  }
  if (options.bake.padding_passes < 0 || options.bake.threads < 0) {
    throw InputError("make_export_mesh: padding_passes and threads must be ≥ 0");
  }
  ExportStats s;

  Mesh geometry = bare_geometry(mesh);
  const auto t_decimate = std::chrono::steady_clock::now();
  const auto step = [&](const char* name) {
    if (options.step_started) options.step_started(name);
  };
  if (static_cast<std::int64_t>(geometry.faces.size()) > options.export_faces) {
    step("decimate");
    geometry = decimate(geometry, options.export_faces);
  }
  s.seconds_decimate = seconds_since(t_decimate);
  if (!geometry.has_normals()) compute_vertex_normals(geometry);

  // The atlas's gutter is counted in texels of the texture it is baked into.
  AtlasOptions atlas_options = options.atlas;
  if (atlas_options.resolution != options.bake.resolution) {
    spdlog::debug("make_export_mesh: atlas resolution {} set to the bake resolution {}",
                  atlas_options.resolution, options.bake.resolution);
    atlas_options.resolution = options.bake.resolution;
  }
  step("atlas");
  const Atlas atlas = build_atlas(geometry, atlas_options);
  Mesh out = with_atlas(geometry, atlas);
  s.atlas = atlas.stats;

  step("bake");
  const Image rgba = bake_texture(out, source, options.bake, &s.bake);
  // Opaque RGB: texels beyond the padding are never sampled, and an alpha channel would make the
  // GLB writer declare the material translucent (alphaMode BLEND).
  Material material;
  material.name = "baked";
  material.texture_name = "baked_texture";
  material.base_color_texture = std::make_shared<const Image>(convert_channels(rgba, 3));
  // The atlas lies inside [0, 1]: clamping keeps bilinear lookups at the border from wrapping
  // onto the opposite side.
  material.wrap_u = material.wrap_v = WrapMode::kClamp;
  out.materials = {std::move(material)};
  out.face_materials.clear();
  out.colors.clear();

  // Back to the input's frame; normals are unchanged by a uniform positive scale.
  apply_similarity(out, to_original);
  s.faces = static_cast<std::int64_t>(out.faces.size());
  s.seconds_total = seconds_since(start);
  if (stats != nullptr) *stats = s;
  return out;
}

}  // namespace e3d
