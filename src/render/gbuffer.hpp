#pragma once
// Orthographic G-buffer renderer (DESIGN.md section 3): one ray per pixel centre along the view
// direction, cast with Embree 3 (Debian's libembree3) in coherent 4×4 packets.
//
// Not through Open3D's t::geometry::RaycastingScene, as DESIGN.md planned: Open3D 0.16.1 casts
// every ray with ray mask 0, and Debian 12 builds Embree with EMBREE_RAY_MASK=ON, so on these
// machines every one of its rays misses (bench_render prints its hit rate; the "1M rays in
// 0.066 s" of DESIGN.md section 10 were 1M misses).
//
// Rays. Pixel (x, y) casts the ray from pixel_to_world(camera, {x + 0.5, y + 0.5}, 0) (a point on
// the camera plane) along view_direction(camera) (unit), so the hit distance is the depth. Only
// geometry in front of the camera plane (depth > 0) is seen; with the default camera (distance 1.5)
// that is all of a normalized mesh. Ray casting is two-sided: a ray hits a triangle whichever way
// it is wound.
//
// Back-facing hits. A hit is back-facing when the face's geometric normal (counter-clockwise
// winding, core/mesh.hpp) points away from the camera: an open surface (a leaf, a cloth, a quad)
// seen from behind, the inside of a mesh with holes, or a mesh wound inside out. The renderer
// shades the side that is seen: on back-facing hits the interpolated normal is negated before it is
// written, so the normal layer always describes the visible side (like a two-sided material, and
// like what a normal predictor sees in the image), and the cosine is computed from that flipped
// normal. A caller that needs to know which hits were back-facing compares
// face_normal(mesh, face_id) with view_direction(camera) (back-facing: dot > 0). Near silhouettes
// of coarse meshes an interpolated normal may still point slightly away from the camera (n_z < 0)
// on a front face; it is kept as interpolated and its cosine clamps to 0.

#include <cstdint>
#include <memory>
#include <vector>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "core/mesh.hpp"
#include "render/surface_color.hpp"

namespace e3d {

struct RenderOptions {
  // 2×2 supersampling of the colour output (the other layers stay one sample per pixel centre).
  bool supersample = false;
  // Colour for meshes without UVs (the Poisson meshes of the loop): when set and the mesh has no
  // UVs, the colour layer is source.colors(hit point, world normal of the side seen) instead of
  // vertex colour × factor (no material factor applied); ignored for a mesh with UVs. The hit
  // point is the world position layer's point, the normal the normal layer's turned back to world
  // space (flipped on back-facing hits like it). Called once per 32×32 tile with that tile's hits
  // (with supersampling: its sub-sample hits), from the renderer's OpenMP threads, so the source
  // must be thread-safe; an exception it throws propagates out of render(). Not owned; must outlive
  // the render() call.
  const SurfaceColorSource* surface_color = nullptr;
  // Also for a mesh with UVs: each hit takes the source's colour where the source has one
  // (alpha > 0) and the mesh's own colour (texture × factor) where it has none — a textured mesh
  // shown with the refined views projected over it (the refinement loop's displaced meshes keep
  // the input's UVs). A residual source (surface_color.hpp) is always shown over the mesh's own
  // colour, with or without UVs and this flag: clamp(own + its RGB) where it has one.
  bool surface_color_over_texture = false;
};

// All layers are camera.height × camera.width, row 0 at the top. On background pixels:
// face_id −1, barycentric 0, position 0, normal 0, depth +inf, foreground 0, colour (1, 1, 1, 0),
// cosine 0.
//
// Barycentrics (w0, w1, w2) weight the corners faces[f][0], [1], [2]: the hit point is
// w0·P0 + w1·P1 + w2·P2 (Embree's hit (u, v) is (w1, w2); a test pins this down).
//
// Colour: where the face's material has a base-colour texture and the mesh has UVs, the bilinear
// texture lookup (texture_sample.hpp, the material's wrap modes) × base_color_factor; else, where
// the mesh has vertex colours, the interpolated colour (alpha 1) × base_color_factor; else the
// factor alone. Alpha is the material alpha (texture alpha × factor alpha). With supersampling the
// four samples (x + 0.25|0.75, y + 0.25|0.75) are averaged premultiplied, alpha = mean of the
// sample alphas (the coverage, for opaque materials) and RGB the straight colour of the covered
// samples; a pixel may then have colour alpha > 0 while its centre sample (foreground) missed.
// With RenderOptions::surface_color (mesh without UVs) each hit's colour is the source's, as it
// returns it (alpha 0 where it has none); supersampled, the four sub-samples' source colours are
// averaged by the same rule (a pixel whose covered samples all have alpha 0 gets (1, 1, 1, 0)).
struct GBuffer {
  Camera camera;
  std::vector<std::int32_t> face_id;  // H·W face indices into the mesh, row-major
  Image barycentric;                  // H×W×3 weights of the face's corners 0, 1, 2 (sum to 1)
  Image position;                     // H×W×3 world-space hit point
  Image normal;      // H×W×3 view-space unit interpolated normal of the side seen (see above)
  Image depth;       // H×W×1 view-space depth, world units, +inf on background
  Image foreground;  // H×W×1 1 where a ray hit the mesh, else 0
  Image color;       // H×W×4 RGBA, straight alpha: texture × factor, vertex colour × factor, or
                     // the surface-colour source's colour (see above)
  Image cosine;      // H×W×1 clamp(n · d, 0, 1), d from the surface toward the camera

