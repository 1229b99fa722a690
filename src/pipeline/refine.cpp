#include "pipeline/refine.hpp"

#include <omp.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "backends/registry.hpp"
#include "core/atomic_write.hpp"
#include "core/contact_sheet.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/image_ops.hpp"
#include "core/mesh_check.hpp"
#include "core/transform.hpp"
#include "diffusion/sampler.hpp"
#include "diffusion/schedule.hpp"
#include "geometry/bini.hpp"
#include "geometry/displacement.hpp"
#include "geometry/fusion.hpp"
#include "geometry/l0_smoothing.hpp"
#include "geometry/normal_blend.hpp"
#include "geometry/reliability_filter.hpp"
#include "geometry/simplify.hpp"
#include "geometry/unproject.hpp"
#include "io/mesh_io.hpp"
#include "pipeline/refine_detail.hpp"
#include "pipeline/run_directory.hpp"
#include "pipeline/run_state.hpp"
#include "render/depth_control.hpp"
#include "render/gbuffer.hpp"
#include "texture/bake.hpp"
#include "texture/projection_texture.hpp"

namespace e3d {
using namespace refine_detail;
namespace {

namespace fs = std::filesystem;
// run.threads for every OpenMP region of the run, the caller's count restored afterwards. The
// result does not depend on it (reductions run in fixed blocks or sequentially; Poisson, whose
// sums are scheduling-dependent, keeps one thread).
class ThreadCount {
 public:
  explicit ThreadCount(int threads) : previous_(omp_get_max_threads()) {
    if (threads > 0) omp_set_num_threads(threads);
  }
  ~ThreadCount() { omp_set_num_threads(previous_); }
  ThreadCount(const ThreadCount&) = delete;
  ThreadCount& operator=(const ThreadCount&) = delete;

