#include "pipeline/refine.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <optional>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "core/atomic_write.hpp"
#include "core/contact_sheet.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/mesh_check.hpp"
#include "core/transform.hpp"
#include "diffusion/sampler.hpp"
#include "diffusion/schedule.hpp"
#include "geometry/bini.hpp"
#include "geometry/fusion.hpp"
#include "geometry/l0_smoothing.hpp"
#include "geometry/normal_blend.hpp"
#include "geometry/reliability_filter.hpp"
#include "geometry/unproject.hpp"
#include "io/mesh_io.hpp"
#include "models/luminance_relief.hpp"
#include "models/registry.hpp"
#include "render/gbuffer.hpp"
#include "texture/bake.hpp"
#include "texture/projection_texture.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// The seed of view `order`: the run's seed mixed with the view index (DESIGN.md section 2), so
// that a run is reproducible and every view draws its own stream (splitmix64 finalizer).
std::uint64_t view_seed(std::uint64_t run_seed, int order) {
  std::uint64_t z = run_seed + 0x9e3779b97f4a7c15ULL * static_cast<std::uint64_t>(order + 1);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// RGBA render over white → RGB (the images the sampler and the normal predictor see).
Image over_white(const Image& rgba) {
  Image out(rgba.height(), rgba.width(), 3);
  const float* s = rgba.data().data();
  float* d = out.data().data();
  const std::size_t n = static_cast<std::size_t>(rgba.height()) * rgba.width();
  for (std::size_t i = 0; i < n; ++i) {
    const float a = s[4 * i + 3];
    for (int c = 0; c < 3; ++c) d[3 * i + c] = a * s[4 * i + c] + (1.0f - a);
  }
  return out;
}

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

// kept = foreground ∧ ¬mask: the pixels that get λ2 (outside the refinement mask).
Image kept_mask(const Image& mask, const Image& foreground) {
  Image out(mask.height(), mask.width(), 1);
  for (std::size_t i = 0; i < out.data().size(); ++i) {
    out.data()[i] = foreground.data()[i] > 0.5f && mask.data()[i] <= 0.5f ? 1.0f : 0.0f;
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

// [left | right] side by side (same height and channels).
Image side_by_side(const Image& left, const Image& right) {
  const int c = left.channels();
  Image out(left.height(), left.width() + right.width(), c);
  const auto lw = static_cast<std::size_t>(left.width()) * c;
  const auto rw = static_cast<std::size_t>(right.width()) * c;
  for (int y = 0; y < left.height(); ++y) {
    const auto row = static_cast<std::size_t>(y);
    std::copy_n(left.data().data() + row * lw, lw, out.data().data() + row * (lw + rw));
    std::copy_n(right.data().data() + row * rw, rw, out.data().data() + row * (lw + rw) + lw);
  }
  return out;
}

std::string view_folder_name(int order, const ViewAngles& a) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%02d_%+04d_%+03d", order, static_cast<int>(std::lround(a.yaw_deg)),
                static_cast<int>(std::lround(a.pitch_deg)));
  return buf;
}

PlannerOptions planner_options(const RefineConfig& c) {
  PlannerOptions o;
  o.seed = c.run.seed;
  o.pool_size = std::max(1, c.views.candidates);
  o.scoring_resolution = c.views.scoring_resolution;
  o.relative_depth_tolerance = c.views.depth_tolerance;
  o.min_seen_cosine = c.views.min_seen_cosine;
  o.mask.tau = c.views.tau;
  o.mask.close_size = c.views.close;
  o.mask.dilate_size = c.views.dilate;
  o.thresholds.significant = c.views.significant;
  o.thresholds.minor = c.views.minor;
  o.thresholds.negligible = c.views.negligible;
  return o;
}

SamplerOptions sampler_options(const RefineConfig& c, const Backend& backend, RefineType type,
                               std::uint64_t seed) {
  SamplerOptions o = backend.defaults;
  o.method = parse_method(c.run.method);
  if (c.sampler.steps) o.steps = *c.sampler.steps;
  if (c.sampler.strength) o.strength = *c.sampler.strength;
  if (c.sampler.filter_sigma) o.filter_sigma = *c.sampler.filter_sigma;
  if (c.sampler.blend_until_step) o.blend_until_step = *c.sampler.blend_until_step;
  if (c.sampler.time_shift) o.time_shift = *c.sampler.time_shift;
  if (c.sampler.swap_until) {
    o.swap_until = *c.sampler.swap_until;
  } else if (c.sampler.steps || c.sampler.strength) {
    // Keep the built-in share of swapped steps (the first 80% of the executed ones) when the
    // step count or the strength moves the start (as `elevate3d enhance` does).
    const int start = start_index(o.steps, o.strength);
    const int swaps = static_cast<int>(std::lround(0.8 * (o.steps - start)));
    o.swap_until = o.steps - (start + swaps);
  }
  if (type == RefineType::kNegligible) {
    // DESIGN.md section 4: plain SDEdit at strength 0.4 inside the mask.
    o.method = SamplingMethod::sdedit;
    o.strength = c.views.negligible_strength;
  }
  o.seed = seed;
  return o;
}

void write_json(const fs::path& path, const nlohmann::json& j) {
  write_atomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    out << j.dump(2) << "\n";
    if (!out) throw IoError("cannot write '" + path.string() + "'");
  });
}

