#pragma once
// Texture lookup shared by the renderer and the bakers.
//
// Conventions (DESIGN.md section 2, Mesh in core/mesh.hpp): UVs are glTF's, u to the right and v
// DOWN, (0, 0) the top-left corner of texel (0, 0) = row 0 of the Image; texel (x, y) has its
// centre at ((x + 0.5)/W, (y + 0.5)/H). Texels are returned as stored (no sRGB decoding, no
// clamping).

#include <Eigen/Core>

#include "core/image.hpp"
#include "core/mesh.hpp"

namespace e3d {

// Maps a texel coordinate (may be outside [0, size)) into [0, size) by the wrap mode:
//   kRepeat  i mod size (glTF REPEAT)
//   kClamp   clamp(i, 0, size − 1) (glTF CLAMP_TO_EDGE)
//   kMirror  glTF MIRRORED_REPEAT: period 2·size, the second half reversed, so that
//            … 1 0 | 0 1 … size−1 | size−1 … 1 0 | 0 1 … (texel −1 is texel 0, texel size is
//            texel size − 1).
// Precondition: size > 0.
int wrap_texel(int i, int size, WrapMode mode);

// Bilinear lookup at glTF-convention UV (u right, v down; texel (x, y) has its centre at
// ((x + 0.5)/W, (y + 0.5)/H)), with `wrap_u` / `wrap_v` applied to the four taps. Returns RGBA;
// grey and RGB textures give alpha 1 (grey is replicated to RGB). Channels are interpolated as
// stored (straight alpha, like a GPU sampler). UVs of any magnitude are accepted (repeat and mirror
// are periodic, clamp saturates); a non-finite coordinate is read as 0. Precondition: the texture
// is not empty (empty: returns (1, 1, 1, 1), the neutral multiplier).
Eigen::Vector4f sample_bilinear(const Image& texture, const Eigen::Vector2f& uv, WrapMode wrap_u,
                                WrapMode wrap_v);

// The same lookup at (u, v), written to rgba[0..3]: the form for inner loops (the renderer's
// shading), free of vector temporaries.
void sample_bilinear(const Image& texture, float u, float v, WrapMode wrap_u, WrapMode wrap_v,
                     float rgba[4]);

}  // namespace e3d
