#pragma once
// The refinement loop (DESIGN.md section 1; paper section 4, supplementary A.3): view by view,
// render → refinement mask → HFS-SDEdit on the two-view grid, with the view's depth control, by
// the run's Backend (backends/backend.hpp: built once, used by every view) → cut-out →
// (significant and minor views) detail normals from the backend → L0-smoothed base normals →
// UDN blend → fusion → projection texture updated with the refined image → next view; then
// export in the input's original frame. Every stage is a library function; this file only
// sequences them and writes the run directory (DESIGN.md section 9).
//
// Fusion (fusion.method). displacement, the default (geometry/displacement.hpp): the difference
// between the blend and the same pipeline on the render's own normals is integrated into a depth
// change on the region the view may change, and only those vertices move (faces subdivided where
// the change has detail); a view whose models return the render's normals changes nothing, bit
// for bit, and the mesh keeps the input's UVs, so the export re-bakes the input's own textures
// (export.keep_uvs). poisson, the paper's: regularized BiNI with the rendered depth prior and the
// λ2 "kept" mask → reliability filter → patch → screened Poisson of the whole mesh; its meshes
// have no UVs, so the export decimates, builds an atlas and bakes at 4096².
//
// Deviations, stated where they are made in refine.cpp: the first refined view has no reference
// half (the paper puts the next planned view's coarse render there and refines the whole grid);
// the projection texture starts with the coarse renders of the main schedule (unrefined, weight
// 1e−8), so that every surface the main views see has a colour after the first fusion; a mesh
// that keeps its UVs is rendered with the refined views' projection over its own texture.
//
// Reproducibility: a run is a function of the input, the config and the seed (byte-identical run
// directories and models, timings aside), whatever run.threads is, which resuming relies on; for
// that the Poisson fusion runs on one thread (multi-threaded PoissonRecon sums in a
// scheduling-dependent order) and the displacement fusion reduces in fixed blocks.

#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "core/mesh.hpp"
#include "pipeline/config.hpp"
#include "texture/export.hpp"
#include "views/planner.hpp"

namespace e3d {

struct RefineViewRecord {
  int order = 0;  // position in the run (0, 1, ...), skipped views included
  ViewAngles angles;
  std::string source;  // "main" or "candidate"
  RefineType type = RefineType::kSkip;
  double score = 0.0;  // at the view's full resolution
  std::string folder;  // relative to the run directory; empty for skipped views
  std::map<std::string, double>
      seconds;  // render, plan, sampler, normals, bini, fusion, projection
  int bini_outer_iterations = 0;
  bool bini_converged = false;
  std::int64_t patch_vertices = 0;  // Poisson fusion: the view's patch
  std::int64_t vertices_moved = 0;  // displacement fusion: welded vertices the view moved
  bool faces_cap_hit = false;       // displacement fusion: fusion.max_faces stopped subdivision
  std::int64_t mesh_faces = 0;      // after this view
};

struct RefineCallbacks {
  // A resumed run restored these finished views (in order) before it goes on.
  std::function<void(const std::vector<RefineViewRecord>& finished)> resumed;
  std::function<void(int order, const PlannedView& view)> view_started;
  std::function<void(int step, int steps)> sampler_step;
  // Called once the view's folder and the checkpoint that lists it are on disk: a run stopped
  // from here (an exception, a kill) resumes after this view.
  std::function<void(const RefineViewRecord& record)> view_finished;
};

struct RefineOptions {
  // Continue the run in the run directory after its last complete view (see refine_mesh).
  bool resume = false;
  // The input's name (its path) for run.json and the messages of a refused resume.
  std::string input_name = "the input mesh";
};

struct RefineResult {
  Mesh mesh;  // the exported model, in the input's frame, textured
  std::vector<RefineViewRecord> views;
  ExportStats export_stats;
  double seconds_export = 0.0;
  double seconds_total = 0.0;
  int resumed_views = 0;      // views restored from the run directory (0: a fresh run)
  bool was_complete = false;  // resumed a run that had finished: only the export was redone
};

// Runs the loop on `input` (any frame; normalized internally) with `config`, writing the run
// directory `run_dir` (pipeline/run_directory.hpp lists its files): run.json (input and config
// fingerprints), config.yaml, views.json, checkpoint.json after every view, one folder per refined
// view, then refined.glb and summary.png. Before the loop, a probe file checks that `run_dir` is
// writable. Every file is written atomically, so a failure never leaves a half-written one.
//
// Fresh run (options.resume false): `run_dir` must not exist or be empty.
// Resume (options.resume true): continues after the last view that checkpoint.json lists and
// gives the same result as an uninterrupted run with the same input and config (byte-identical
// files; the records' timings aside). View folders the checkpoint does not list (a run killed
// between writing a folder and its checkpoint) and temporary files are removed and redone. A
// missing or empty `run_dir` starts a fresh run there (with a warning), so that `--resume` can be
// given on every call of a script; a run that had finished re-exports (result.was_complete). The
// input must have the fingerprint stored in run.json and the config the stored one (same
// config_to_yaml text), else InputError naming the input files and hashes, or the config keys
// that differ.
//
// Throws InputError for a bad config or input (a mesh without faces, or with non-finite
// positions), a non-empty `run_dir` without resume, or a refused resume; IoError (with the path
// and the system's reason) when the run directory cannot be written or a write fails during the
// run (disk full, file size limit): the views finished before it stay, and a resume continues.
RefineResult refine_mesh(const Mesh& input, const RefineConfig& config,
                         const std::filesystem::path& run_dir,
                         const RefineCallbacks& callbacks = {}, const RefineOptions& options = {});

}  // namespace e3d