nlohmann::json record_json(const RefineViewRecord& r) {
  nlohmann::json j;
  j["order"] = r.order;
  j["yaw"] = r.angles.yaw_deg;
  j["pitch"] = r.angles.pitch_deg;
  j["source"] = r.source;
  j["type"] = to_string(r.type);
  j["score"] = r.score;
  j["folder"] = r.folder;
  j["seconds"] = r.seconds;
  j["bini_outer_iterations"] = r.bini_outer_iterations;
  j["bini_converged"] = r.bini_converged;
  j["patch_vertices"] = r.patch_vertices;
  j["mesh_faces"] = r.mesh_faces;
  return j;
}

bool has_any_texture(const Mesh& m) {
  if (m.has_colors()) return true;
  return std::any_of(m.materials.begin(), m.materials.end(),
                     [](const Material& mt) { return mt.base_color_texture != nullptr; });
}

}  // namespace

RefineResult refine_mesh(const Mesh& input, const RefineConfig& config, const fs::path& run_dir,
                         const RefineCallbacks& callbacks) {
  const auto t_run = Clock::now();
  validate_config(config);
  if (input.faces.empty()) throw InputError("refine: the input mesh has no faces");
  if (fs::exists(run_dir) && !(fs::is_directory(run_dir) && fs::is_empty(run_dir))) {
    throw InputError("refine: the run directory '" + run_dir.string() +
                     "' exists and is not empty; give a new one");
  }
  fs::create_directories(run_dir);
  {
    const std::string yaml = config_to_yaml(config);
    write_atomically(run_dir / "config.yaml", [&](const fs::path& tmp) {
      std::ofstream out(tmp, std::ios::binary);
      out << yaml;
      if (!out) throw IoError("cannot write '" + (run_dir / "config.yaml").string() + "'");
    });
  }

  Mesh base = input;
  // The library's own check (loaders have run it already): NaN, ranges, degenerate faces.
  sanitize_mesh(base, "the input mesh");
  const Similarity to_unit = normalize_mesh(base);
  if (!has_any_texture(base)) {
    spdlog::warn("refine: the input has no texture or vertex colours; refining its flat colour");
  }
  const int res = config.run.resolution;
  const bool geometry = !config.run.texture_only;

  auto renderer = std::make_shared<const MeshRenderer>(base);
  ViewPlanner planner(base, renderer, planner_options(config));

  ProjectionOptions popt;
  popt.cos_low = config.texture.cos_low;
  popt.cos_high = config.texture.cos_high;
  popt.unrefined_weight = config.texture.unrefined_weight;
  popt.depth_tolerance_pixels = config.texture.depth_tolerance_pixels;
  ProjectionTexture projection(popt);
  // Deviation (see refine.hpp): the main schedule's coarse renders seed the projection texture.
  std::vector<Camera> projection_cameras;
  for (const ViewAngles& a : planner.options().main_views) {
    const Camera cam = planner.camera_for(a, res, res);
    RenderOptions ro;
    ro.supersample = true;
    const GBuffer g = renderer->render(cam, ro);
    projection.add_view({cam, g.color, g.depth, false});
    projection_cameras.push_back(cam);
  }

  Mesh current = base;
  bool geometry_changed = false;
  std::vector<Mesh> patches;
  std::vector<Camera> patch_cameras;
  std::optional<Image> reference;
  RefineResult result;
  nlohmann::json views_json = nlohmann::json::array();
  const LuminanceReliefPredictor predictor({config.normals.relief_strength,
                                            config.normals.relief_sigma_fine,
                                            config.normals.relief_sigma_coarse});
  int refined_count = 0;
  int order = 0;
  while (true) {
    if (config.run.max_views > 0 && refined_count >= config.run.max_views) break;
    auto t0 = Clock::now();
    const std::optional<PlannedView> pv = planner.next_view();
    if (!pv) break;
    RefineViewRecord rec;
    rec.order = order;
    rec.angles = pv->angles;
    rec.source = pv->source == PlannedView::Source::kMainSchedule ? "main" : "candidate";
    if (callbacks.view_started) callbacks.view_started(order, *pv);
    rec.seconds["plan"] = seconds_since(t0);

    // ---- Render M_i (projection colour once the mesh has lost its UVs).
    t0 = Clock::now();
    const Camera cam = planner.camera_for(pv->angles, res, res);
    RenderOptions ro;
    ro.supersample = true;
    if (!current.has_uvs() && !current.has_colors()) ro.surface_color = &projection;
    const GBuffer g = renderer->render(cam, ro);
    rec.seconds["render"] = seconds_since(t0);

    t0 = Clock::now();
    const ViewAssessment a = planner.assess(g);
    rec.seconds["plan"] += seconds_since(t0);
    rec.score = a.score;
    rec.type = a.type;
    if (a.type == RefineType::kSkip) {
      result.views.push_back(rec);
      views_json.push_back(record_json(rec));
      write_json(run_dir / "views.json", views_json);
      if (callbacks.view_finished) callbacks.view_finished(rec);
      ++order;
      continue;
    }

    // ---- Texture: HFS-SDEdit on [reference | view].
    t0 = Clock::now();
    const Image render_rgb = over_white(g.color);
    Image refined_rgb = render_rgb;
    if (!config.run.geometry_only) {
      BackendConfig bc;
      bc.self_exemplar_source = render_rgb;
      const Backend backend = make_backend(config.run.backend, bc);
      SamplerInput si;
      si.image = render_rgb;
      si.prompt = "Orthographic camera. A two-view image grid. Image with a white background. " +
                  config.run.prompt;
      // Significant views are refined whole; minor and negligible ones inside the mask only.
      if (a.type != RefineType::kSignificant) si.mask = a.mask;
      if (reference) si.reference = *reference;
      const SamplerOptions so =
          sampler_options(config, backend, a.type, view_seed(config.run.seed, order));
      const SampleResult sr = sample(*backend.codec, *backend.velocity, si, so,
                                     [&](const StepInfo& s) {
                                       if (callbacks.sampler_step) {
                                         callbacks.sampler_step(s.step + 1, s.steps);
                                       }
                                       return true;
                                     });
      refined_rgb = sr.image;
    }
    const Image refined = cut_out(refined_rgb, g.color);
    rec.seconds["sampler"] = seconds_since(t0);

    // ---- Geometry (significant and minor views).
    Image pred, base_n, blend, depth_out, filter, w_u, w_v;
    Mesh patch;
    const bool do_geometry = geometry && a.type != RefineType::kNegligible;
    if (do_geometry) {
      t0 = Clock::now();
      pred = predictor.predict(refined_rgb, g.foreground);
      L0Options l0;
      l0.lambda = config.geometry.l0_lambda;
      l0.kappa = config.geometry.l0_kappa;
      l0.beta_max = config.geometry.l0_beta_max;
      base_n = l0_smooth_normals(g.normal, g.foreground, l0);
      NormalBlendOptions nb;
      nb.method = config.geometry.blend == "rnm"        ? NormalBlendMethod::kRnm
                  : config.geometry.blend == "whiteout" ? NormalBlendMethod::kWhiteout
                                                        : NormalBlendMethod::kUdn;
      blend = blend_normals(base_n, pred, &g.foreground, nb);
      rec.seconds["normals"] = seconds_since(t0);

      t0 = Clock::now();
      BiniInput bi;
      bi.normals = blend;
      bi.mask = g.foreground;
      BiniOptions bo;
      bo.k = config.geometry.bini_k;
      bo.cg_tolerance = config.geometry.cg_tolerance;
      bo.outer_tolerance = config.geometry.outer_tolerance;
      bo.max_outer_iterations = config.geometry.max_outer_iterations;
      bo.pixel_size = pixel_size(cam);
      bo.throw_on_max_iterations = false;
      if (config.run.depth_prior) {
        bi.prior_depth = g.depth;
        bi.kept_mask = kept_mask(a.mask, g.foreground);
        bo.lambda1 = config.geometry.lambda1;
        bo.lambda2 = config.geometry.lambda2;
      } else {
        bo.lambda1 = 0.0;
        bo.lambda2 = 0.0;
      }
      const BiniResult br = integrate_bini(bi, bo);
      rec.bini_outer_iterations = br.outer_iterations;
      rec.bini_converged = br.converged;
      depth_out = br.depth;
      w_u = br.w_u;
      w_v = br.w_v;
      ReliabilityOptions rf;
      rf.low = config.geometry.filter_low;
      rf.high = config.geometry.filter_high;
      rf.erosion = config.geometry.filter_erosion;
      filter = reliability_mask(w_u, w_v, g.foreground, rf);
      patch = patch_mesh(depth_out, blend, filter, cam);
      rec.patch_vertices = static_cast<std::int64_t>(patch.positions.size());
      rec.seconds["bini"] = seconds_since(t0);

      if (!patch.faces.empty()) {
        t0 = Clock::now();
        patches.push_back(patch);
        patch_cameras.push_back(cam);
        FusionOptions fo;
        fo.frontal_cosine = config.fusion.frontal_cosine;
        fo.min_island_fraction = config.fusion.min_island_fraction;
        fo.merge_distance_fraction = config.fusion.merge_distance;
        fo.min_component_fraction = config.fusion.min_component_fraction;
        fo.sample_points = config.fusion.points;
        fo.octree_depth = config.fusion.octree_depth;
        fo.density_trim_quantile = config.fusion.density_trim;
        fo.seed = view_seed(config.run.seed, order) ^ 0x5bd1e995ULL;
        current = fuse_patches(current, patch_cameras, patches, fo);
        geometry_changed = true;
        renderer = std::make_shared<const MeshRenderer>(current);
        rec.seconds["fusion"] = seconds_since(t0);
      }
    }

    // ---- Projection texture and planner.
    t0 = Clock::now();
    const auto same_camera = [&](const Camera& c) {
      return c.width == cam.width && c.height == cam.height &&
             std::abs(c.yaw_deg - cam.yaw_deg) < 1e-9 && std::abs(c.pitch_deg - cam.pitch_deg) < 1e-9;
    };
    int index = -1;
    for (std::size_t j = 0; j < projection_cameras.size(); ++j) {
      if (same_camera(projection_cameras[j])) index = static_cast<int>(j);
    }
    if (index < 0) {
      projection.add_view({cam, refined, g.depth, true});
      projection_cameras.push_back(cam);
    } else {
      projection.set_image(index, refined, true);
    }
    planner.mark_refined(cam, g.depth);
    if (geometry_changed && rec.seconds.count("fusion")) {
      // The surface moved: every view's depth map (occlusion of the projection) and the
      // planner's visibility maps are re-rendered from the fused mesh.
      for (std::size_t j = 0; j < projection_cameras.size(); ++j) {
        projection.set_depth(static_cast<int>(j), renderer->render(projection_cameras[j]).depth);
      }
      planner.set_mesh(current, renderer);
    }
    if (!reference) reference = refined_rgb;
    rec.seconds["projection"] = seconds_since(t0);
    rec.mesh_faces = static_cast<std::int64_t>(current.faces.size());

    // ---- The view's folder, written atomically.
    rec.folder = view_folder_name(order, pv->angles);
    write_directory_atomically(run_dir / rec.folder, [&](const fs::path& dir) {
      write_image(dir / "render.png", g.color);
      write_image(dir / "mask.png", a.mask);
      if (reference && refined_count > 0) write_image(dir / "grid.png", side_by_side(*reference, render_rgb));
      write_image(dir / "refined.png", refined);
      write_image(dir / "depth_prior.exr", g.depth, BitDepth::kFloat);
      if (do_geometry) {
        write_image(dir / "normals_pred.png", normals_to_color(pred, g.foreground));
        write_image(dir / "normals_base.png", normals_to_color(base_n, g.foreground));
        write_image(dir / "normals_blend.png", normals_to_color(blend, g.foreground));
        write_image(dir / "depth.exr", depth_out, BitDepth::kFloat);
        write_image(dir / "filter_mask.png", filter);
        if (!patch.faces.empty()) write_ply(dir / "patch.ply", patch);
        if (rec.seconds.count("fusion")) write_ply(dir / "mesh.ply", current);
      }
    });
    ++refined_count;
    result.views.push_back(rec);
    views_json.push_back(record_json(rec));
    write_json(run_dir / "views.json", views_json);
    if (callbacks.view_finished) callbacks.view_finished(rec);
    ++order;
  }

  // ---- Export in the input's frame.
  const auto t_export = Clock::now();
  const Similarity to_original = to_unit.inverse();
  ExportOptions eo;
  eo.export_faces = config.output.faces;
  eo.atlas.resolution = config.output.resolution;
  eo.atlas.gutter = config.output.gutter;
  eo.bake.resolution = config.output.resolution;
  eo.bake.padding_passes = config.output.padding_passes;
  if (!geometry_changed && base.has_uvs()) {
    // Texture-only (or no view changed the geometry): keep the input's UVs, topology and
    // materials, re-baking their textures from the projection.
    BakeOptions bo = eo.bake;
    result.mesh = bake_into_input_uvs(base, projection, bo, &result.export_stats.bake);
    // The input's own positions, not the round trip through the normalization: with its UVs
    // and faces, the output's geometry buffers are then the input's, byte for byte.
    result.mesh.positions = input.positions;
  } else {
    result.mesh = make_export_mesh(current, projection, to_original, eo, &result.export_stats);
  }
  result.seconds_export = seconds_since(t_export);
  write_mesh(run_dir / "refined.glb", result.mesh);

  // ---- summary.png: input vs refined from 4 views.
  {
    Mesh refined_unit = result.mesh;
    apply_similarity(refined_unit, to_unit);
    const MeshRenderer before(base);
    const MeshRenderer after(refined_unit);
    std::vector<ContactSheetTile> tiles;
    for (const double yaw : {0.0, 90.0, 180.0, 270.0}) {
      const Camera c = fit_camera(base, yaw, 20.0, 384, 384);
      RenderOptions ro;
      ro.supersample = true;
      tiles.push_back({before.render(c, ro).color, "input " + std::to_string(static_cast<int>(yaw))});
      tiles.push_back({after.render(c, ro).color, "refined " + std::to_string(static_cast<int>(yaw))});
    }
    write_image(run_dir / "summary.png", make_contact_sheet(tiles, 4));
  }
  result.seconds_total = seconds_since(t_run);
  return result;
}

}  // namespace e3d
