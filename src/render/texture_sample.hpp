#pragma once
// Texture lookup shared by the renderer and the bakers.

#include <Eigen/Core>

#include "core/image.hpp"
#include "core/mesh.hpp"

namespace e3d {

// Maps a texel coordinate (may be outside [0, size)) into [0, size) by the wrap mode.
int wrap_texel(int i, int size, WrapMode mode);

// Bilinear lookup at glTF-convention UV (u right, v down; texel (x, y) has its centre at
// ((x + 0.5)/W, (y + 0.5)/H)), with `wrap_u` / `wrap_v` applied to the four taps. Returns RGBA;
// grey and RGB textures give alpha 1.
Eigen::Vector4f sample_bilinear(const Image& texture, const Eigen::Vector2f& uv, WrapMode wrap_u,
                                WrapMode wrap_v);

}  // namespace e3d
