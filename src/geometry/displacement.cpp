#include "geometry/displacement.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "core/error.hpp"
#include "geometry/change_region.hpp"
#include "geometry/mesh_topology.hpp"
#include "geometry/residual_integration.hpp"
#include "geometry/subdivision.hpp"
#include "geometry/welded_normals.hpp"

namespace e3d {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

constexpr char kMagic[8] = {'E', '3', 'D', 'D', 'I', 'S', 'P', '2'};
// λ's floor with a free boundary: a part of R with no anchor would otherwise leave Δz's constant
// undetermined (a singular system); this pulls it toward 0 without bending what the gradients say
// (per pixel the pull is a thousandth of one gradient edge's; its length scale 1/√λ is ~30 px).
constexpr double kFreeBoundaryLambda = 1e-3;
constexpr char kMagicV1[8] = {'E', '3', 'D', 'D', 'I', 'S', 'P', '1'};

bool layer_ok(const Image& im, int h, int w, int c) {
  return im.height() == h && im.width() == w && im.channels() == c;
}

void check_inputs(const Mesh& mesh, const DisplacementView& view, const DisplacementState& state,
                  const DisplacementOptions& o) {
  const GBuffer& g = view.render;
  const int h = g.camera.height;
  const int w = g.camera.width;
  if (mesh.faces.empty()) throw InputError("displace_view: the mesh has no faces");
  if (h <= 0 || w <= 0 ||
      g.face_id.size() != static_cast<std::size_t>(h) * static_cast<std::size_t>(w) ||
      !layer_ok(g.depth, h, w, 1) || !layer_ok(g.foreground, h, w, 1) ||
      !layer_ok(g.cosine, h, w, 1) || !layer_ok(g.normal, h, w, 3)) {
    throw InputError("displace_view: the render's layers do not match its camera (" +
                     std::to_string(w) + "×" + std::to_string(h) +
                     "); pass a MeshRenderer G-buffer of the mesh");
  }
  if (!layer_ok(view.target_normals, h, w, 3) || !layer_ok(view.null_normals, h, w, 3) ||
      !layer_ok(view.refine_mask, h, w, 1)) {
    throw InputError(
        "displace_view: target and null normals must be H×W×3 and the refinement mask H×W×1 of "
        "the render's size " +
        std::to_string(w) + "×" + std::to_string(h));
  }
  const auto faces = static_cast<std::int32_t>(mesh.faces.size());
  for (const std::int32_t f : g.face_id) {
    if (f >= faces) {
      throw InputError("displace_view: the render holds face " + std::to_string(f) +
                       " but the mesh has " + std::to_string(faces) +
                       " faces; render the mesh that is displaced");
    }
  }
  if (!view.far_render.face_id.empty() &&
      (view.far_render.camera.width != w || view.far_render.camera.height != h ||
       !layer_ok(view.far_render.position, h, w, 3))) {
    throw InputError("displace_view: the far-side render must be of the view's size");
  }
  if (!state.cosine.empty() && state.cosine.size() != mesh.positions.size()) {
    throw InputError("displace_view: the displacement state has " +
                     std::to_string(state.cosine.size()) + " entries for " +
                     std::to_string(mesh.positions.size()) +
                     " positions; pass the state that came with this mesh (or an empty one)");
  }
  if (!(o.epsilon >= 0.0) || !(o.max_edge_pixels > 0.0) || o.max_faces < 1 ||
      o.max_subdivision_rounds < 0 || !(o.depth_tolerance_pixels >= 0.0) ||
      !(o.max_thickness_fraction >= 0.0 && o.max_thickness_fraction <= 1.0) ||
      !(o.phong_shape >= 0.0 && o.phong_shape <= 1.0) || o.max_flip_halvings < 0 ||
      !(o.anchor_weight >= 0.0 && std::isfinite(o.anchor_weight))) {
    throw InputError(
        "displace_view: epsilon, anchor_weight and depth_tolerance_pixels must be ≥ 0 (and "
        "finite), max_edge_pixels > 0, "
        "max_faces ≥ 1, max_thickness_fraction and phong_shape in [0, 1], round and halving "
        "counts ≥ 0");
  }
}

// Bilinear lookup of an H×W×1 pixel-centre grid at continuous pixel coordinates; 0 off the image.
float bilinear(const Image& im, double px, double py) {
  const double u = px - 0.5;
  const double v = py - 0.5;
  const int x0 = static_cast<int>(std::floor(u));
  const int y0 = static_cast<int>(std::floor(v));
  const double fx = u - x0;
  const double fy = v - y0;
  const auto at = [&](int y, int x) {
    return (y < 0 || x < 0 || y >= im.height() || x >= im.width()) ? 0.0 : double{im.at(y, x)};
  };
  return static_cast<float>((1 - fy) * ((1 - fx) * at(y0, x0) + fx * at(y0, x0 + 1)) +
                            fy * ((1 - fx) * at(y0 + 1, x0) + fx * at(y0 + 1, x0 + 1)));
}

Eigen::Vector3d cross_of(const Mesh& m, const Eigen::Vector3i& t) {
  const Eigen::Vector3d a = m.positions[static_cast<std::size_t>(t[0])].cast<double>();
  const Eigen::Vector3d b = m.positions[static_cast<std::size_t>(t[1])].cast<double>();
  const Eigen::Vector3d c = m.positions[static_cast<std::size_t>(t[2])].cast<double>();
  return (b - a).cross(c - a);
}

// Faces whose corners include a welded vertex with flag set.
std::vector<int> faces_touching(const Mesh& m, const Weld& weld,
                                const std::vector<std::uint8_t>& flag) {
  std::vector<int> out;
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    const Eigen::Vector3i& t = m.faces[f];
    for (int k = 0; k < 3; ++k) {
      if (flag[static_cast<std::size_t>(weld.id[static_cast<std::size_t>(t[k])])]) {
        out.push_back(static_cast<int>(f));
        break;
      }
    }
  }
  return out;
}

