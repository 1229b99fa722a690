#pragma once
// Files of a report that are not HTML (report/report.hpp): the viewers' script and licence, the
// models as scripts, and the images of a run directory's views. Internal to the report module.

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "core/mesh.hpp"
#include "report/page.hpp"

namespace e3d::report {

// three.js and src/report/web/viewer.js bundled into one classic script at build time, and
// three.js's licence text. Both empty when the build found no node_modules (then write_report
// refuses, naming scripts/install-deps).
[[nodiscard]] std::string_view viewer_script();
[[nodiscard]] std::string_view three_license();

// RFC 4648 base64 with padding.
[[nodiscard]] std::string base64(std::string_view bytes);

struct ModelScript {
  Bounds bounds;  // of the model as read, in its file's frame
  std::int64_t faces = 0;
  std::uintmax_t glb_bytes = 0;
};

// Reads `model` (any format read_mesh takes), downscales base-colour textures larger than
// `max_texture` a side (area filter), writes it as GLB and then as the script `script`, which
// sets window.E3D_MODELS[key] to the GLB's bytes in base64. Throws InputError when the model
// cannot be read (naming it), IoError when the script cannot be written.
ModelScript write_model_script(const std::filesystem::path& model,
                               const std::filesystem::path& script, const std::string& key,
                               int max_texture);

// The strips of a refine run directory (pipeline/run_directory.hpp): for each view its
// checkpoint lists, in order, its images copied to page_dir/views/<folder>/ (render, refined,
// predicted normals, refinement mask, filter mask) and fused.png, the normals of the view's
// mesh.ply rendered from the view's camera (checkpoint.json) when the view fused; skipped views
// get a strip without images. URLs are relative to page_dir. Throws InputError for a damaged
// checkpoint.json, IoError when a file cannot be copied or written.
[[nodiscard]] std::vector<ViewStrip> write_view_strips(const std::filesystem::path& run_dir,
                                                       const std::filesystem::path& page_dir);

}  // namespace e3d::report
