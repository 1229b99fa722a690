#pragma once
// Whole-image operations shared by several stages: compositing over white and the side-by-side
// layout of the two-view grid (DESIGN.md section 5).

#include "core/image.hpp"

namespace e3d {

// An RGBA image composited over white (alpha clamped to [0, 1]): the H×W×3 image a viewer sees,
// and what the sampler and the normal predictors get from a render. Throws InputError unless the
// input has 4 channels.
Image over_white(const Image& rgba);

// [left | right] side by side (the two-view grid of DESIGN.md section 5). Throws InputError when
// the heights or channel counts differ.
Image hconcat(const Image& left, const Image& right);
// Columns [x0, x0 + width) of `image`. Throws InputError when they are not inside it.
Image crop_columns(const Image& image, int x0, int width);

}  // namespace e3d