struct FlipGuard {
  std::int64_t halvings = 0;
  int rounds = 0;
};

// The flip guard: a face of `around` whose normal would reverse halves the steps of its moving
// vertices (max_halvings rounds), then sets them to 0, until no face flips. Only faces around
// vertices whose step changed are checked again. `place(v, p)` is the position that position p of
// welded vertex v would take with step[v]. Sequential, in face order: deterministic.
template <typename Place>
FlipGuard guard_flips(const Mesh& m, const Weld& weld, const std::vector<int>& around,
                      int max_halvings, std::vector<double>& step, Place&& place) {
  const auto nw = static_cast<std::size_t>(weld.count);
  const auto welded = [&](int f, int k) {
    return static_cast<std::size_t>(
        weld.id[static_cast<std::size_t>(m.faces[static_cast<std::size_t>(f)][k])]);
  };
  // Faces of `around` per welded vertex (CSR), and their normals before the move.
  std::vector<int> offset(nw + 1, 0);
  for (const int f : around) {
    for (int k = 0; k < 3; ++k) ++offset[welded(f, k) + 1];
  }
  for (std::size_t v = 0; v < nw; ++v) offset[v + 1] += offset[v];
  std::vector<int> incident(static_cast<std::size_t>(offset[nw]));
  {
    std::vector<int> fill(offset.begin(), offset.end() - 1);
    for (const int f : around) {
      for (int k = 0; k < 3; ++k) incident[static_cast<std::size_t>(fill[welded(f, k)]++)] = f;
    }
  }
  std::vector<Eigen::Vector3d> before(m.faces.size());
  for (const int f : around)
    before[static_cast<std::size_t>(f)] = cross_of(m, m.faces[static_cast<std::size_t>(f)]);

  FlipGuard out;
  std::vector<int> check = around;
  std::vector<int> flipped;
  std::vector<std::size_t> changed;
  std::vector<int> stamp(m.faces.size(), -1);
  std::vector<int> vertex_stamp(nw, -1);
  for (int round = 0; !check.empty(); ++round) {
    flipped.clear();
    for (const int f : check) {
      const Eigen::Vector3d a = place(welded(f, 0), m.faces[static_cast<std::size_t>(f)][0]);
      const Eigen::Vector3d b = place(welded(f, 1), m.faces[static_cast<std::size_t>(f)][1]);
      const Eigen::Vector3d c = place(welded(f, 2), m.faces[static_cast<std::size_t>(f)][2]);
      const Eigen::Vector3d& n0 = before[static_cast<std::size_t>(f)];
      if (n0.squaredNorm() > 0.0 && !((b - a).cross(c - a).dot(n0) > 0.0)) flipped.push_back(f);
    }
    if (flipped.empty()) break;
    out.rounds = round + 1;
    const bool halve = round < max_halvings;
    changed.clear();
    for (const int f : flipped) {
      for (int k = 0; k < 3; ++k) {
        const std::size_t v = welded(f, k);
        // A vertex changes once per round, however many of its faces flip.
        if (step[v] == 0.0 || vertex_stamp[v] == round) continue;
        vertex_stamp[v] = round;
        changed.push_back(v);
      }
    }
    for (const std::size_t v : changed) {
      step[v] = halve ? 0.5 * step[v] : 0.0;
      if (halve) ++out.halvings;
    }
    check.clear();
    for (const std::size_t v : changed) {
      for (int j = offset[v]; j < offset[v + 1]; ++j) {
        const int f = incident[static_cast<std::size_t>(j)];
        if (stamp[static_cast<std::size_t>(f)] == round) continue;
        stamp[static_cast<std::size_t>(f)] = round;
        check.push_back(f);
      }
    }
    std::sort(check.begin(), check.end());
  }
  return out;
}

