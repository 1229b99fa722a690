#pragma once
// The one camera file format (DESIGN.md section 2's Camera, in JSON), written by `elevate3d render`
// (OUT/cameras.json) and by the refine loop (RUN/cameras.json, and each view record of
// RUN/views.json), read by `integrate --camera` and `render --cameras`:
//
//   { "format": "elevate3d-cameras", "version": 1,
//     "cameras": [ { "view": "00_+000_+00", "yaw_deg": 0, "pitch_deg": 0, "distance": 1.5,
//                    "half_extent": 0.52, "width": 512, "height": 512 }, ... ],
//     ... (the writer may add keys of its own: render adds "input", "normalization") }
//
// Cameras are in the normalized frame of their model (core/transform.hpp normalize_mesh), which
// both `render` and `refine` put their input in; so a run's cameras re-render its views of the
// input exactly. read_cameras also takes a run directory's views.json (a list of view records,
// each with a "camera" object of the same shape; skipped views have none) and a run directory.

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "core/camera.hpp"

namespace e3d {

// The name a folder holds its cameras under: `render`'s output folder and a run directory
// (pipeline/run_directory.hpp).
inline constexpr const char* kCamerasFileName = "cameras.json";

struct NamedCamera {
  std::string view;  // the file stem or run folder it was written for; may be empty
  Camera camera;
};

// {"yaw_deg", "pitch_deg", "distance", "half_extent", "width", "height"}.
[[nodiscard]] nlohmann::json camera_to_json(const Camera& camera);
// Throws InputError naming `what` for a missing or malformed field, non-finite angles, a
// non-positive distance or half_extent, or a size outside [1, 16384].
[[nodiscard]] Camera camera_from_json(const nlohmann::json& j, const std::string& what);

// The document above; `extra` (an object, or null) supplies further top-level keys.
[[nodiscard]] nlohmann::json cameras_to_json(const std::vector<NamedCamera>& cameras,
                                             const nlohmann::json& extra);
// A cameras document, a views.json or a directory holding cameras.json. Throws IoError when the
// file cannot be read, InputError naming the file (and the camera) when it is not one of these or
// holds no camera.
[[nodiscard]] std::vector<NamedCamera> read_cameras(const std::filesystem::path& path);

}  // namespace e3d
