#pragma once
// Internal to the texture bake (texture/bake.hpp): the types its three parts share and their
// entry points. bake_raster.cpp rasterizes a target's UV triangles and colours the covered texels
// from the source; bake_fill.cpp gives unseen texels a colour (in-region dilation, mesh
// adjacency, nearest anywhere) and pads the gutter; bake.cpp checks the input and drives both.

#include <omp.h>

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/image.hpp"
#include "core/mesh.hpp"
#include "texture/bake.hpp"

namespace e3d::bake_detail {

inline int thread_count(int threads) { return threads > 0 ? threads : omp_get_max_threads(); }

// Where a texel coordinate outside the image goes: wrapped by a material's wrap mode, or dropped
// (a baked atlas lies inside [0, 1]).
struct TexelWrap {
  bool wrap = false;
  WrapMode u = WrapMode::kClamp;
  WrapMode v = WrapMode::kClamp;
};

// The texture being baked: its size, wrap, and the faces drawn into it.
struct BakeTarget {
  int width = 0;
  int height = 0;
  TexelWrap wrap;
  std::vector<int> faces;  // mesh faces to rasterize, ascending
};

// One normal per face corner: the mesh's own, or smooth vertex normals.
struct CornerNormals {
  std::vector<Eigen::Vector3f> normals;
  std::vector<Eigen::Vector3i> faces;
};

// What the rasterization pass leaves for the fills.
struct RasterResult {
  Image rgba;     // H×W×4: source colour with alpha 1 where seen, 0 elsewhere
  Image covered;  // H×W×1: 1 on covered texels
  std::vector<std::int64_t> unseen_texel;   // covered texels the source gave no colour
  std::vector<int> unseen_face;             // their face
  std::vector<Eigen::Vector4d> face_color;  // per mesh face: Σ rgb of its seen texels, count
  std::int64_t covered_texels = 0;
};

// Rasterizes the target's faces (texel centres within 0.5 texel of a UV triangle, barycentrics
// clamped to it; where several triangles reach a texel the nearest wins, then the lowest face
// index), then colours every covered texel by the source at its surface point and normal.
RasterResult rasterize_and_color(const Mesh& mesh, const CornerNormals& normals,
                                 const BakeTarget& target, const SurfaceColorSource& source,
                                 int threads);

// 8-neighbour dilation into texels with target[i] != 0 and alpha 0, up to `passes` passes
// (negative: until nothing changes); returns the texels filled. See bake_fill.cpp.
std::int64_t dilate(Image& rgba, std::vector<std::uint8_t> target, int passes, int threads);

// The dilation targets: covered texels (inside) or uncovered ones (!inside, the gutter).
std::vector<std::uint8_t> fill_targets(const Image& rgba, const Image& covered, bool inside);

// Covered texels still without colour take the colour of the nearest coloured texel anywhere,
// `none` (RGB) where nothing has one: grey 0.5 for a colour, 0 for a residual's change.
void fill_anywhere(Image& rgba, const Image& covered, float none = 0.5f);

// Faces without a seen texel take the mean colour of the nearest face (in edge hops) with one.
void fill_from_faces(const Mesh& mesh, const BakeTarget& target, RasterResult& r);

}  // namespace e3d::bake_detail
