#pragma once
// The built-in backend's normal predictor (DESIGN.md sections 6 and 8): "luminance relief".
// Not a learned estimator: it reads detail normals off the refined image by treating its
// band-pass luminance as a height field (darker is deeper, the usual "shape from shading"
// heuristic of texture tools) and turning that field's gradients into view-space normals.
// The result describes only fine relief around (0, 0, 1) (backends' NormalsKind::kDetail): the
// displacement fusion adds its slope to the mesh's surface, the Poisson fusion UDN-blends it with
// the base normals of the mesh (geometry/normal_blend.hpp). Learned predictors are served
// (models/remote/).
//
// Per foreground pixel (foreground > 0.5):
//   L = 0.2126 R + 0.7152 G + 0.0722 B   (Rec. 709 luma of the straight RGB as stored)
//   B_σ = G_σ * (m·L) / G_σ * m          (normalized convolution with the foreground m, so the
//                                          white background does not leak into the silhouette;
//                                          outside the image counts as background)
//   h = strength × (B_{σ_fine} − B_{σ_coarse})   (height toward the camera, pixel units)
//   n = normalize(−∂h/∂c, +∂h/∂r, 1)
// with c the column and r the row (DESIGN.md section 2: x right, y up, so the row derivative
// changes sign: a surface z = h rising to the right tilts its normal to the left, n_x < 0; one
// rising toward the top of the image tilts it down, n_y < 0). Derivatives are central differences
// between foreground neighbours, one-sided where one neighbour is background, 0 where both are.
// Background pixels get (0, 0, 1).
//
// Band. Only detail between σ_fine and σ_coarse pixels becomes relief: a sinusoid of angular
// frequency ω (radians per pixel) is scaled by about exp(−ω²σ_fine²/2) − exp(−ω²σ_coarse²/2)
// (0.89 for a 16-pixel period at the defaults), so slow shading gradients across an object, which
// the base normals already describe, are not read as tilt. A bright blob becomes a bump, a dark
// line a groove.

#include "models/normal_predictor.hpp"

namespace e3d {

struct LuminanceReliefOptions {
  // Pixels of height per unit of luma; ≥ 0. 1: added to the mesh's surface as its own slope (the
  // displacement fusion's detail residual), 4 made spot's renders rougher than the original's
  // (RAPSD high-band gap over three 256² views 4.70 against the degraded input's 4.03; 1: 4.01)
  // and its Chamfer 5% above the degraded input's (1: 0.4%; bench/RESULTS.md).
  double strength = 1.0;
  double sigma_fine = 0.8;    // pixels: pre-smoothing (removes pixel noise); ≥ 0 (0: none)
  double sigma_coarse = 6.0;  // pixels: the band's upper scale; > sigma_fine, ≤ 256
};

class LuminanceReliefPredictor final : public NormalPredictor {
 public:
  // Throws InputError for options out of range (see LuminanceReliefOptions) or non-finite.
  explicit LuminanceReliefPredictor(LuminanceReliefOptions options = {});
  // rgb: H×W×3 (or ×4, alpha ignored) in [0, 1]; foreground: H×W×1 (> 0.5 is object). Returns
  // H×W×3 unit view-space normals, (0, 0, 1) on the background. Throws InputError for an empty
  // image, wrong channel counts, mismatched sizes or a non-finite value in either input.
  [[nodiscard]] Image predict(const Image& rgb, const Image& foreground) const override;
  [[nodiscard]] const LuminanceReliefOptions& options() const { return options_; }

 private:
  LuminanceReliefOptions options_;
};

}  // namespace e3d
