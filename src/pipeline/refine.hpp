#pragma once
// The refinement loop (DESIGN.md section 1; paper section 4, supplementary A.3): view by view,
// render → refinement mask → HFS-SDEdit on the two-view grid → cut-out → (significant and minor
// views) detail normals → L0-smoothed base normals → UDN blend → regularized BiNI with the
// rendered depth prior and the λ2 "kept" mask → reliability filter → patch → fusion by Poisson →
// projection texture updated with the refined image → next view; then export (decimate, atlas,
// bake, pad) in the input's original frame. Every stage is a library function; this file only
// sequences them and writes the run directory (DESIGN.md section 9).
//
// Deviations, stated where they are made in refine.cpp: the first refined view has no reference
// half (the paper puts the next planned view's coarse render there and refines the whole grid);
// the projection texture starts with the coarse renders of the main schedule (unrefined, weight
// 1e−8), so that every surface the main views see has a colour after the first fusion.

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
  int order = 0;                 // position in the run (0, 1, ...), skipped views included
  ViewAngles angles;
  std::string source;            // "main" or "candidate"
  RefineType type = RefineType::kSkip;
  double score = 0.0;            // at the view's full resolution
  std::string folder;            // relative to the run directory; empty for skipped views
  std::map<std::string, double> seconds;  // render, plan, sampler, normals, bini, fusion, projection
  int bini_outer_iterations = 0;
  bool bini_converged = false;
  std::int64_t patch_vertices = 0;
  std::int64_t mesh_faces = 0;   // after this view
};

struct RefineCallbacks {
  std::function<void(int order, const PlannedView& view)> view_started;
  std::function<void(int step, int steps)> sampler_step;
  std::function<void(const RefineViewRecord& record)> view_finished;
};

struct RefineResult {
  Mesh mesh;  // the exported model, in the input's frame, textured
  std::vector<RefineViewRecord> views;
  ExportStats export_stats;
  double seconds_export = 0.0;
  double seconds_total = 0.0;
};

// Runs the loop on `input` (any frame; normalized internally) with `config`, writing the run
// directory `run_dir` (created; it must not exist or be empty). Throws InputError for a bad config
// or input (a mesh without faces, or with non-finite positions), IoError when the run directory
// cannot be written; the views finished before an error stay in the run directory.
RefineResult refine_mesh(const Mesh& input, const RefineConfig& config,
                         const std::filesystem::path& run_dir,
                         const RefineCallbacks& callbacks = {});

}  // namespace e3d