 private:
  int previous_;
};

// The refined image cut out with the rendered silhouette (DESIGN.md section 5, last item): RGB
// from the sampler, alpha the render's coverage (our sampler keeps the silhouette, so no
// segmenter is needed).
Image cut_out(const Image& rgb, const Image& render_rgba) {
  Image out(rgb.height(), rgb.width(), 4);
  const float* s = rgb.data().data();
  const float* r = render_rgba.data().data();
  float* d = out.data().data();
  const std::size_t n = static_cast<std::size_t>(rgb.height()) * rgb.width();
  for (std::size_t i = 0; i < n; ++i) {
    const float a = r[4 * i + 3];
    for (int c = 0; c < 3; ++c) d[4 * i + c] = a > 0.0f ? s[3 * i + c] : 1.0f;
    d[4 * i + 3] = a;
  }
  return out;
}

Image normals_to_color(const Image& normals, const Image& foreground) {
  Image out(normals.height(), normals.width(), 3);
  for (std::size_t i = 0; i < foreground.data().size(); ++i) {
    for (int c = 0; c < 3; ++c) {
      out.data()[3 * i + c] =
          foreground.data()[i] > 0.5f ? 0.5f * (normals.data()[3 * i + c] + 1.0f) : 1.0f;
    }
  }
  return out;
}

// The planner's options are the config's, with the run's seed.
PlannerOptions planner_options(const RefineConfig& c) {
  PlannerOptions o = c.views.planner;
  o.seed = c.run.seed;
  return o;
}

SamplerOptions sampler_options(const RefineConfig& c, const Backend& backend, RefineType type,
                               std::uint64_t seed) {
  SamplerOptions o = backend.sampler_defaults();
  o.method = parse_method(c.run.method);
  if (c.sampler.steps) o.steps = *c.sampler.steps;
  if (c.sampler.strength) o.strength = *c.sampler.strength;
  if (c.sampler.filter_sigma) o.filter_sigma = *c.sampler.filter_sigma;
  if (c.sampler.color_fix_sigma) o.color_fix_sigma = *c.sampler.color_fix_sigma;
  if (c.sampler.blend_until_step) o.blend_until_step = *c.sampler.blend_until_step;
  if (c.sampler.time_shift) o.time_shift = *c.sampler.time_shift;
  if (c.sampler.swap_until) {
    o.swap_until = *c.sampler.swap_until;
  } else if (c.sampler.steps || c.sampler.strength) {
    // Keep the built-in share of swapped steps (the first 80% of the executed ones) when the
    // step count or the strength moves the start (as `elevate3d enhance` does).
    o.swap_until = swap_until_for_share(o.steps, o.strength);
  }
  if (type == RefineType::kNegligible) {
    // DESIGN.md section 4: plain SDEdit at strength 0.4 inside the mask.
    o.method = SamplingMethod::sdedit;
    o.strength = c.views.negligible_strength;
  }
  o.seed = seed;
  return o;
}

bool has_any_texture(const Mesh& m) {
  if (m.has_colors()) return true;
  return std::any_of(m.materials.begin(), m.materials.end(),
                     [](const Material& mt) { return mt.base_color_texture != nullptr; });
}

// ---- The loop's state.

// Everything the backends are built from (backends/backend.hpp), from the run config: the one
// place a run's backend is configured. The reference model (run.reference), when given, is read
// and placed in the normalized input's frame with the input's own normalization `to_unit`, so
// that a degraded copy and its source line up.
BackendConfig backend_config(const RefineConfig& c, const Similarity& to_unit) {
  BackendConfig bc;
  bc.self_exemplars = true;  // the view's own render: the built-in prior's exemplars
  bc.patch = c.builtin;
  bc.relief = c.normals;
  bc.remote = remote_options(c);
  if (!c.run.reference.empty()) {
    Mesh reference = read_mesh(c.run.reference);
    sanitize_mesh(reference, "the reference model '" + c.run.reference + "'");
    apply_similarity(reference, to_unit);
    bc.reference_mesh = std::make_shared<const Mesh>(std::move(reference));
  }
  return bc;
}

// Deviation (see refine.hpp): the main schedule's coarse renders of the input seed the projection
// texture, unrefined.
void seed_projection(Loop& loop) {
  for (const ViewAngles& a : loop.planner->options().main_views) {
    const Camera cam = loop.planner->camera_for(a, loop.resolution, loop.resolution);
    RenderOptions ro;
    ro.supersample = true;
    const GBuffer g = loop.renderer->render(cam, ro);
    loop.projection.add_view({cam, g.color, g.depth, false});
    loop.projection_cameras.push_back(cam);
  }
}

// Whether the refined views change the mesh's own colour (the residual blend of
// texture/projection_texture.hpp) rather than replace it: texture.residual, on a mesh whose
// colour is its texture (UVs, no vertex colours).
bool residual_colour(const RefineConfig& config, const Mesh& mesh) {
  return config.texture.residual && mesh.has_uvs() && !mesh.has_colors();
}

// The residual blend's null for a view: the current mesh's own colour at `cam`, rendered as the
// loop renders its views (supersampled).
GBuffer own_colour_render(const Loop& loop, const Camera& cam) {
  RenderOptions ro;
  ro.supersample = true;
  return loop.renderer->render(cam, ro);
}

// The view's refined image replaces the projection view of the same camera (a main view seeded
// by seed_projection), or is added as a new one, with `base` (empty or the own colour it was
// refined from; see residual_colour).
void project_refined(Loop& loop, const Camera& cam, const Image& refined, const Image& depth,
                     const Image& base) {
  const auto same_camera = [&](const Camera& c) {
    return c.width == cam.width && c.height == cam.height &&
           std::abs(c.yaw_deg - cam.yaw_deg) < 1e-9 && std::abs(c.pitch_deg - cam.pitch_deg) < 1e-9;
  };
  int index = -1;
  for (std::size_t j = 0; j < loop.projection_cameras.size(); ++j) {
    if (same_camera(loop.projection_cameras[j])) index = static_cast<int>(j);
  }
  if (index < 0) {
    loop.projection.add_view({cam, refined, depth, true}, base);
    loop.projection_cameras.push_back(cam);
  } else {
    loop.projection.set_image(index, refined, true, base);
  }
}

// The surface moved: every projection view's depth map (the occlusion test of the projection) is
// re-rendered from the current mesh. A view's base stays the render its image was refined from:
// the change it holds is the models' per pixel, and it lands on the surface the depth map shows.
// A mesh that lost its UVs (Poisson) has no own colour left to change: the bases go.
void rerender_projection_depths(Loop& loop) {
  const bool residual = residual_colour(loop.config, loop.current);
  for (std::size_t j = 0; j < loop.projection_cameras.size(); ++j) {
    const int index = static_cast<int>(j);
    loop.projection.set_depth(index, loop.renderer->render(loop.projection_cameras[j]).depth);
    if (!residual && loop.projection.has_base(index)) loop.projection.set_base(index, {});
  }
}

// Rebuilds the state after the checkpoint's last view from the files its views' folders hold:
// the fused mesh of the last fusion, the planner (schedule position and refined set), the
// projection texture (seeded as in a fresh run, then every refined image in order), the patches
// and the reference. Depth maps are re-rendered from the current mesh: the loop's own depth maps
// are renders of the mesh they were made on, and every fusion re-renders all of them, so each one
// equals a render of the current mesh (depth is one sample per pixel, with or without
// supersampling). The planner's refined views up to the last fusion had their depth re-rendered
// by set_mesh (mark_refined without a depth map renders the same); later ones keep the loop's.
void restore_loop(Loop& loop, const RunCheckpoint& checkpoint) {
  const auto folder = [&](const CheckpointView& v) { return loop.run.view(v.record.folder); };
  if (checkpoint.last_fusion_order >= 0) {
    const auto& fused = checkpoint.views.at(static_cast<std::size_t>(checkpoint.last_fusion_order));
    loop.current = read_raw_mesh(folder(fused).mesh_raw());
    if (displacement_fusion(loop.config)) {
      const std::string bytes = read_file(folder(fused).displacement_state());
      loop.displacement = deserialize_state(std::span<const std::uint8_t>(
          reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()));
    }
    loop.renderer = std::make_shared<const MeshRenderer>(loop.current);
    const PlannerOptions po = loop.planner->options();
    loop.planner.emplace(loop.current, loop.renderer, po);
  }
  loop.planner->restore(checkpoint.planner);
  for (const CheckpointView& v : checkpoint.views) {
    if (v.record.type == RefineType::kSkip) continue;
    const Image refined = read_raw_image(folder(v).refined_raw());
    Image depth = loop.renderer->render(v.camera).depth;
    Image base;
    if (residual_colour(loop.config, loop.current)) base = read_raw_image(folder(v).base_raw());
    project_refined(loop, v.camera, refined, depth, base);
    if (v.record.order <= checkpoint.last_fusion_order) {
      loop.planner->mark_refined(v.camera);
    } else {
      loop.planner->mark_refined(v.camera, std::move(depth));
    }
    if (v.has_patch) {
      loop.patches.push_back(read_raw_mesh(folder(v).patch_raw()));
      loop.patch_cameras.push_back(v.camera);
    }
    if (!loop.reference) {
      loop.reference = read_raw_image(folder(v).reference_raw());
      loop.reference_depth = read_raw_image(folder(v).reference_depth_raw());
    }
  }
  if (checkpoint.last_fusion_order >= 0) rerender_projection_depths(loop);
  loop.checkpoint = checkpoint;
  // A run killed after a checkpoint but before it removed the fused mesh that checkpoint
  // superseded (finish_view) left that mesh.rawmesh behind: only the last fusion's belongs.
  for (const CheckpointView& v : checkpoint.views) {
    if (v.record.order == checkpoint.last_fusion_order) continue;
    std::error_code ec;
    fs::remove(folder(v).mesh_raw(), ec);
  }
  // A run killed after its checkpoint but before views.json or cameras.json ends with all three.
  loop.run.write_records(loop.checkpoint);
}

// checkpoint.json (everything a resume needs besides the view folders), views.json and
// cameras.json, rewritten after every view.
void write_checkpoint(const Loop& loop) { loop.run.write_records(loop.checkpoint); }

void finish_view(Loop& loop, const RefineViewRecord& rec, const Camera& camera, bool has_patch) {
  loop.checkpoint.views.push_back({rec, camera, has_patch});
  loop.checkpoint.next_order = rec.order + 1;
  if (rec.type != RefineType::kSkip) ++loop.checkpoint.refined_count;
  loop.checkpoint.planner = loop.planner->state();
  write_checkpoint(loop);
  if (loop.superseded_fusion >= 0) {
    // Raw fused meshes are large (tens of MB at the defaults); mesh.ply stays for people.
    const auto& old = loop.checkpoint.views.at(static_cast<std::size_t>(loop.superseded_fusion));
    std::error_code ec;
    fs::remove(loop.run.view(old.record.folder).mesh_raw(), ec);
    loop.superseded_fusion = -1;
  }
  if (loop.callbacks.view_finished) loop.callbacks.view_finished(rec);
}

// HFS-SDEdit on [reference | view] (or the render itself for geometry-only runs), with the
// view's depth control laid out like the grid: [reference depth | view depth].
void refine_texture(Loop& loop, ViewWork& w, int order) {
  const RefineConfig& config = loop.config;
  w.refined_rgb = w.render_rgb;
  if (!config.run.geometry_only) {
    SamplerInput si;
    si.image = w.render_rgb;
    si.prompt = "Orthographic camera. A two-view image grid. Image with a white background. " +
                config.run.prompt;
    // Significant views are refined whole; minor and negligible ones inside the mask only.
    if (w.assessment.type != RefineType::kSignificant) si.mask = w.assessment.mask;
    if (loop.reference) {
      si.reference = *loop.reference;
      si.reference_depth = *loop.reference_depth;
    }
    si.depth = w.depth_control;
    const Backend& backend = *loop.backend;
    const std::unique_ptr<VelocityModel> velocity = backend.velocity_for(w.context);
    const SamplerOptions so =
        sampler_options(config, backend, w.assessment.type, view_seed(config.run.seed, order));
    const SampleResult sr = sample(backend.codec(), *velocity, si, so, [&](const StepInfo& s) {
      if (loop.callbacks.sampler_step) loop.callbacks.sampler_step(s.step + 1, s.steps);
      return true;
    });
    w.refined_rgb = sr.image;
  }
  w.refined = cut_out(w.refined_rgb, w.g.color);
}

// The view's folder, written atomically: the files for people, and the raw state a resume reads.
void write_view_folder(const Loop& loop, const ViewWork& w, const RefineViewRecord& rec) {
  with_write_reason([&] {
    write_directory_atomically(loop.run.view(rec.folder).path(), [&](const fs::path& tmp) {
      const ViewFolder dir(tmp);
      write_image(dir.render(), w.g.color);
      write_image(dir.mask(), w.assessment.mask);
      if (loop.reference && loop.checkpoint.refined_count > 0) {
        write_image(dir.grid(), hconcat(*loop.reference, w.render_rgb));
      }
      write_image(dir.depth_control(), w.depth_control);
      write_image(dir.refined(), w.refined);
      write_image(dir.depth_prior(), w.g.depth, BitDepth::kFloat);
      write_raw_image(dir.refined_raw(), w.refined);
      if (!w.base.empty()) write_raw_image(dir.base_raw(), w.base);
      if (w.set_reference) {
        write_raw_image(dir.reference_raw(), *loop.reference);
        write_raw_image(dir.reference_depth_raw(), *loop.reference_depth);
      }
      if (w.did_geometry) {
        write_image(dir.normals_pred(), normals_to_color(w.pred, w.g.foreground));
        if (!w.blend.empty()) {  // the Poisson fusion's
          write_image(dir.normals_base(), normals_to_color(w.base_n, w.g.foreground));
          write_image(dir.normals_blend(), normals_to_color(w.blend, w.g.foreground));
        }
        if (!w.depth_out.empty()) write_image(dir.depth(), w.depth_out, BitDepth::kFloat);
        if (!w.filter.empty()) write_image(dir.filter_mask(), w.filter);
        if (!w.region.empty()) {
          write_image(dir.change_region(), w.region);
          write_image(dir.delta_depth(), w.delta_depth, BitDepth::kFloat);
        }
        if (!w.patch.faces.empty()) {
          write_ply(dir.patch(), w.patch);
          write_raw_mesh(dir.patch_raw(), w.patch);
        }
        if (w.fused) {
          write_ply(dir.mesh(), loop.current);
          write_raw_mesh(dir.mesh_raw(), loop.current);
          if (displacement_fusion(loop.config)) {
            const std::vector<std::uint8_t> state = serialize_state(loop.displacement);
            write_file_atomically(
                dir.displacement_state(),
                std::span<const char>(reinterpret_cast<const char*>(state.data()), state.size()));
          }
        }
      }
    });
  });
}

// One planned view, start to finish. Returns false when the planner has no view left.
bool run_view(Loop& loop) {
  const int order = loop.checkpoint.next_order;
  auto t0 = Clock::now();
  const std::optional<PlannedView> pv = loop.planner->next_view();
  if (!pv) return false;
  RefineViewRecord rec;
  rec.order = order;
  rec.angles = pv->angles;
  rec.source = pv->source == PlannedView::Source::kMainSchedule ? "main" : "candidate";
  if (loop.callbacks.view_started) loop.callbacks.view_started(order, *pv);
  rec.seconds["plan"] = seconds_since(t0);

  // ---- Render M_i (projection colour once the mesh has lost its UVs).
  t0 = Clock::now();
  ViewWork w;
  w.camera = loop.planner->camera_for(pv->angles, loop.resolution, loop.resolution);
  RenderOptions ro;
  ro.supersample = true;
  if (!loop.current.has_uvs() && !loop.current.has_colors()) {
    ro.surface_color = &loop.projection;
  } else if (loop.current.has_uvs() && loop.checkpoint.refined_count > 0) {
    // M_i's colour is the projection of the refined views (DESIGN.md section 7) over the mesh's
    // own texture: by default the change they make to it (residual_colour), else their colours
    // where they see it.
    ro.surface_color = residual_colour(loop.config, loop.current)
                           ? static_cast<const SurfaceColorSource*>(&loop.residual_projection)
                           : &loop.refined_projection;
    ro.surface_color_over_texture = true;
  }
  w.g = loop.renderer->render(w.camera, ro);
  rec.seconds["render"] = seconds_since(t0);

  t0 = Clock::now();
  w.assessment = loop.planner->assess(w.g);
  rec.seconds["plan"] += seconds_since(t0);
  rec.score = w.assessment.score;
  rec.type = w.assessment.type;
  if (rec.type == RefineType::kSkip) {
    finish_view(loop, rec, w.camera, false);
    return true;
  }

  w.render_rgb = over_white(w.g.color);
  w.depth_control = disparity_control(w.g.depth);
  w.context.image = w.render_rgb;
  w.context.reference = loop.reference;
  w.context.camera = w.camera;
  w.context.render = &w.g;
  if (displacement_fusion(loop.config)) {
    w.geometric_n = face_normal_image(w.g, loop.current);
    w.context.geometric_normals = &w.geometric_n;
  }
  if (residual_colour(loop.config, loop.current)) {
    // The residual blend's null, on the mesh the view is refined on: the render itself while it
    // shows the own colour alone (no refined view yet), else a render of it.
    t0 = Clock::now();
    w.base =
        loop.checkpoint.refined_count == 0 ? w.g.color : own_colour_render(loop, w.camera).color;
    rec.seconds["render"] += seconds_since(t0);
  }
  try {
    t0 = Clock::now();
    refine_texture(loop, w, order);
    rec.seconds["sampler"] = seconds_since(t0);

    if (loop.geometry && rec.type != RefineType::kNegligible) {
      refine_geometry(loop, w, rec);
      if (displacement_fusion(loop.config)) {
        displace(loop, w, rec, order);
      } else if (!w.patch.faces.empty()) {
        fuse(loop, w, rec, order);
      }
    }
  } catch (const BackendError& e) {
    // The models failed (a worker down, timing out or breaking the contract): nothing of this
    // view is on disk, the finished ones and their checkpoint are, so the run resumes here.
    const std::size_t done = loop.checkpoint.views.size();
    throw BackendError("view " + std::to_string(order + 1) + " (yaw " +
                       std::to_string(std::lround(pv->angles.yaw_deg)) + ", pitch " +
                       std::to_string(std::lround(pv->angles.pitch_deg)) + "): " + e.what() +
                       ". The run directory '" + loop.run.root().string() + "' keeps the " +
                       std::to_string(done) + " finished view" + (done == 1 ? "" : "s") +
                       ": once the models answer again, run the same command with --resume to "
                       "continue");
  }

  // ---- Projection texture and planner.
  t0 = Clock::now();
  project_refined(loop, w.camera, w.refined, w.g.depth, w.base);
  loop.planner->mark_refined(w.camera, w.g.depth);
  if (w.fused) {
    // The planner's visibility maps too are re-rendered from the fused mesh.
    rerender_projection_depths(loop);
    loop.planner->set_mesh(loop.current, loop.renderer);
  }
  if (!loop.reference) {
    loop.reference = w.refined_rgb;
    loop.reference_depth = w.depth_control;
    w.set_reference = true;
  }
  rec.seconds["projection"] = seconds_since(t0);
  rec.mesh_faces = static_cast<std::int64_t>(loop.current.faces.size());

  rec.folder = RunDirectory::view_folder_name(order, pv->angles);
  write_view_folder(loop, w, rec);
  finish_view(loop, rec, w.camera, !w.patch.faces.empty());
  return true;
}

// What bake_into_input_uvs bakes into `mesh`'s own textures: the residual blend's change of them
// (residual_colour), or the projection's colours.
const SurfaceColorSource& exported_colour(const Loop& loop, const Mesh& mesh) {
  if (residual_colour(loop.config, mesh)) return loop.residual_projection;
  return loop.projection;
}

// Export (decimate, atlas, bake, pad) in the input's frame.
Mesh export_model(const Loop& loop, const Mesh& input, const Similarity& to_unit,
                  ExportStats* stats) {
  const RefineConfig& config = loop.config;
  const Similarity to_original = to_unit.inverse();
  ExportOptions eo = config.output.options;
  if (!loop.checkpoint.geometry_changed && loop.base.has_uvs()) {
    // Texture-only (or no view changed the geometry): keep the input's UVs, topology and
    // materials, re-baking their textures from the projection.
    BakeOptions bo = eo.bake;
    Mesh out = bake_into_input_uvs(loop.base, exported_colour(loop, loop.base), bo, &stats->bake);
    // The input's own positions, not the round trip through the normalization: with its UVs
    // and faces, the output's geometry buffers are then the input's, byte for byte.
    out.positions = input.positions;
    return out;
  }
  if (config.output.keep_uvs && loop.current.has_uvs()) {
    // The displaced mesh still carries the input's UV layout (subdivided) and materials: decimate
    // it keeping its seams, re-bake its own textures at their sizes, no new atlas.
    const auto t0 = Clock::now();
    Mesh m = loop.current;
    if (static_cast<std::int64_t>(m.faces.size()) > config.output.options.export_faces) {
      SimplifyOptions so;
      so.face_fraction = static_cast<double>(config.output.options.export_faces) /
                         static_cast<double>(m.faces.size());
      m = simplify_mesh(m, so);
    }
    if (!m.has_normals()) compute_vertex_normals(m);  // as make_export_mesh does
    stats->seconds_decimate = seconds_since(t0);
    stats->faces = static_cast<std::int64_t>(m.faces.size());
    Mesh out = bake_into_input_uvs(m, exported_colour(loop, loop.current), eo.bake, &stats->bake);
    apply_similarity(out, to_original);
    stats->seconds_total = seconds_since(t0);
    return out;
  }
  return make_export_mesh(loop.current, loop.projection, to_original, eo, stats);
}

// summary.png: input vs refined from 4 views.
void write_summary(const Loop& loop, const Mesh& exported, const Similarity& to_unit) {
  Mesh refined_unit = exported;
  apply_similarity(refined_unit, to_unit);
  const MeshRenderer before(loop.base);
  const MeshRenderer after(refined_unit);
  std::vector<ContactSheetTile> tiles;
  for (const double yaw : {0.0, 90.0, 180.0, 270.0}) {
    const Camera c = fit_camera(loop.base, yaw, 20.0, 384, 384);
    RenderOptions ro;
    ro.supersample = true;
    tiles.push_back({before.render(c, ro).color, "input " + std::to_string(static_cast<int>(yaw))});
    tiles.push_back(
        {after.render(c, ro).color, "refined " + std::to_string(static_cast<int>(yaw))});
  }
  with_write_reason([&] { write_image(loop.run.summary(), make_contact_sheet(tiles, 4)); });
}

}  // namespace

RefineResult refine_mesh(const Mesh& input, const RefineConfig& config, const fs::path& run_dir,
                         const RefineCallbacks& callbacks, const RefineOptions& options) {
  const RunDirectory run(run_dir);
  const auto t_run = Clock::now();
  validate_config(config);
  const ThreadCount threads(config.run.threads);
  if (input.faces.empty()) throw InputError("refine: the input mesh has no faces");
  const std::string input_hash = mesh_fingerprint(input);
  const std::optional<RunCheckpoint> resume_from = run.prepare(config, options, input_hash);
  const bool was_complete = resume_from && fs::exists(run.refined_model());

  Loop loop(config, run, callbacks);
  loop.base = input;
  // The library's own check (loaders have run it already): NaN, ranges, degenerate faces.
  sanitize_mesh(loop.base, "the input mesh");
  const Similarity to_unit = normalize_mesh(loop.base);
  if (!has_any_texture(loop.base)) {
    spdlog::warn("refine: the input has no texture or vertex colours; refining its flat colour");
  }
  loop.current = loop.base;
  loop.renderer = std::make_shared<const MeshRenderer>(loop.base);
  loop.planner.emplace(loop.base, loop.renderer, planner_options(config));
  seed_projection(loop);
  loop.backend = make_backend(config.run.backend, backend_config(config, to_unit));

  RefineResult result;
  if (resume_from) {
    restore_loop(loop, *resume_from);
    result.resumed_views = static_cast<int>(loop.checkpoint.views.size());
    result.was_complete = was_complete;
    if (was_complete) {
      spdlog::info("refine --resume: the run in '{}' had finished; exporting it again",
                   run.root().string());
    }
    if (callbacks.resumed) {
      std::vector<RefineViewRecord> done;
      for (const CheckpointView& v : loop.checkpoint.views) done.push_back(v.record);
      callbacks.resumed(done);
    }
  }

  while (config.run.max_views <= 0 || loop.checkpoint.refined_count < config.run.max_views) {
    if (!run_view(loop)) break;
  }
  for (const CheckpointView& v : loop.checkpoint.views) result.views.push_back(v.record);

  const auto t_export = Clock::now();
  result.mesh = export_model(loop, input, to_unit, &result.export_stats);
  result.seconds_export = seconds_since(t_export);
  with_write_reason([&] { write_mesh(run.refined_model(), result.mesh); });
  write_summary(loop, result.mesh, to_unit);
  result.seconds_total = seconds_since(t_run);
  return result;
}

}  // namespace e3d
