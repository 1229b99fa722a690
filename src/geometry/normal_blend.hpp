#pragma once
// Blending a detail normal map into a base normal map (DESIGN.md section 6; paper supplementary
// A.3: "UDN blending" of the predicted normals n_i of the refined image with the normals of M_i).
// All normals are view-space unit vectors (DESIGN.md section 2: x right, y up, z toward the
// camera); the blends treat the base b and the detail d as tangent-space normals of the image
// plane, whose "flat" normal is (0, 0, 1).
//
// Methods (Barré-Brisebois and Hill, "Blending in Detail", 2012):
//   UDN       r = normalize(b.x + d.x, b.y + d.y, b.z)                      (the paper's choice)
//   whiteout  r = normalize(b.x + d.x, b.y + d.y, b.z · d.z)
//   RNM       t = b + (0, 0, 1),  u = (−d.x, −d.y, d.z),  r = normalize(t (t·u) / t.z − u)
// Identities (tests pin them): every method returns b for a flat detail d = (0, 0, 1). For a flat
// base b = (0, 0, 1), whiteout and RNM return d exactly; UDN returns normalize(d.x, d.y, 1), which
// has d's azimuth but a smaller tilt (it adds the detail's slope d.xy/1 rather than d.xy/d.z; the
// two agree to first order for small detail).
//
// Pixels facing away (n_z ≤ 0). View-space normals of visible surfaces have n_z > 0, but
// interpolated normals near silhouettes and predicted normals can have n_z ≤ 0, which would make
// the slopes n_x/n_z of the integration infinite or flip their sign. Every input normal, and the
// blended result, is passed through clamp_toward_view: a normal with n_z < min_z is replaced by the
// unit vector with the same azimuth (direction of (n_x, n_y)) and n_z = min_z, i.e. rotated toward
// the view axis in its own vertical plane until its tilt is acos(min_z) (default min_z = 0.01,
// tilt ≤ 89.4°, slope ≤ 100). A normal with n_x = n_y = 0 and n_z < min_z (pointing straight away)
// becomes (0, 0, 1). So every output has n_z ≥ min_z > 0 and unit length.
// Zero-length normals (|n| < 1e−6) are read as the flat normal (0, 0, 1) (no information: for the
// detail that returns the base).

#include <Eigen/Core>

#include "core/image.hpp"

namespace e3d {

enum class NormalBlendMethod { kUdn, kWhiteout, kRnm };

struct NormalBlendOptions {
  NormalBlendMethod method = NormalBlendMethod::kUdn;
  double min_z = 0.01;  // least n_z of any normal the blend reads or writes, in (0, 1)
};

// The n_z ≤ 0 rule above: unit normal with n_z ≥ min_z (also normalizes; see zero-length rule).
Eigen::Vector3d clamp_toward_view(const Eigen::Vector3d& n, double min_z);

// UDN blend (DESIGN.md section 6; Barré-Brisebois and Hill 2012): normalize(b.xy + d.xy, b.z).
// b and d unit with positive z (clamp first); returns a unit vector.
Eigen::Vector3d blend_udn(const Eigen::Vector3d& base, const Eigen::Vector3d& detail);
// Whiteout blend: normalize(b.xy + d.xy, b.z · d.z).
Eigen::Vector3d blend_whiteout(const Eigen::Vector3d& base, const Eigen::Vector3d& detail);
// Reoriented normal mapping: d rotated by the rotation that takes (0, 0, 1) to b.
Eigen::Vector3d blend_rnm(const Eigen::Vector3d& base, const Eigen::Vector3d& detail);

// Per-pixel blend of H×W×3 base and detail maps. With `foreground` (H×W×1, > 0.5 = foreground)
// only foreground pixels are blended and the others are written as (0, 0, 0), like the G-buffer's
// background; without it every pixel is blended. Returns H×W×3 unit normals with n_z ≥ min_z on
// the blended pixels. Throws InputError for mismatched shapes, a channel count other than 3, a
// non-finite normal on a blended pixel, or min_z outside (0, 1).
Image blend_normals(const Image& base, const Image& detail, const Image* foreground = nullptr,
                    const NormalBlendOptions& options = {});

}  // namespace e3d
