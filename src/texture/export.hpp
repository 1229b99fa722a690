#pragma once
// Export of the refined model (DESIGN.md section 7; issue 5): decimate, atlas, bake, pad, write
// GLB (base-colour texture, sRGB) and OBJ + MTL + PNG in the input's original frame.

#include <filesystem>
#include <optional>

#include "core/mesh.hpp"
#include "core/transform.hpp"
#include "render/surface_color.hpp"
#include "texture/atlas.hpp"
#include "texture/bake.hpp"

namespace e3d {

struct ExportOptions {
  std::int64_t export_faces = 100'000;  // decimate to at most this many faces (authors: 100k)
  AtlasOptions atlas{};
  BakeOptions bake{};
};

struct ExportStats {
  std::int64_t faces = 0;
  AtlasStats atlas;
  BakeStats bake;
  double seconds_decimate = 0.0, seconds_total = 0.0;
};

// `mesh` in the normalized frame, coloured by `source`. Returns the textured mesh in the frame of
// `to_original` (the inverse of the input's normalization) — decimated, atlas UVs, one material
// with the baked texture.
[[nodiscard]] Mesh make_export_mesh(const Mesh& mesh, const SurfaceColorSource& source,
                                    const Similarity& to_original,
                                    const ExportOptions& options = {},
                                    ExportStats* stats = nullptr);

}  // namespace e3d
