#pragma once
// `elevate3d unwrap` (issue 18): a new UV atlas for a textured mesh, optionally decimated first,
// with the input's look (textures, base-colour factors, vertex colours) baked onto it — the
// standalone form of the refine's export for users whose xatlas runs take hours.
//
//   1. a copy of the input, normalized (core/transform.hpp normalize_mesh) so that the steps see
//      the unit box whatever the file's units;
//   2. MeshColorSource over that copy (texture/mesh_color.hpp): each texel takes the colour of
//      its closest point on the input's surface;
//   3. make_export_mesh (texture/export.hpp): decimation to `faces` (when set and below the
//      input's count), our atlas at texture_size with `gutter`, the bake (unseen texels filled,
//      padded), one material "baked" (opaque RGB, clamp), back in the input's frame.
// Transparency (texture or factor alpha) is not carried: the result is opaque.

#include <cstdint>
#include <functional>
#include <string>

#include "core/mesh.hpp"
#include "texture/export.hpp"

namespace e3d {

struct UnwrapOptions {
  std::int64_t faces = 0;   // decimate to at most this many faces; 0 keeps them all
  int texture_size = 4096;  // square baked texture, 16..16384
  int gutter = 4;           // texels between charts
  int padding_passes = 100;
  // Called as each step starts: "index" (the closest-point scene over the input), then
  // make_export_mesh's "decimate" (when it decimates), "atlas", "bake".
  std::function<void(const std::string& step)> step_started{};
};

struct UnwrapStats {
  std::int64_t faces_in = 0;
  double seconds_index = 0.0;  // normalizing and the closest-point scene
  ExportStats export_stats;    // faces out, atlas and bake statistics and times
  double seconds_total = 0.0;
};

// Throws InputError for a mesh without faces, faces < 0, a texture size outside 16..16384, a
// negative gutter or padding, and whatever make_export_mesh throws (the atlas refuses meshes above
// AtlasOptions::max_faces, 5M faces: decimate them with `faces`).
[[nodiscard]] Mesh unwrap_mesh(const Mesh& input, const UnwrapOptions& options = {},
                               UnwrapStats* stats = nullptr);

}  // namespace e3d
