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
  int resolution = 4096;     // square texture for bake_texture
  int padding_passes = 100;  // 8-neighbour dilation passes into uncovered texels
  bool fill_unseen = true;   // fill texels the source gives no colour (else leave them as is)
  int threads = 0;           // OpenMP threads (0: all)
};

struct BakeStats {
  std::int64_t covered_texels = 0;  // texels covered by some UV triangle (see bake_texture)
  std::int64_t unseen_texels = 0;   // covered texels the source had no colour for (then filled)
  double seconds = 0.0;             // wall time of the call, and of its phases:
  double seconds_raster = 0.0;      // rasterization and source.colors()
  double seconds_fill = 0.0;        // filling unseen texels
  double seconds_pad = 0.0;         // padding
};

// Bakes `source` into one RGBA texture (resolution² × 4, straight alpha) over `mesh`'s UVs
// (uvs/uv_faces, glTF convention of core/mesh.hpp: texel (x, y) has its centre at
// ((x + 0.5)/R, (y + 0.5)/R)).
//
// Coverage: a texel is covered by a UV triangle when its centre lies within half a texel of it
// (so that the texels a chart's border cuts, which bilinear lookups inside the chart read, get
// colours of their own); its surface point is the barycentric interpolation of the face's
// positions at the closest point of the triangle (barycentrics clamped), its normal the
// interpolated corner normal (the mesh's own normals if any, else smooth vertex normals),
// normalized. Where several triangles reach a texel the nearest wins, ties to the lower face index.
// UVs outside [0, 1] are not wrapped here (an atlas is inside): those texels are dropped.
// Colour: source.colors() on each block of 16 texel rows, blocks spread over OpenMP threads (the
// source must be thread-safe, as SurfaceColorSource requires); a texel is seen when the source's
// alpha > 0, and then gets its RGB and alpha 1.
//
// Unseen texels (fill_unseen): (1) 8-neighbour dilation inside the covered region, each texel the
// mean of its already coloured neighbours, until the region is full; (2) covered regions with no
// seen texel at all (a chart no view saw): each face takes the mean colour of the nearest face,
// in edge hops over the mesh (vertices welded by coordinates), that has seen texels; (3) anything
// left, the nearest coloured texel of the image (Euclidean); grey 0.5 if the source saw nothing.
// Never black. With fill_unseen off, unseen texels keep alpha 0 and RGB 0.
// Padding: padding_passes 8-neighbour dilation passes into uncovered texels (fill_and_pad).
// Result: alpha 1 on covered and padded texels; other texels (0, 0, 0, 0). Deterministic: the
// same for any thread count.
//
// Memory: the texture (16·R² bytes), a coverage mask (4·R²) and 1 byte per texel during the fills
// (9·R² more while the nearest-anywhere fill runs); at R = 4096 about 350 MB (500 MB). Throws
// InputError for a mesh without UVs or faces, indices out of range, NaN/inf positions or UVs, a
// resolution outside 1…16384 (Image::kMaxPixels) or negative passes / threads.
[[nodiscard]] Image bake_texture(const Mesh& mesh, const SurfaceColorSource& source,
                                 const BakeOptions& options = {}, BakeStats* stats = nullptr);

// Keep-input-UVs: bakes `source` into `mesh`'s own UV layout and materials. Each material that
// faces use is re-baked from those faces (as bake_texture, at the size of its texture, or at
// options.resolution² for an untextured material, which then gets texture_name "<name>_baked"),
// with the material's wrap modes mapping UVs outside [0, 1] to texels (texel = wrap(x), as the
// renderer samples them; where several tiles reach a texel the nearest triangle wins).
// The renderer shows texel × base_color_factor and the source gives that product, so the factor
// is divided out of RGB (clamped to [0, 1]; 0 where the factor is 0) and kept as it is. An RGBA
// texture keeps its own alpha channel (transparency, not something the views saw); grey and RGB
// textures become RGB. Returns a copy of `mesh` whose positions, faces, uvs, uv_faces, normals,
// normal_faces, face_materials and materials' other fields are untouched (byte-identical); only
// base-colour textures are replaced (new Images; a texture shared by two materials becomes two).
// A mesh without materials gets one, "baked".
// With a residual source (render/surface_color.hpp) the texture keeps its texels and the source's
// change is added: texel + Δ / factor (clamped to [0, 1]; an untextured material counts as a white
// texture); Δ is baked like a colour, its unseen texels filled from the seen ones as above (so a
// surface no view saw takes the change of the surfaces around it, as the colour bake would take
// their colour) and 0 where the source saw nothing of a texture, and the padding passes carry it
// into the gutter. A residual of 0 everywhere returns every texture's colour channels bit for
// bit. Throws InputError as bake_texture does, for a
// material index out of range, and for UVs that tile a texture more than 64 times over.
[[nodiscard]] Mesh bake_into_input_uvs(const Mesh& mesh, const SurfaceColorSource& source,
                                       const BakeOptions& options = {}, BakeStats* stats = nullptr);

// In place on an H×W×4 straight-alpha image, with `covered` H×W×1. A texel is coloured when its
// alpha > 0. (1) Texels where covered > 0.5 and alpha == 0 are filled by 8-neighbour dilation
// restricted to the covered texels (each the mean RGB of its coloured neighbours, alpha 1) until
// nothing changes, so they take colours from their own connected covered region; (2) those left
// (regions with no coloured texel) take the RGB of the nearest coloured texel anywhere (grey 0.5
// if there is none); (3) `passes` dilation passes into the uncovered texels with alpha 0.
// Only the moving front is visited: the cost is about the number of texels filled.
// Throws InputError for shapes other than these, or passes < 0.
void fill_and_pad(Image& rgba, const Image& covered, int passes);

}  // namespace e3d
