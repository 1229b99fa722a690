#pragma once
// `elevate3d doctor --endpoint URL` (issue 14): what a user runs before pointing a long job at a
// GPU worker. It lists the served models with their metadata and checks each against the tensor
// contract (models/remote/contract.hpp), then runs one small call of each kind on a rendered,
// frontally lit sphere — encode, text (when the velocity takes it), velocity with depth control,
// decode, normals — timing each, and compares the predicted normals with the sphere's rendered
// ones: the mean angle between them and, from the sign of their correlation per axis, whether x or
// y looks flipped (the Marigold-E2E frame convention is the first thing to verify on a GPU).
//
// Normals verdict per axis (compare_normals): over the foreground, the Pearson correlation r of the
// predicted and rendered component, and the shape ratio q = mean |predicted xy| / mean |rendered
// xy|. q < kMinShapeRatio or |r| < kMinCorrelation: inconclusive (the output carries no shape: the
// built-in luminance relief and the worker's luminance stand-in return little more than (0, 0, 1)
// on a smooth sphere); r ≤ −kMinCorrelation: flipped; else ok.

#include <string>
#include <vector>

#include "core/image.hpp"
#include "models/remote/remote_backend.hpp"

namespace e3d {

enum class AxisVerdict { ok, flipped, inconclusive };
[[nodiscard]] const char* to_string(AxisVerdict v);

inline constexpr double kMinShapeRatio = 0.25;
inline constexpr double kMinCorrelation = 0.3;

struct NormalsComparison {
  double mean_angle_deg = 0.0;  // mean angle between predicted and rendered normals
  double correlation_x = 0.0;   // Pearson r of the x components over the foreground
  double correlation_y = 0.0;
  double shape_ratio = 0.0;  // mean |predicted xy| / mean |rendered xy|
  AxisVerdict x = AxisVerdict::inconclusive;
  AxisVerdict y = AxisVerdict::inconclusive;
  std::int64_t pixels = 0;
};

// predicted, rendered: H×W×3 view-space normals; foreground H×W×1 (> 0.5). Predicted normals are
// normalized before the angle is taken. Throws InputError for mismatched sizes or an empty
// foreground.
[[nodiscard]] NormalsComparison compare_normals(const Image& predicted, const Image& rendered,
                                                const Image& foreground);

struct DoctorCheck {
  std::string name;  // "model flux_vae_encode", "call velocity", ...
  bool passed = false;
  bool warning = false;  // passed, with something to look at (an inconclusive normals check)
  std::string detail;    // metadata summary, shapes, the normals comparison, or the error
  double seconds = 0.0;
};

struct DoctorOptions {
  RemoteOptions remote;
  int resolution = 128;  // the sphere's image size (a multiple of 16)
  std::string prompt = "A grey sphere. Orthographic camera. Image with a white background.";
};

struct DoctorReport {
  std::vector<DoctorCheck> checks;
  bool passed = false;  // every check passed
};

// Runs every check; never throws for what the server does (a failed check records it), only
// InputError for bad options.
[[nodiscard]] DoctorReport run_doctor(const DoctorOptions& options);

}  // namespace e3d
