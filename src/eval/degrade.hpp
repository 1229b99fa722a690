#pragma once
// The paper's degradation protocol (section 5.2): keep 20% of the faces and blur the textures with
// a Gaussian of σ = 8 texels, to make low-quality inputs from high-quality models.

#include <cstddef>

#include "core/image.hpp"
#include "core/mesh.hpp"

namespace e3d {

struct DegradeOptions {
  double face_fraction = 0.2;  // paper: 20% of the faces
  double blur_sigma = 8.0;     // paper: σ = 8, in texels; 0 disables the blur
};

struct DegradeReport {
  std::size_t faces_before = 0;
  std::size_t faces_after = 0;
  std::size_t textures_blurred = 0;
};

// Simplifies with seams kept (simplify_mesh) and blurs every base-colour texture
// (blur_texture). Throws InputError for options out of range.
Mesh degrade(const Mesh& mesh, const DegradeOptions& options, DegradeReport* report = nullptr);

// Gaussian blur of σ texels whose borders follow the texture's wrap modes (repeat wraps around,
// mirror reflects, clamp replicates), so a tiling texture stays tiling.
Image blur_texture(const Image& texture, double sigma, WrapMode wrap_u, WrapMode wrap_v);

}  // namespace e3d
