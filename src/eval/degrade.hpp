#pragma once
// The paper's degradation protocol (section 5.2): keep 20% of the faces and blur the textures with
// a Gaussian of σ = 8 texels, to make low-quality inputs from high-quality models.

#include <cstddef>

#include "core/image.hpp"
#include "core/mesh.hpp"

namespace e3d {

struct DegradeOptions {
  double face_fraction = 0.2;  // paper: 20% of the faces; in (0, 1]
  double blur_sigma = 8.0;     // paper: σ = 8, in texels; 0 disables the blur
};

struct DegradeReport {
  std::size_t faces_before = 0;
  std::size_t faces_after = 0;
  std::size_t textures_blurred = 0;  // distinct (texture, wrap modes) blurred; 0 when σ = 0
  double simplify_error = 0.0;       // meshopt's relative error (SimplifyReport::error)
};

// Simplifies with seams kept (simplify_mesh, default error schedule) and blurs every base-colour
// texture (blur_texture with the material's wrap modes). A texture shared by several materials
// (same shared_ptr) is blurred once and stays shared, unless the materials' wrap modes differ.
// Throws InputError for a face fraction outside (0, 1] or a negative or non-finite σ, and
// whatever simplify_mesh throws.
Mesh degrade(const Mesh& mesh, const DegradeOptions& options, DegradeReport* report = nullptr);

// Gaussian blur of σ texels whose borders follow the texture's wrap modes (repeat wraps around,
// mirror reflects, clamp replicates), so a tiling texture stays tiling. `wrap_u` applies to x
// (columns), `wrap_v` to y (rows). Mirror is glTF's MIRRORED_REPEAT: the edge texel repeats
// (…c b a | a b c … x y z | z y x …), with a period of 2·size, so kernels wider than the image
// keep reflecting.
//
// Kernel: the Gaussian sampled at integer offsets −r…r, r = ceil(4σ), normalised to sum 1
// (the truncated tail weighs < 1e-4), applied separably along x then y.
// All channels, alpha included, are blurred alike and independently (straight, not
// premultiplied): this is the plain image blur of the paper's protocol, and it keeps an opaque
// texture opaque. Texels outside the UV charts bleed into the charts' borders, as in the paper.
// σ = 0 returns a copy. Throws InputError for an empty texture or a negative or non-finite σ.
Image blur_texture(const Image& texture, double sigma, WrapMode wrap_u, WrapMode wrap_v);

}  // namespace e3d
