#pragma once
// Reliability filter of the integrated depth (paper supplementary A.1, "Filtering of Unreliable
// Depth Estimate", eq. S2; DESIGN.md section 6): BiNI's bilateral weights w_u, w_v are 0.5 where
// the surface is smooth and move toward 0 or 1 at discontinuities. A pixel is kept when
//     0.4 ≤ w_u ≤ 0.6  and  0.4 ≤ w_v ≤ 0.6   (the complement of eq. S2),
// the kept mask is eroded with a 3×3 square, and ANDed with the foreground.
//
// Erosion border: before eroding, background pixels and pixels outside the image count as NOT
// kept, so the erosion also removes a 1-pixel ring along the silhouette and the image border
// (where the one-sided differences of the integration are missing and the depth is least
// constrained). Setting erode_silhouette = false treats them as kept for the erosion, so only
// pixels next to a weight discontinuity are removed.

#include "core/image.hpp"

namespace e3d {

struct ReliabilityOptions {
  double low = 0.4;              // least weight still reliable
  double high = 0.6;             // largest weight still reliable
  int erosion = 3;               // side of the square structuring element (odd, ≥ 1; 1 = none)
  bool erode_silhouette = true;  // see "Erosion border"
};

// Eq. S2 (complement): 1 where both weights lie in [low, high] and the pixel is foreground, else 0.
// H×W×1 inputs (foreground > 0.5); returns H×W×1 of 0/1. A non-finite weight is not reliable.
Image reliable_weights(const Image& w_u, const Image& w_v, const Image& foreground,
                       const ReliabilityOptions& options = {});

// The full filter: reliable_weights, eroded (options.erosion), AND foreground. Returns H×W×1 of
// 0/1 ("kept"). Throws InputError for mismatched shapes, non-single-channel inputs, an even or
// non-positive erosion size, or low > high.
Image reliability_mask(const Image& w_u, const Image& w_v, const Image& foreground,
                       const ReliabilityOptions& options = {});

}  // namespace e3d
