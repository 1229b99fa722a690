#pragma once
// The run directory's machine-readable record (DESIGN.md section 9), so that an interrupted
// `refine` resumes after its last complete view and ends with the result an uninterrupted run
// would have given:
//
//   run.json         what the directory was made from: the input's name and fingerprint
//                    (mesh_fingerprint) and the resolved config's fingerprint (config_fingerprint)
//   checkpoint.json  written atomically after every view (skipped ones too, since they advance the
//                    planner): RunCheckpoint below
//   views.json       the view records (RefineViewRecord), refined ones with their camera
//   cameras.json     the refined views' cameras (core/camera_json.hpp), for `render --cameras`
//                    and `integrate --camera`
//   NN_yaw_pitch/    a finished view's folder (written atomically, before the checkpoint that
//                    lists it), holding besides the PNG/EXR/PLY files for people the exact state
//                    the loop carries on from it, in the raw formats of
//                    write_raw_image/write_raw_mesh:
//                      refined.rawimg    the refined RGBA image as the projection texture holds it
//                      reference.rawimg  the reference half of later grids (first refined view)
//                      patch.rawmesh     the view's patch (when it had one)
//                      mesh.rawmesh      the fused mesh (when the view fused; removed once a
//                                        later view's fusion replaced it)
//
// Why raw copies next to the PNG/PLY files: the refined image is float, the PNG 8-bit, and
// read_ply renormalizes normals and adds a default material, so neither file reproduces what the
// loop held bit for bit; the raw files do, and a resumed run is then byte-identical.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "core/mesh.hpp"
#include "pipeline/config.hpp"
#include "pipeline/refine.hpp"
#include "views/planner.hpp"

namespace e3d {

// 64-bit FNV-1a of everything of `mesh` that the loop reads (positions, faces, UVs, normals,
// colours, face materials, material factors, wrap modes and texture pixels), as 16 hex digits.
[[nodiscard]] std::string mesh_fingerprint(const Mesh& mesh);
// FNV-1a of config_to_yaml(config), as 16 hex digits.
[[nodiscard]] std::string config_fingerprint(const RefineConfig& config);
// The keys of config_keys() whose values differ between `a` and `b`, in config_keys() order.
[[nodiscard]] std::vector<std::string> differing_config_keys(const RefineConfig& a,
                                                             const RefineConfig& b);

// Throws IoError naming `dir`, `what` it is ("the run directory", "the output's folder") and the
// system's reason (strerror) when a probe file cannot be created, written, flushed and removed in
// `dir`, which must exist.
void check_writable_directory(const std::filesystem::path& dir, const std::string& what);

// Writes `bytes` to `path` atomically (temporary name, fsync, rename). Throws IoError with the
// path and strerror on any failure (disk full, file size limit, ...); no partial file remains.
void write_file_atomically(const std::filesystem::path& path, std::span<const char> bytes);
// Runs `write` (a writer of another module: write_image, write_mesh, ...); when it throws IoError
// and errno holds a reason that explains a failed write (EFBIG: the file size limit; ENOSPC: disk
// full; EDQUOT, EIO, EROFS), rethrows with that reason (strerror) appended.
void with_write_reason(const std::function<void()>& write);
// The whole file; throws IoError with the path and strerror.
[[nodiscard]] std::string read_file(const std::filesystem::path& path);

// Lossless binary images and meshes (little-endian, as the machine holds them; run directories
// are not meant to move between architectures). Readers throw InputError naming the file for a
// wrong magic, a truncated file or sizes out of range, IoError when it cannot be opened.
void write_raw_image(const std::filesystem::path& path, const Image& image);
[[nodiscard]] Image read_raw_image(const std::filesystem::path& path);
// Every field of Mesh, materials included (texture pixels stored, shared textures stored once
// per material).
void write_raw_mesh(const std::filesystem::path& path, const Mesh& mesh);
[[nodiscard]] Mesh read_raw_mesh(const std::filesystem::path& path);

[[nodiscard]] nlohmann::json record_to_json(const RefineViewRecord& record);
[[nodiscard]] RefineViewRecord record_from_json(const nlohmann::json& j);

// One finished view as the checkpoint lists it.
struct CheckpointView {
  RefineViewRecord record;
  Camera camera;           // the full-resolution camera it was refined at (unused when skipped)
  bool has_patch = false;  // patch.rawmesh exists: the view added a patch (and fused)
};

// Everything the loop carries from one view to the next, besides what its views' folders hold.
struct RunCheckpoint {
  int next_order = 0;     // order of the next view
  int refined_count = 0;  // views that were not skipped
  bool geometry_changed = false;
  int last_fusion_order = -1;  // order of the view whose fusion made the current mesh; −1: none
  PlannerState planner;        // after next_view() of the last finished view
  std::vector<CheckpointView> views;  // in order, skipped views included
};

[[nodiscard]] nlohmann::json checkpoint_to_json(const RunCheckpoint& checkpoint);
// Writes, each atomically, checkpoint.json (for resuming), views.json (the view records, for
// people and scripts; a refined view's record carries its "camera") and cameras.json (the
// refined views' cameras in the one camera format, core/camera_json.hpp, named by folder).
void write_run_records(const std::filesystem::path& run_dir, const RunCheckpoint& checkpoint);
// Throws InputError naming `what` (the file) for a malformed checkpoint.
[[nodiscard]] RunCheckpoint checkpoint_from_json(const nlohmann::json& j, const std::string& what);

// Prepares `run_dir` for refine_mesh. A missing or empty directory is created and gets config.yaml
// and run.json (a resume there warns and starts fresh): returns nullopt, start with the first view.
// A directory with a run.json is resumed when options.resume is set: it must come from the same
// input (mesh fingerprint `input_hash`) and config (else InputError naming the input, or every
// differing key with its old and new value); view folders and temporary files the checkpoint does
// not list are removed; returns its checkpoint (empty when none was written yet). InputError for a
// non-empty directory without resume or without run.json, and for a damaged run.json or
// checkpoint.json; IoError when it cannot be created or written.
[[nodiscard]] std::optional<RunCheckpoint> prepare_run_directory(
    const std::filesystem::path& run_dir, const RefineConfig& config, const RefineOptions& options,
    const std::string& input_hash);

}  // namespace e3d
