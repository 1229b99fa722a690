#pragma once
// NormalPredictor: the interface of a monocular normal estimator (DESIGN.md sections 6 and 8),
// used by geometry refinement.

#include "core/image.hpp"

namespace e3d {

class NormalPredictor {
 public:
  virtual ~NormalPredictor() = default;

  // rgb: H×W×3 in [0, 1]; foreground: H×W×1 in [0, 1] (1 = object). Returns H×W×3 view-space
  // normals (x right, y up, z toward the camera, unit length; DESIGN.md section 2) — background
  // pixels are unspecified. Throws InputError on mismatched sizes, BackendError on failure.
  [[nodiscard]] virtual Image predict(const Image& rgb, const Image& foreground) const = 0;
};

}  // namespace e3d
