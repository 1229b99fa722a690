#pragma once
// The run directory of `elevate3d refine` (DESIGN.md section 9): the one owner of its layout, of
// its records (views.json, cameras.json and the resume state, checkpoint.json) and of the rules
// by which a run directory is started, resumed or refused. Nothing else spells the name of one of
// its files: the loop (refine.cpp), the command (apps/refine.cpp), batch and benchmark, and the
// report reach them through RunDirectory and ViewFolder.
//
//   config.yaml      [config_yaml]   the resolved config the run was started with (a resume
//                                    without config options reuses it)
//   run.json         [run_json]      what the directory was made from: the input's name and
//                                    fingerprint (mesh_fingerprint) and the resolved config's
//                                    fingerprint (config_fingerprint)
//   checkpoint.json  [checkpoint]    written atomically after every view (skipped ones too, since
//                                    they advance the planner): RunCheckpoint below
//   views.json       [views_json]    the view records (RefineViewRecord), refined ones with their
//                                    camera
//   cameras.json     [cameras_json]  the refined views' cameras (core/camera_json.hpp), for
//                                    `render --cameras` and `integrate --camera`
//   NN_yaw_pitch/    [view]          a finished view's folder (ViewFolder; written atomically,
//                                    before the checkpoint that lists it)
//   refined.glb      [refined_model] the exported model (its presence: the run finished)
//   summary.png      [summary]       input and refined model from four sides
//
// A view folder holds, besides the PNG/EXR/PLY files for people, the exact state the loop carries
// on from it, in the raw formats of write_raw_image/write_raw_mesh (pipeline/run_state.hpp). Why
// raw copies next to the PNG/PLY files: the refined image is float, the PNG 8-bit, and read_ply
// renormalizes normals and adds a default material, so neither file reproduces what the loop held
// bit for bit; the raw files do, and a resumed run is then byte-identical.

#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "core/camera.hpp"
#include "pipeline/config.hpp"
#include "pipeline/refine.hpp"
#include "views/planner.hpp"

namespace e3d {

// One view's record as views.json and checkpoint.json hold it (the keys of RefineViewRecord's
// fields; "yaw"/"pitch" in degrees). record_from_json throws nlohmann::json::exception for a
// missing key and InputError for an unknown refine type.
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
// Throws InputError naming `what` (the file) for a malformed checkpoint.
[[nodiscard]] RunCheckpoint checkpoint_from_json(const nlohmann::json& j, const std::string& what);

// The files of one view's folder. `dir` is the folder itself, or the temporary folder that an
// atomic write (core/atomic_write.hpp) fills before renaming it into place.
class ViewFolder {
 public:
  explicit ViewFolder(std::filesystem::path dir) : dir_(std::move(dir)) {}
  [[nodiscard]] const std::filesystem::path& path() const { return dir_; }

  // For people (8-bit PNG, float EXR, PLY): the view's RGBA render, the refinement mask, the
  // grid [reference | render] (from the second refined view on), the depth control, the refined
  // image cut out, the render's depth. A view that refined the geometry adds the predicted, base
  // and blended normals, BiNI's depth and the filter mask (Poisson fusion) or the change region φ
  // and depth change Δz (displacement fusion), its patch (Poisson) and the mesh after its fusion.
  [[nodiscard]] std::filesystem::path render() const { return dir_ / "render.png"; }
  [[nodiscard]] std::filesystem::path mask() const { return dir_ / "mask.png"; }
  [[nodiscard]] std::filesystem::path grid() const { return dir_ / "grid.png"; }
  [[nodiscard]] std::filesystem::path depth_control() const { return dir_ / "depth_control.png"; }
  [[nodiscard]] std::filesystem::path refined() const { return dir_ / "refined.png"; }
  [[nodiscard]] std::filesystem::path depth_prior() const { return dir_ / "depth_prior.exr"; }
  [[nodiscard]] std::filesystem::path normals_pred() const { return dir_ / "normals_pred.png"; }
  [[nodiscard]] std::filesystem::path normals_base() const { return dir_ / "normals_base.png"; }
  [[nodiscard]] std::filesystem::path normals_blend() const { return dir_ / "normals_blend.png"; }
  [[nodiscard]] std::filesystem::path depth() const { return dir_ / "depth.exr"; }
  [[nodiscard]] std::filesystem::path filter_mask() const { return dir_ / "filter_mask.png"; }
  [[nodiscard]] std::filesystem::path change_region() const { return dir_ / "change_region.png"; }
  [[nodiscard]] std::filesystem::path delta_depth() const { return dir_ / "delta_depth.exr"; }
  [[nodiscard]] std::filesystem::path patch() const { return dir_ / "patch.ply"; }
  [[nodiscard]] std::filesystem::path mesh() const { return dir_ / "mesh.ply"; }