// Per welded vertex of the view: where it projects, and whether the view sees it there.
struct VertexView {
  double px = 0.0, py = 0.0;
  double depth = 0.0;
  float cosine = 0.0f;
  int pixel = -1;  // y·W + x of the pixel containing it when that pixel is in R and it is seen
};

// The pixel y·W + x that contains the view-space point q (rot · (p − centre)) when it lies in
// `region` and the render sees it there: its depth within depth_tolerance_pixels plus the render's
// depth slope at that pixel, in pixels. −1 otherwise.
int seen_pixel(const GBuffer& render, const Image& region, const Eigen::Vector3d& q,
               const DisplacementOptions& options) {
  const int w = render.camera.width;
  const int h = render.camera.height;
  const double ps = pixel_size(render.camera);
  const int ix = static_cast<int>(std::floor(0.5 * w + q.x() / ps));
  const int iy = static_cast<int>(std::floor(0.5 * h - q.y() / ps));
  if (ix < 0 || iy < 0 || ix >= w || iy >= h || !(region.at(iy, ix) > 0.5f)) return -1;
  const float* nr = render.normal.pixel(iy, ix);
  const double slope = std::sqrt(double{nr[0]} * nr[0] + double{nr[1]} * nr[1]) /
                       std::max(double{nr[2]}, options.min_normal_z);
  const double tolerance = (options.depth_tolerance_pixels + slope) * ps;
  if (!(std::abs(-q.z() - render.depth.at(iy, ix)) <= tolerance)) return -1;
  return iy * w + ix;
}

// The anchors of the solve: anchor_weight at the pixel of each input position (index below
// `input_positions`) that lies in R and that the render sees there (its depth within one pixel
// plus the render's slope of the rendered depth, as for moving vertices below); 0 elsewhere.
Image anchor_image(const Mesh& mesh, std::size_t input_positions, const GBuffer& render,
                   const Image& region, const DisplacementOptions& options) {
  const Camera& camera = render.camera;
  Image out(camera.height, camera.width, 1, 0.0f);
  if (!(options.anchor_weight > 0.0)) return out;
  const Eigen::Matrix3d rot = view_rotation(camera);
  const Eigen::Vector3d centre = camera_position(camera);
  const std::size_t n = std::min(input_positions, mesh.positions.size());
  for (std::size_t i = 0; i < n; ++i) {
    const int pixel =
        seen_pixel(render, region, rot * (mesh.positions[i].cast<double>() - centre), options);
    if (pixel >= 0)
      out.data()[static_cast<std::size_t>(pixel)] = static_cast<float>(options.anchor_weight);
  }
  return out;
}

}  // namespace

Camera opposite_camera(const Camera& camera) {
  Camera c = camera;
  c.yaw_deg = camera.yaw_deg + 180.0;
  c.pitch_deg = -camera.pitch_deg;
  return c;
}

