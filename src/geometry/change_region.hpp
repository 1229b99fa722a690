#pragma once
// The change region R of the residual displacement fusion (DESIGN.md section 6, "Fusion, default:
// residual displacement"; issue 16): the pixels of a view where the mesh may change, and the
// feather weight φ that fades the change in across R's border. Pixel conventions of
// geometry/residual_integration.hpp.

#include <cstdint>

#include "core/image.hpp"
#include "render/gbuffer.hpp"

namespace e3d {

struct ChangeRegionOptions {
  double min_cosine = 0.35;  // least camera cosine (GBuffer::cosine) of a pixel of R
  // R keeps this many pixels (Euclidean) away from the background, the image border and every
  // depth discontinuity of the render.
  int margin_pixels = 3;
  // φ rises from 0 outside R to 1 at feather_pixels + 1 pixels inside R's border: φ =
  // smoothstep(d / (feather_pixels + 1)) with d the Euclidean distance to the nearest pixel
  // outside R (d ≥ 1 on R). 0: φ = 1 on all of R.
  int feather_pixels = 4;
  // Two 4-neighbour foreground pixels p, q are a depth discontinuity when their depth difference
  // (pixel units) differs from the one their rendered normals imply, ½(s(n_p) + s(n_q)), by more
  // than this (an occlusion edge, or a fold the normals do not see).
  double discontinuity_pixels = 2.0;
  double min_normal_z = 0.05;  // clamp of the slopes above
};

struct ChangeRegion {
  Image mask;    // H×W×1: 1 on R, 0 elsewhere
  Image weight;  // H×W×1: φ ∈ [0, 1], 0 outside R, > 0 on R
  std::int64_t pixels = 0;
  std::int64_t discontinuity_pixels = 0;  // pixels next to a depth discontinuity (for the log)
};

// R = foreground ∧ cosine ≥ min_cosine ∧ refine_mask (> 0.5) ∧ at least margin_pixels from the
// background, the image border and depth discontinuities of `render`; and φ (see above).
// `refine_mask` is H×W×1 of the render's size. Throws InputError for mismatched sizes or options
// out of range (negative margin or feather, min_cosine outside [0, 1], discontinuity_pixels not
// positive).
[[nodiscard]] ChangeRegion change_region(const GBuffer& render, const Image& refine_mask,
                                         const ChangeRegionOptions& options = {});

}  // namespace e3d