  // The state a resume reads (raw formats, pipeline/run_state.hpp):
  // the refined RGBA image as the projection texture holds it
  [[nodiscard]] std::filesystem::path refined_raw() const { return dir_ / "refined.rawimg"; }
  // the render of the mesh's own colour the view was refined from (texture.residual's null)
  [[nodiscard]] std::filesystem::path base_raw() const { return dir_ / "base.rawimg"; }
  // the reference half of later grids and its depth control (first refined view only)
  [[nodiscard]] std::filesystem::path reference_raw() const { return dir_ / "reference.rawimg"; }
  [[nodiscard]] std::filesystem::path reference_depth_raw() const {
    return dir_ / "reference_depth.rawimg";
  }
  // the view's patch (when it had one)
  [[nodiscard]] std::filesystem::path patch_raw() const { return dir_ / "patch.rawmesh"; }
  // the fused mesh (when the view fused; removed once a later view's fusion replaced it)
  [[nodiscard]] std::filesystem::path mesh_raw() const { return dir_ / "mesh.rawmesh"; }
  // displacement fusion: which view moved each position last (geometry/displacement.hpp)
  [[nodiscard]] std::filesystem::path displacement_state() const {
    return dir_ / "displacement.state";
  }

 private:
  std::filesystem::path dir_;
};

// A run directory at `root` (which need not exist yet). Its accessors only compose paths; the
// methods that read or write say so.
class RunDirectory {
 public:
  explicit RunDirectory(std::filesystem::path root) : root_(std::move(root)) {}

  // Where `refine -o OUTPUT` puts its run by default: OUTPUT's folder / (OUTPUT's stem + "_run").
  [[nodiscard]] static RunDirectory beside_output(const std::filesystem::path& output);
  // The run directory of a refined model file: its own folder when that is one (RUN/refined.glb),
  // else the default NAME_run beside NAME.glb; nullopt when neither holds a run.json (or `model`
  // is empty).
  [[nodiscard]] static std::optional<RunDirectory> of_refined_model(
      const std::filesystem::path& model);
  // A view folder's name: its two-digit (or longer) order, then the rounded yaw and pitch with
  // their signs ("03_+090_-20").
  [[nodiscard]] static std::string view_folder_name(int order, const ViewAngles& angles);

  [[nodiscard]] const std::filesystem::path& root() const { return root_; }
  [[nodiscard]] std::filesystem::path config_yaml() const { return root_ / "config.yaml"; }
  [[nodiscard]] std::filesystem::path run_json() const { return root_ / "run.json"; }
  [[nodiscard]] std::filesystem::path checkpoint() const { return root_ / "checkpoint.json"; }
  [[nodiscard]] std::filesystem::path views_json() const { return root_ / "views.json"; }
  [[nodiscard]] std::filesystem::path cameras_json() const;
  [[nodiscard]] std::filesystem::path refined_model() const { return root_ / "refined.glb"; }
  [[nodiscard]] std::filesystem::path summary() const { return root_ / "summary.png"; }
  // The folder of a view record (RefineViewRecord::folder; skipped views have none).
  [[nodiscard]] ViewFolder view(const std::string& folder) const {
    return ViewFolder(root_ / folder);
  }

  // Whether the directory holds a run.json: a refine made it.
  [[nodiscard]] bool is_run() const;

  // Writes, each atomically, checkpoint.json (for resuming), views.json (the view records, for
  // people and scripts; a refined view's record carries its "camera") and cameras.json (the
  // refined views' cameras in the one camera format, core/camera_json.hpp, named by folder).
  // Throws IoError with the path and the system's reason.
  void write_records(const RunCheckpoint& checkpoint) const;
  // checkpoint.json; nullopt when there is none (a run stopped before its first view finished).
  // InputError naming the file and `command` (e.g. "report") when it is damaged.
  [[nodiscard]] std::optional<RunCheckpoint> read_checkpoint(const std::string& command) const;

  // The foreign-run check: throws InputError unless run.json says this directory was made from
  // the input `input_name` with fingerprint `input_hash` (mesh_fingerprint) and from `config`
  // (config_fingerprint; connection settings and the thread count aside). The message names
  // the input the directory was made from, or that input's change, or every differing config key
  // with its old and new value, and says what to do. InputError for a damaged run.json; IoError
  // when run.json (or config.yaml, to name the keys) cannot be read.
  void check_same_run(const RefineConfig& config, const std::string& input_name,
                      const std::string& input_hash) const;

  // Prepares the directory for refine_mesh. A missing or empty directory is created and gets
  // config.yaml and run.json (a resume there warns and starts fresh): returns nullopt, start with
  // the first view. A directory with a run.json is resumed when options.resume is set: it must
  // pass check_same_run; view folders and temporary files the checkpoint does not list are
  // removed; returns its checkpoint (empty when none was written yet). A directory that only a
  // run killed during this set-up left (config.yaml, the write probe, temporaries) starts afresh
  // under resume. InputError for a non-empty directory without resume or without run.json, and
  // for a damaged run.json or checkpoint.json; IoError when it cannot be created or written.
  [[nodiscard]] std::optional<RunCheckpoint> prepare(const RefineConfig& config,
                                                     const RefineOptions& options,
                                                     const std::string& input_hash) const;

 private:
  std::filesystem::path root_;
};

}  // namespace e3d
