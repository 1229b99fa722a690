#pragma once
// The depth conditioning image of FLUX.1-Depth-dev-class models (DESIGN.md section 5, "Depth
// conditioning"): disparity 1/z of a rendered depth map, normalized to [0, 1] over the
// foreground (the nearest point 1, the farthest 0), background 0. In the two-view grid each half
// is its own view's image (hconcat of the two), laid out like the image it conditions.

#include "core/image.hpp"

namespace e3d {

// depth: H×W×1 view-space depth in world units, +inf (or any non-finite or non-positive value) on
// the background (render/gbuffer.hpp). Returns H×W×1 in [0, 1]: (1/z − 1/z_far) / (1/z_near −
// 1/z_far) on the foreground, 1 there when the foreground has a single depth, 0 on the background
// (all 0 when there is no foreground). Throws InputError unless `depth` has one channel.
[[nodiscard]] Image disparity_control(const Image& depth);

}  // namespace e3d
