#pragma once
// The built-in backend's normal predictor (DESIGN.md sections 6 and 8): "luminance relief".
// Not a learned estimator: it reads detail normals off the refined image by treating its
// high-pass luminance as a height field (darker is deeper, the usual "shape from shading"
// heuristic of texture tools) and turning that field's gradients into view-space normals.
// The result describes only fine relief around (0, 0, 1); the caller UDN-blends it with the
// base normals of the mesh (geometry/normal_blend.hpp). A served learned predictor comes later.
//
// Per pixel: L = Rec. 709 luma of the straight RGB; h = strength × (G_{σ_fine} * L −
// G_{σ_coarse} * L) inside the foreground (band-pass between σ_fine and σ_coarse pixels,
// normalized convolution so that the background does not leak in), h toward the camera; then
// n = normalize(−∂h/∂c, +∂h/∂r, 1) with c the column and r the row (DESIGN.md section 2: x right,
// y up, so the row derivative changes sign), h in pixel units. Background pixels get (0, 0, 1).

#include "models/normal_predictor.hpp"

namespace e3d {

struct LuminanceReliefOptions {
  double strength = 4.0;     // pixels of height per unit of luma
  double sigma_fine = 0.8;   // pixels: pre-smoothing (removes pixel noise)
  double sigma_coarse = 6.0; // pixels: the band's upper scale (shading below it is kept)
};

class LuminanceReliefPredictor final : public NormalPredictor {
 public:
  explicit LuminanceReliefPredictor(LuminanceReliefOptions options = {});
  [[nodiscard]] Image predict(const Image& rgb, const Image& foreground) const override;
  [[nodiscard]] const LuminanceReliefOptions& options() const { return options_; }

 private:
  LuminanceReliefOptions options_;
};

}  // namespace e3d
