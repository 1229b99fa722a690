#pragma once
// Export of the refined model (DESIGN.md section 7; issue 5): decimate, atlas, bake, pad, write
// GLB (base-colour texture, sRGB) and OBJ + MTL + PNG in the input's original frame.

#include <filesystem>
#include <functional>
#include <optional>
#include <string>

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
  // Called as each step starts: "decimate" (only when the mesh is above export_faces), "atlas",
  // "bake"; for progress output.
  std::function<void(const std::string& step)> step_started{};
};

struct ExportStats {
  std::int64_t faces = 0;
  AtlasStats atlas;
  BakeStats bake;
  double seconds_decimate = 0.0, seconds_total = 0.0;
};

// `mesh` in the normalized frame, coloured by `source`. Returns the textured mesh in the frame of
// `to_original` (the inverse of the input's normalization):
//   1. positions and faces (and the mesh's own normals) only: its UVs, materials and colours are
//      dropped; sanitize_mesh drops degenerate faces;
//   2. decimated with simplify_mesh (geometry/simplify.hpp) when above export_faces, retried with
//      a lower target if meshopt stops above it (a warning if it still does);
//   3. smooth vertex normals where the mesh has none;
//   4. build_atlas with options.atlas, its resolution set to options.bake.resolution (the gutter
//      is counted in texels of the baked texture), and with_atlas;
//   5. bake_texture with options.bake (fill and padding included);
//   6. one material "baked": the texture as opaque RGB (so the GLB writer declares it OPAQUE),
//      wrap kClamp (the atlas is inside [0, 1]), factor 1; vertex colours dropped;
//   7. to_original applied to the positions (normals unchanged by a uniform positive scale).
// Write it with io/mesh_io.hpp write_mesh (.glb, or .obj + .mtl + PNG). Throws InputError for a
// mesh without faces, export_faces < 1, a to_original without a finite positive scale, bake
// options out of range, and whatever simplify_mesh, build_atlas and bake_texture throw.
[[nodiscard]] Mesh make_export_mesh(const Mesh& mesh, const SurfaceColorSource& source,
                                    const Similarity& to_original,
                                    const ExportOptions& options = {},
                                    ExportStats* stats = nullptr);

}  // namespace e3d
