// The geometry stages of one view of the refinement loop (pipeline/refine.hpp): normals, BiNI and
// the two fusions; refine.cpp sequences them.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <optional>

#include "geometry/bini.hpp"
#include "geometry/fusion.hpp"
#include "geometry/l0_smoothing.hpp"
#include "geometry/normal_blend.hpp"
#include "geometry/reliability_filter.hpp"
#include "geometry/residual_integration.hpp"
#include "geometry/unproject.hpp"
#include "pipeline/refine_detail.hpp"

namespace e3d::refine_detail {
namespace {

// kept = foreground ∧ ¬mask: the pixels that get λ2 (outside the refinement mask).
Image kept_mask(const Image& mask, const Image& foreground) {
  Image out(mask.height(), mask.width(), 1);
  for (std::size_t i = 0; i < out.data().size(); ++i) {
    out.data()[i] = foreground.data()[i] > 0.5f && mask.data()[i] <= 0.5f ? 1.0f : 0.0f;
  }
  return out;
}

// H×W×3 of the flat view-space normal (0, 0, 1): "no change" for detail normals.
Image flat_normals(int h, int w) {
  Image out(h, w, 3, 0.0f);
  for (std::size_t i = 2; i < out.data().size(); i += 3) out.data()[i] = 1.0f;
  return out;
}

// fusion.detail_surface "shading": the detail normals `d` as relief on the surface the mesh's
// shading normals n_s show (their creases kept: crease_limited_normal_image), not on its faces:
// per foreground pixel the normal whose depth slopes are s(n_s) + g, g the detail's residual
// slope against its null d0 under `rule` (residual_integration.hpp; s(d) itself without a null),
// n_z clamped below at min_z as in the residual; (0, 0, 1) elsewhere.
Image relief_on_shading(const GBuffer& g, const Image& shading, const Image& d, const Image* d0,
                        ResidualRule rule, double min_z) {
  Image out(d.height(), d.width(), 3, 0.0f);
  for (std::size_t i = 0; i < out.pixel_count(); ++i) {
    float* o = out.data().data() + 3 * i;
    if (!(g.foreground.data()[i] > 0.5f)) {
      o[2] = 1.0f;
      continue;
    }
    const auto at = [i](const Image& im) {
      const float* p = im.data().data() + 3 * i;
      return Eigen::Vector3d(p[0], p[1], p[2]);
    };
    const auto s = depth_slope(at(shading), min_z);
    Eigen::Vector2d relief = Eigen::Vector2d::Zero();
    if (const auto t = depth_slope(at(d), min_z); t && !d0) {
      relief = *t;
    } else if (const auto n0 = t ? depth_slope(at(*d0), min_z) : std::nullopt; n0) {
      for (int c = 0; c < 2; ++c) relief[c] = residual_slope((*t)[c], (*n0)[c], rule);
    }
    if (relief.isZero(0.0) || !s) {
      // No relief: the shading normal as it is (so that where it is the face's, the residual
      // against the face normals is exactly 0).
      for (int k = 0; k < 3; ++k) o[k] = shading.data()[3 * i + k];
      continue;
    }
    // depth_slope's (s_u, s_v) = (n_x / n_z, −n_y / n_z): back to a normal.
    const Eigen::Vector2d slope = *s + relief;
    const Eigen::Vector3d n = Eigen::Vector3d(slope[0], -slope[1], 1.0).normalized();
    for (int k = 0; k < 3; ++k) o[k] = static_cast<float>(n[k]);
  }
  return out;
}

// fusion.detail_residual: how the built-in relief's residual is taken against its null.
ResidualRule detail_rule(const RefineConfig& config) {
  return config.fusion.detail_residual == "grow" ? ResidualRule::kGrowOnly
                                                 : ResidualRule::kDifference;
}

// The current mesh changed (a fusion or a displacement): it becomes M̃_i, rendered anew.
void mesh_changed(Loop& loop, ViewWork& w, int order) {
  loop.checkpoint.geometry_changed = true;
  loop.superseded_fusion = loop.checkpoint.last_fusion_order;
  loop.checkpoint.last_fusion_order = order;
  loop.renderer = std::make_shared<const MeshRenderer>(loop.current);
  w.fused = true;
}

}  // namespace

// Predicted normals; then, for the Poisson fusion, L0 base → blend (the run directory shows both)
// → regularized BiNI on the blend → filter → patch. The displacement fusion reads the prediction
// itself (displace below).
void refine_geometry(Loop& loop, ViewWork& w, RefineViewRecord& rec) {
  const RefineConfig& config = loop.config;
  const GBuffer& g = w.g;
  auto t0 = Clock::now();
  w.pred = loop.backend->predict_normals(w.refined_rgb, g.foreground, w.context);
  if (displacement_fusion(config)) {
    if (loop.backend->normals_kind() == NormalsKind::kDetail &&
        config.fusion.detail_null == "render") {
      // The null of the detail residual: the same model's detail normals of the render the
      // view was refined from (displace below). Same input, same normals: a view whose image
      // did not change moves nothing.
      w.pred_null = w.refined_rgb == w.render_rgb
                        ? w.pred
                        : loop.backend->predict_normals(w.render_rgb, g.foreground, w.context);
    }
    // No L0 base and no blend: the displacement reads the prediction itself, and L0 smoothing
    // alone took 2.8–3.8 s of a 1024² view (bench_displacement).
    rec.seconds["normals"] = seconds_since(t0);
    w.did_geometry = true;
    return;
  }
  w.base_n = l0_smooth_normals(g.normal, g.foreground, config.geometry.l0);
  w.blend = blend_normals(w.base_n, w.pred, &g.foreground, config.geometry.blend);
  rec.seconds["normals"] = seconds_since(t0);

  t0 = Clock::now();
  BiniInput bi;
  bi.normals = w.blend;
  bi.mask = g.foreground;
  BiniOptions bo = config.geometry.bini;
  bo.pixel_size = pixel_size(w.camera);
  bo.throw_on_max_iterations = false;
  if (config.run.depth_prior) {
    bi.prior_depth = g.depth;
    bi.kept_mask = kept_mask(w.assessment.mask, g.foreground);
  } else {
    bo.lambda1 = 0.0;
    bo.lambda2 = 0.0;
  }
  const BiniResult br = integrate_bini(bi, bo);
  rec.bini_outer_iterations = br.outer_iterations;
  rec.bini_converged = br.converged;
  w.depth_out = br.depth;
  w.filter = reliability_mask(br.w_u, br.w_v, g.foreground, config.geometry.filter);
  w.patch = patch_mesh(w.depth_out, w.blend, w.filter, w.camera);
  rec.patch_vertices = static_cast<std::int64_t>(w.patch.positions.size());
  rec.seconds["bini"] = seconds_since(t0);
  w.did_geometry = true;
}

// Fusion by residual displacement (geometry/displacement.hpp): only what the view asks changes;
// a view whose predicted normals are the null's leaves the mesh bit-identical.
void displace(Loop& loop, ViewWork& w, RefineViewRecord& rec, int order) {
  const auto t0 = Clock::now();
  DisplacementView dv;
  dv.render = w.g;
  // The residual is the prediction's slope against what "no change" is for this backend: for
  // surface normals the mesh's own surface (its face normals, not its interpolated shading: a
  // coarse mesh's shading bends across flat faces, and a residual against it would bend a flat
  // face the other way and never see the facets a smooth target removes), for detail normals the
  // same model's normals of the unrefined render (fusion.detail_null "render": only the relief the
  // refinement added) or the flat normal ("flat"). Not the UDN blends of both (DESIGN.md section 6
  // writes g = ∇(r) − ∇(r₀)): UDN adds the prediction's n_xy, not its slope n_xy / n_z, so against
  // the mesh's normals it took a fraction cos² of the tilt's change (a quarter at 60°), and a
  // detail map blended against the mesh's own normals asked to flatten the mesh toward the camera.
  // On a degraded spot at 512 px, reference-geometry closed 48% / 36% of the Chamfer / normal-angle
  // gap with the blends and 54% / 49% with this; the built-in full refine at 256 px went from 17.18
  // dB and 28× the LQ's Chamfer to 20.46 dB and 1.004× (bench/RESULTS.md).
  dv.target_normals = w.pred;
  if (loop.backend->normals_kind() == NormalsKind::kDetail &&
      loop.config.fusion.detail_surface == "shading") {
    const Image shading =
        crease_limited_normal_image(w.g, loop.current, loop.config.fusion.shading_crease_deg);
    dv.target_normals =
        relief_on_shading(w.g, shading, w.pred, w.pred_null.empty() ? nullptr : &w.pred_null,
                          detail_rule(loop.config), loop.config.fusion.displacement.min_normal_z);
    dv.null_normals = w.geometric_n;
  } else if (loop.backend->normals_kind() == NormalsKind::kDetail) {
    dv.null_normals =
        w.pred_null.empty() ? flat_normals(w.pred.height(), w.pred.width()) : w.pred_null;
    if (!w.pred_null.empty()) dv.rule = detail_rule(loop.config);
  } else {
    dv.null_normals = w.geometric_n;
  }
  dv.refine_mask = w.assessment.mask;
  dv.far_render = loop.renderer->render(opposite_camera(w.camera));
  DisplacementResult r =
      displace_view(loop.current, dv, loop.displacement, loop.config.fusion.displacement);
  w.region = std::move(r.region);
  w.delta_depth = std::move(r.delta_depth);
  rec.vertices_moved = r.stats.vertices_moved;
  rec.faces_cap_hit = r.stats.cap_hit;
  if (r.stats.cap_hit && !loop.warned_face_cap) {
    spdlog::warn(
        "refine: view {} reached the mesh's face cap (fusion.max_faces = {}); later views "
        "subdivide no further — raise it with --set fusion.max_faces=N for finer detail",
        order + 1, loop.config.fusion.displacement.max_faces);
    loop.warned_face_cap = true;
  }
  if (r.stats.vertices_moved > 0 || r.stats.faces_out != r.stats.faces_in) {
    loop.current = std::move(r.mesh);
    mesh_changed(loop, w, order);
  }
  rec.seconds["fusion"] = seconds_since(t0);
}

// Fusion by Poisson of the current mesh with every patch so far → M̃_i.
void fuse(Loop& loop, ViewWork& w, RefineViewRecord& rec, int order) {
  const RefineConfig& config = loop.config;
  const auto t0 = Clock::now();
  loop.patches.push_back(w.patch);
  loop.patch_cameras.push_back(w.camera);
  FusionOptions fo = config.fusion.poisson;
  fo.seed = view_seed(config.run.seed, order) ^ 0x5bd1e995ULL;
  // One thread: Open3D's PoissonRecon with several threads sums in a scheduling-dependent order, so
  // two runs of the same input differ in the last bits (found by the resume test) and a resumed
  // run could not reproduce an uninterrupted one. One thread is reproducible, and on these busy
  // 2-core machines also faster (FusionOptions::threads).
  fo.threads = 1;
  loop.current = fuse_patches(loop.current, loop.patch_cameras, loop.patches, fo);
  mesh_changed(loop, w, order);
  rec.seconds["fusion"] = seconds_since(t0);
}

}  // namespace e3d::refine_detail