  [[nodiscard]] std::int32_t face_at(int y, int x) const {
    return face_id[static_cast<std::size_t>(y) * static_cast<std::size_t>(camera.width) +
                   static_cast<std::size_t>(x)];
  }
};

// A mesh prepared for rendering: the ray-casting scene (BVH) is built once here and reused by
// every render() call. render() is const and may be called concurrently from several threads on
// one renderer (the scene is committed in the constructor; casting only reads it). Each call
// spreads 32×32 pixel tiles over the OpenMP threads, each casting and shading its tiles as 4×4 ray
// packets (no memory besides the G-buffer itself, but for a per-tile batch of hit points when a
// surface-colour source colours them).
class MeshRenderer {
 public:
  // Copies what it needs from `mesh` (shares the textures). Meshes without normals get smooth
  // area-weighted normals (compute_vertex_normals). Throws InputError for a mesh with no faces, a
  // non-finite position, or index arrays that are out of range or inconsistently sized (the
  // invariants sanitize_mesh establishes); BackendError if Embree fails to build the scene.
  explicit MeshRenderer(const Mesh& mesh);
  ~MeshRenderer();
  // Movable, not copyable; a moved-from renderer may only be assigned to or destroyed.
  MeshRenderer(MeshRenderer&&) noexcept;
  MeshRenderer& operator=(MeshRenderer&&) noexcept;

  // Throws InputError for a camera with a non-positive size or zoom (or one over
  // Image::kMaxPixels), BackendError if Embree reports an error.
  [[nodiscard]] GBuffer render(const Camera& camera, const RenderOptions& options = {}) const;
  // The same into `out`, reusing its layers when they already have the camera's size (every
  // pixel of every layer is rewritten), else allocating them. Rendering many views at one
  // resolution this way skips the allocation, which dominates large renders on these machines
  // (fresh pages cost more to touch than the ray casting: bench/RESULTS.md). Same throws.
  void render(const Camera& camera, GBuffer& out, const RenderOptions& options = {}) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One-shot convenience: builds a MeshRenderer and renders one view.
GBuffer render_gbuffer(const Mesh& mesh, const Camera& camera, const RenderOptions& options = {});

// View-space normals as an H×W×3 colour image (n + 1) / 2 (DESIGN.md section 2) on the foreground,
// white (1, 1, 1) on the background.
Image normal_to_color(const GBuffer& gbuffer);
// Depth as an H×W×1 grey image: (depth − near) / (far − near) over the foreground, near and far its
// smallest and largest foreground depth (so the nearest point is 0 = black and the farthest 1; a
// foreground of one depth is all 0); the background is 1 (white).
Image depth_to_gray(const GBuffer& gbuffer);

// The geometric (face) normals of `mesh`, the mesh `g` was rendered from, at each covered pixel:
// view space, unit, turned to the side seen (as the normal layer is); 0 on the background. The
// normal layer interpolates vertex normals, which on a coarse mesh bend across flat faces; this
// is the surface the mesh actually has.
[[nodiscard]] Image face_normal_image(const GBuffer& g, const Mesh& mesh);

// The mesh's shading normals at each covered pixel with its creases kept: per face, a corner
// normal more than `crease_deg` degrees from the face's normal is taken as the face normal (that
// corner belongs to a surface on the other side of an edge the mesh's faces do not resolve), the
// corners are interpolated with the pixel's barycentrics and normalized. A face each of whose
// corners is beyond `crease_deg` or within 0.06° of it gets face_normal_image's value bit for bit.
// 180 gives the normal layer's interpolation, 0 face_normal_image. A decimated curved surface
// keeps its smooth normals (its corners bend from their faces by less than the crease angle); a
// flat cap whose rim vertices average the cap and the side does not bend into a dome. View space,
// unit, turned to the side seen; 0 on the background. Meshes without normals use
// compute_vertex_normals' (as MeshRenderer does). Throws InputError for crease_deg outside
// [0, 180] or non-finite.
[[nodiscard]] Image crease_limited_normal_image(const GBuffer& g, const Mesh& mesh,
                                                double crease_deg);

}  // namespace e3d