std::vector<std::uint8_t> serialize_state(const DisplacementState& state) {
  constexpr std::size_t kHeader = sizeof(kMagic) + 16;
  std::vector<std::uint8_t> out(kHeader + 4 * state.cosine.size());
  std::memcpy(out.data(), kMagic, sizeof(kMagic));
  const std::uint64_t n = state.cosine.size();
  for (int b = 0; b < 8; ++b) {
    out[sizeof(kMagic) + b] = static_cast<std::uint8_t>(n >> (8 * b));
    out[sizeof(kMagic) + 8 + b] = static_cast<std::uint8_t>(state.input_positions >> (8 * b));
  }
  for (std::size_t i = 0; i < state.cosine.size(); ++i) {
    const auto bits = std::bit_cast<std::uint32_t>(state.cosine[i]);
    for (int b = 0; b < 4; ++b) {
      out[kHeader + 4 * i + static_cast<std::size_t>(b)] =
          static_cast<std::uint8_t>(bits >> (8 * b));
    }
  }
  return out;
}

DisplacementState deserialize_state(std::span<const std::uint8_t> bytes) {
  const bool v2 =
      bytes.size() >= sizeof(kMagic) && std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) == 0;
  const bool v1 =
      bytes.size() >= sizeof(kMagic) && std::memcmp(bytes.data(), kMagicV1, sizeof(kMagicV1)) == 0;
  const std::size_t header = sizeof(kMagic) + (v2 ? 16 : 8);
  if ((!v1 && !v2) || bytes.size() < header) {
    throw InputError(
        "displacement state: not a state record (the magic \"E3DDISP2\" is missing or the "
        "header is cut short); the file was not written by serialize_state");
  }
  const auto u64_at = [&](std::size_t at) {
    std::uint64_t v = 0;
    for (int b = 0; b < 8; ++b)
      v |= std::uint64_t{bytes[at + static_cast<std::size_t>(b)]} << (8 * b);
    return v;
  };
  const std::uint64_t n = u64_at(sizeof(kMagic));
  DisplacementState state;
  state.input_positions = v2 ? u64_at(sizeof(kMagic) + 8) : 0;
  const std::size_t payload = bytes.size() - header;
  if (n > payload / 4 || payload != 4 * n) {
    throw InputError("displacement state: the record holds " + std::to_string(payload) +
                     " bytes of data for " + std::to_string(n) +
                     " entries (truncated or trailing bytes)");
  }
  if (state.input_positions > n) {
    throw InputError("displacement state: " + std::to_string(state.input_positions) +
                     " input positions for " + std::to_string(n) + " entries");
  }
  state.cosine.resize(static_cast<std::size_t>(n));
  for (std::size_t i = 0; i < state.cosine.size(); ++i) {
    std::uint32_t bits = 0;
    for (int b = 0; b < 4; ++b) {
      bits |= std::uint32_t{bytes[header + 4 * i + static_cast<std::size_t>(b)]} << (8 * b);
    }
    state.cosine[i] = std::bit_cast<float>(bits);
  }
  return state;
}

