#pragma once
// Baking the surface colour into a texture (DESIGN.md section 7; issue 5): for every texel
// covered by a UV triangle, its surface point and normal, coloured by a SurfaceColorSource (the
// ProjectionTexture); unseen texels filled from the nearest seen surface; colours dilated into
// the gutter so that mipmaps do not bleed background.

#include <cstdint>

#include "core/image.hpp"
#include "core/mesh.hpp"
#include "render/surface_color.hpp"

namespace e3d {

struct BakeOptions {
  int resolution = 4096;      // square texture for bake_texture
  int padding_passes = 100;   // 8-neighbour dilation passes into uncovered texels
  bool fill_unseen = true;    // fill texels the source gives no colour (else leave them as is)
  int threads = 0;            // OpenMP threads (0: all)
};

struct BakeStats {
  std::int64_t covered_texels = 0;  // texels inside some UV triangle
  std::int64_t unseen_texels = 0;   // covered texels the source had no colour for (then filled)
  double seconds = 0.0;
};

// Bakes `source` into one RGBA texture (resolution² × 4, straight alpha; alpha 1 on covered and
// padded texels) over `mesh`'s UVs (uvs/uv_faces; the mesh's own normals if any, else smooth
// vertex normals). UVs outside [0, 1] are not wrapped here (an atlas is inside). Throws InputError
// for a mesh without UVs or faces, or bad options.
[[nodiscard]] Image bake_texture(const Mesh& mesh, const SurfaceColorSource& source,
                                 const BakeOptions& options = {}, BakeStats* stats = nullptr);

// Keep-input-UVs: bakes `source` into `mesh`'s own UV layout and materials, each textured
// material's texture re-baked at its own size from the faces that use it (the material's wrap
// modes applied to UVs outside [0, 1]); untextured materials get a new texture of
// options.resolution. Returns a copy of `mesh` whose positions, faces, uvs, uv_faces, normals and
// materials' other fields are untouched (byte-identical), only base-colour textures replaced.
// Throws InputError for a mesh without UVs.
[[nodiscard]] Mesh bake_into_input_uvs(const Mesh& mesh, const SurfaceColorSource& source,
                                       const BakeOptions& options = {},
                                       BakeStats* stats = nullptr);

// Fills texels where `covered` > 0.5 and alpha == 0 from the nearest texel with alpha > 0 in the
// same connected covered region (then anywhere), and dilates into uncovered texels for `passes`
// 8-neighbour passes (mean of the set neighbours). In place on an RGBA image.
void fill_and_pad(Image& rgba, const Image& covered, int passes);

}  // namespace e3d
