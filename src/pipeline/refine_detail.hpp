#pragma once
// Internal to the refinement loop (pipeline/refine*.cpp): the loop's state, one view's work, and
// the geometry stages of a view (refine_geometry.cpp), which refine.cpp sequences.

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <vector>

#include "backends/backend.hpp"
#include "core/camera.hpp"
#include "core/image.hpp"
#include "core/mesh.hpp"
#include "geometry/displacement.hpp"
#include "pipeline/config.hpp"
#include "pipeline/refine.hpp"
#include "pipeline/run_directory.hpp"
#include "render/gbuffer.hpp"
#include "texture/projection_texture.hpp"
#include "views/planner.hpp"

namespace e3d::refine_detail {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

inline double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// The seed of view `order`: the run's seed mixed with the view index (DESIGN.md section 2), so
// that a run is reproducible and every view draws its own stream (splitmix64 finalizer).
inline std::uint64_t view_seed(std::uint64_t run_seed, int order) {
  std::uint64_t z = run_seed + 0x9e3779b97f4a7c15ULL * static_cast<std::uint64_t>(order + 1);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

inline bool displacement_fusion(const RefineConfig& c) { return c.fusion.method == "displacement"; }

struct Loop {
  Loop(const RefineConfig& c, const RunDirectory& dir, const RefineCallbacks& cb)
      : config(c),
        run(dir),
        callbacks(cb),
        resolution(c.run.resolution),
        geometry(!c.run.texture_only),
        projection(c.texture),
        refined_projection(projection),
        residual_projection(projection) {}

  const RefineConfig& config;
  const RunDirectory& run;
  const RefineCallbacks& callbacks;
  int resolution = 512;
  bool geometry = true;                          // not texture-only
  Mesh base;                                     // the normalized input
  Mesh current;                                  // M_i
  std::shared_ptr<const MeshRenderer> renderer;  // of `current`
  std::optional<ViewPlanner> planner;
  ProjectionTexture projection;
  RefinedProjection refined_projection;    // of `projection`: shown over a textured mesh
  ResidualProjection residual_projection;  // of `projection`: added to a textured mesh's colour
  std::vector<Camera> projection_cameras;
  std::vector<Mesh> patches;
  std::vector<Camera> patch_cameras;
  std::optional<Image> reference;
  std::optional<Image> reference_depth;  // the reference view's depth control (H×W×1)
  RunCheckpoint checkpoint;              // counts, flags and the records of the finished views
  // The fusion whose mesh.rawmesh the current view's fusion made obsolete (−1: none): a resume
  // reads only the last fusion's, so the older copy goes once the new checkpoint is on disk.
  int superseded_fusion = -1;
  // The run's models, built once (backends/registry.hpp) and used by every view.
  std::unique_ptr<Backend> backend;
  // Displacement fusion: which view moved each position last (geometry/displacement.hpp).
  DisplacementState displacement;
  bool warned_face_cap = false;
};

// What one refined view produced (empty layers where a stage did not run).
struct ViewWork {
  GBuffer g;
  ViewAssessment assessment;
  Camera camera;
  Image render_rgb, refined_rgb, refined;
  Image base;  // the own colour refined from (texture.residual), empty without it
  Image pred, base_n, blend, depth_out, filter;
  Image pred_null;            // detail normals of the render itself (fusion.detail_null "render")
  Image region, delta_depth;  // displacement fusion: φ and Δz
  Image geometric_n;          // displacement fusion: the current mesh's face normals
  Mesh patch;
  bool did_geometry = false;
  bool fused = false;
  bool set_reference = false;  // this view's refined_rgb became the reference
  Image depth_control;         // the view's depth conditioning (render/depth_control.hpp)
  ViewContext context;         // what the backend is told about the view
};

// Predicted normals → L0 base → blend; then, for the Poisson fusion, regularized BiNI → filter →
// patch (refine_geometry.cpp).
void refine_geometry(Loop& loop, ViewWork& w, RefineViewRecord& rec);
// Fusion by residual displacement: only what the view asks changes.
void displace(Loop& loop, ViewWork& w, RefineViewRecord& rec, int order);
// Fusion by Poisson of the current mesh with every patch so far.
void fuse(Loop& loop, ViewWork& w, RefineViewRecord& rec, int order);

}  // namespace e3d::refine_detail