DisplacementResult displace_view(const Mesh& mesh, const DisplacementView& view,
                                 DisplacementState& state, const DisplacementOptions& options) {
  const auto t_start = Clock::now();
  check_inputs(mesh, view, state, options);
  const GBuffer& render = view.render;
  const Camera& camera = render.camera;
  const int h = camera.height;
  const int w = camera.width;
  const double ps = pixel_size(camera);
  DisplacementResult result;
  DisplacementStats& st = result.stats;
  st.faces_in = st.faces_out = static_cast<std::int64_t>(mesh.faces.size());
  st.vertices_in = st.vertices_out = static_cast<std::int64_t>(mesh.positions.size());
  const auto finish = [&] {
    st.seconds_total = seconds_since(t_start);
    return result;
  };

  // ---- Region and residual.
  auto t0 = Clock::now();
  ChangeRegionOptions ro;
  ro.min_cosine = options.min_cosine;
  ro.margin_pixels = options.margin_pixels;
  ro.feather_pixels = options.feather_pixels;
  ro.discontinuity_pixels = options.discontinuity_pixels;
  ro.min_normal_z = options.min_normal_z;
  const ChangeRegion region = change_region(render, view.refine_mask, ro);
  const ResidualGradients g = residual_gradients(view.target_normals, view.null_normals,
                                                 region.mask, options.min_normal_z, view.rule);
  result.region = region.weight;
  result.delta_depth = Image(h, w, 1, 0.0f);
  st.region_pixels = region.pixels;
  const bool any_residual =
      std::any_of(g.u.data().begin(), g.u.data().end(), [](float v) { return v != 0.0f; }) ||
      std::any_of(g.v.data().begin(), g.v.data().end(), [](float v) { return v != 0.0f; });
  st.seconds_region = seconds_since(t0);
  result.mesh = mesh;
  if (!any_residual) return finish();

  // ---- Δz on R.
  t0 = Clock::now();
  ResidualSolveOptions so;
  so.lambda = options.lambda;
  so.cg_tolerance = options.cg_tolerance;
  so.max_cg_iterations = options.max_cg_iterations;
  so.threads = options.threads;
  so.free_boundary = options.free_boundary;
  if (so.free_boundary) so.lambda = std::max(so.lambda, kFreeBoundaryLambda);
  const std::size_t input_positions = state.cosine.empty()
                                          ? mesh.positions.size()
                                          : static_cast<std::size_t>(state.input_positions);
  const Image anchors = anchor_image(mesh, input_positions, render, region.mask, options);
  const ResidualSolveResult solved =
      integrate_residual(g, region.mask, so, options.anchor_weight > 0.0 ? &anchors : nullptr);
  st.cg_iterations = solved.cg_iterations;
  st.cg_relative_residual = solved.relative_residual;
  // φ·Δz in pixels (what vertices sample), the active pixels, and the faces they hit.
  Image offset(h, w, 1, 0.0f);
  Image active(h, w, 1, 0.0f);
  std::vector<std::uint8_t> selected(mesh.faces.size(), 0);
  bool any_offset = false;
  const auto eps = static_cast<float>(options.epsilon);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const float dz = solved.delta.at(y, x);
      result.delta_depth.at(y, x) = static_cast<float>(dz * ps);
      offset.at(y, x) = region.weight.at(y, x) * dz;
      any_offset = any_offset || offset.at(y, x) != 0.0f;
      if (region.mask.at(y, x) > 0.5f &&
          (std::abs(g.u.at(y, x)) > eps || std::abs(g.v.at(y, x)) > eps || std::abs(dz) > eps)) {
        active.at(y, x) = 1.0f;
        ++st.active_pixels;
        selected[static_cast<std::size_t>(render.face_at(y, x))] = 1;
      }
    }
  }
  st.seconds_solve = seconds_since(t0);
  if (!any_offset) return finish();

  // ---- Resolution where it is needed.
  t0 = Clock::now();
  SubdivisionOptions sub_options;
  sub_options.max_edge_pixels = options.max_edge_pixels;
  sub_options.max_faces = options.max_faces;
  sub_options.max_rounds = options.max_subdivision_rounds;
  sub_options.phong_shape = options.phong_shape;
  const Weld input_weld = weld_positions(mesh);
  const std::vector<Eigen::Vector3f> smooth = options.phong_shape > 0.0
                                                  ? welded_shading_normals(mesh, input_weld)
                                                  : std::vector<Eigen::Vector3f>{};
  SubdivisionResult sub =
      subdivide_in_view(mesh, input_weld, camera, active, selected, sub_options, smooth);
  st.faces_split = sub.faces_split;
  st.edges_split = sub.edges_split;
  st.subdivision_rounds = sub.rounds;
  st.cap_hit = sub.cap_hit;
  Mesh& m = sub.mesh;
  const Weld& weld = sub.weld;
  std::vector<float> settled = state.cosine;
  settled.resize(mesh.positions.size(), 0.0f);
  // Where each position would be on the input's facets (midpoints of midpoints): what the render
  // saw, for the visibility test, when Phong midpoints lie off the facets.
  std::vector<Eigen::Vector3f> flat(mesh.positions);
  for (const Eigen::Vector2i& p : sub.position_parents) {
    const auto a = static_cast<std::size_t>(p[0]);
    const auto b = static_cast<std::size_t>(p[1]);
    settled.push_back(std::min(settled[a], settled[b]));
    flat.push_back(0.5f * (flat[a] + flat[b]));
  }
  st.seconds_subdivide = seconds_since(t0);

  // ---- Which welded vertices move, and by how much.
  t0 = Clock::now();
  const auto nw = static_cast<std::size_t>(weld.count);
  std::vector<int> rep(nw, -1);
  for (std::size_t i = 0; i < m.positions.size(); ++i) {
    int& r = rep[static_cast<std::size_t>(weld.id[i])];
    if (r < 0) r = static_cast<int>(i);
  }
  std::vector<Eigen::Vector3d> normal_sum(nw, Eigen::Vector3d::Zero());
  for (const auto& t : m.faces) {
    const Eigen::Vector3d n = cross_of(m, t);
    for (int k = 0; k < 3; ++k)
      normal_sum[static_cast<std::size_t>(weld.id[static_cast<std::size_t>(t[k])])] += n;
  }
  const Eigen::Matrix3d rot = view_rotation(camera);
  const Eigen::Vector3d centre = camera_position(camera);
  const Eigen::Vector3d dir = view_direction(camera);
  std::vector<VertexView> vv(nw);
  std::vector<int> seen;
  for (std::size_t v = 0; v < nw; ++v) {
    const Eigen::Vector3d p = m.positions[static_cast<std::size_t>(rep[v])].cast<double>();
    const Eigen::Vector3d q = rot * (p - centre);
    VertexView& o = vv[v];
    o.px = 0.5 * w + q.x() / ps;
    o.py = 0.5 * h - q.y() / ps;
    o.depth = -q.z();
    const Eigen::Vector3d qf =
        rot * (flat[static_cast<std::size_t>(rep[v])].cast<double>() - centre);
    const int pixel = seen_pixel(render, region.mask, qf, options);
    if (pixel < 0) continue;
    const int iy = pixel / w;
    const int ix = pixel % w;
    const double len = normal_sum[v].norm();
    if (!(len > 0.0)) continue;
    const Eigen::Vector3d nv = normal_sum[v] / len;
    const Eigen::Vector3d hit =
        face_normal(mesh, static_cast<std::size_t>(render.face_at(iy, ix))).cast<double>();
    if (!(nv.dot(hit) > 0.0)) continue;  // a surface facing the other way: the back of a part
    o.cosine = static_cast<float>(std::min(1.0, std::abs(nv.dot(dir))));
    o.pixel = iy * w + ix;
    seen.push_back(static_cast<int>(v));
  }
  st.vertices_in_region = static_cast<std::int64_t>(seen.size());
  const std::vector<std::uint8_t> locked = locked_vertices(m, weld, seen);

  std::vector<double> step(nw, 0.0);
  std::vector<std::uint8_t> moving(nw, 0);
  bool any_inward = false;
  for (const int vi : seen) {
    const auto v = static_cast<std::size_t>(vi);
    if (locked[v]) {
      ++st.vertices_locked;
      continue;
    }
    if (vv[v].cosine < settled[static_cast<std::size_t>(rep[v])]) {
      ++st.vertices_kept_by_state;
      continue;
    }
    // The one place where pixel units become world units.
    step[v] = static_cast<double>(bilinear(offset, vv[v].px, vv[v].py)) * ps;
    moving[v] = step[v] != 0.0 ? 1 : 0;
    any_inward = any_inward || step[v] > 0.0;
  }

  // Thickness: the far side along the same ray, from the opposite camera.
  if (any_inward) {
    GBuffer far_local;
    const GBuffer* far = &view.far_render;
    if (far->face_id.empty()) {
      far_local = MeshRenderer(mesh).render(opposite_camera(camera));
      far = &far_local;
    }
    for (const int vi : seen) {
      const auto v = static_cast<std::size_t>(vi);
      if (!(step[v] > 0.0)) continue;
      const Eigen::Vector3d p = m.positions[static_cast<std::size_t>(rep[v])].cast<double>();
      const Eigen::Vector2d fp = world_to_pixel(far->camera, p);
      const int fx = static_cast<int>(std::floor(fp.x()));
      const int fy = static_cast<int>(std::floor(fp.y()));
      if (fx < 0 || fy < 0 || fx >= w || fy >= h) continue;
      // The far hit bounds the vertex only where it is the back of a part: a face turned away
      // from this camera. An open sheet's far hit is the sheet itself (turned toward it).
      const std::int32_t far_face = far->face_at(fy, fx);
      if (far_face < 0 || far_face == render.face_id[static_cast<std::size_t>(vv[v].pixel)] ||
          !(face_normal(mesh, static_cast<std::size_t>(far_face)).cast<double>().dot(dir) > 0.0)) {
        continue;
      }
      const float* fpos = far->position.pixel(fy, fx);
      const double far_depth = (Eigen::Vector3d(fpos[0], fpos[1], fpos[2]) - centre).dot(dir);
      const double limit = options.max_thickness_fraction * std::max(0.0, far_depth - vv[v].depth);
      if (step[v] > limit) {
        step[v] = limit;
        ++st.vertices_thickness_limited;
      }
    }
  }

  // Flip guard on the faces around moving vertices, with the final float coordinates.
  std::vector<int> around = faces_touching(m, weld, moving);
  // The float coordinates a step gives, computed from the welded vertex's representative so that
  // coincident positions get the same bits. The flip guard checks these, not the double ones.
  const auto moved = [&](std::size_t v) {
    const Eigen::Vector3d p = m.positions[static_cast<std::size_t>(rep[v])].cast<double>();
    return Eigen::Vector3f((p + step[v] * dir).cast<float>());
  };
  const auto place = [&](std::size_t v, int position) -> Eigen::Vector3d {
    return step[v] != 0.0 ? moved(v).cast<double>()
                          : m.positions[static_cast<std::size_t>(position)].cast<double>();
  };
  const FlipGuard guard = guard_flips(m, weld, around, options.max_flip_halvings, step, place);
  st.flip_halvings = guard.halvings;
  st.flip_rounds = guard.rounds;

  std::vector<std::uint8_t> dirty(nw, 0);
  for (std::size_t v = 0; v < nw; ++v) {
    if (!moving[v]) continue;
    if (step[v] == 0.0) {
      ++st.vertices_zeroed;
      continue;
    }
    ++st.vertices_moved;
    st.max_step = std::max(st.max_step, std::abs(step[v]));
  }
  // New coordinates first: moved() reads the representative, which the loop below overwrites.
  std::vector<Eigen::Vector3f> target(nw);
  for (std::size_t v = 0; v < nw; ++v) {
    if (step[v] != 0.0) target[v] = moved(v);
  }
  for (std::size_t i = 0; i < m.positions.size(); ++i) {
    const auto v = static_cast<std::size_t>(weld.id[i]);
    if (step[v] == 0.0) continue;
    m.positions[i] = target[v];
    // Moves below epsilon do not claim the vertex: rounding noise of a view that asks for
    // nothing there must not shut out the views after it.
    if (std::abs(step[v]) > options.epsilon * ps) settled[i] = vv[v].cosine;
  }
  st.seconds_move = seconds_since(t0);

  t0 = Clock::now();
  if (st.vertices_moved > 0 && m.has_normals()) {
    for (const int f : around) {
      for (int k = 0; k < 3; ++k) {
        dirty[static_cast<std::size_t>(
            weld.id[static_cast<std::size_t>(m.faces[static_cast<std::size_t>(f)][k])])] = 1;
      }
    }
    recompute_corner_normals(m, weld, dirty);
  }
  st.seconds_normals = seconds_since(t0);

  st.faces_out = static_cast<std::int64_t>(m.faces.size());
  st.vertices_out = static_cast<std::int64_t>(m.positions.size());
  // A mesh that changed (moved or only subdivided) takes its state along, with the input's count.
  if (st.vertices_moved > 0 || st.faces_out != st.faces_in || !state.cosine.empty()) {
    state.cosine = std::move(settled);
    state.input_positions = input_positions;
  }
  result.mesh = std::move(m);
  return finish();
}

}  // namespace e3d
