#pragma once
// Orthographic G-buffer renderer (DESIGN.md section 3), by Embree ray casting through Open3D's
// t::geometry::RaycastingScene: one ray per pixel centre along the view direction.

#include <cstdint>
#include <memory>
#include <vector>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "core/mesh.hpp"

namespace e3d {

struct RenderOptions {
  // 2×2 supersampling of the colour output (the other layers stay one sample per pixel centre).
  bool supersample = false;
};

// All layers are camera.height × camera.width, row 0 at the top. On background pixels:
// face_id −1, barycentric 0, position 0, normal 0, depth +inf, foreground 0, colour (1, 1, 1, 0),
// cosine 0.
struct GBuffer {
  Camera camera;
  std::vector<std::int32_t> face_id;  // H·W face indices into the mesh, row-major
  Image barycentric;  // H×W×3 weights of the face's corners 0, 1, 2 (sum to 1)
  Image position;     // H×W×3 world-space hit point
  Image normal;       // H×W×3 view-space unit interpolated normal (x right, y up, z to camera)
  Image depth;        // H×W×1 view-space depth, world units, +inf on background
  Image foreground;   // H×W×1 1 where a ray hit the mesh, else 0
  Image color;        // H×W×4 RGBA, straight alpha: texture × factor, or vertex colour × factor
  Image cosine;       // H×W×1 clamp(n · d, 0, 1), d from the surface toward the camera

  [[nodiscard]] std::int32_t face_at(int y, int x) const {
    return face_id[static_cast<std::size_t>(y) * static_cast<std::size_t>(camera.width) +
                   static_cast<std::size_t>(x)];
  }
};

// A mesh prepared for rendering: the ray-casting scene (BVH) is built once here and reused by
// every render() call. Thread-compatible: render() is const and may be called concurrently.
class MeshRenderer {
 public:
  // Copies what it needs from `mesh` (shares the textures). Meshes without normals get smooth
  // area-weighted normals. Throws InputError for a mesh with no faces.
  explicit MeshRenderer(const Mesh& mesh);
  ~MeshRenderer();
  MeshRenderer(MeshRenderer&&) noexcept;
  MeshRenderer& operator=(MeshRenderer&&) noexcept;

  [[nodiscard]] GBuffer render(const Camera& camera, const RenderOptions& options = {}) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One-shot convenience: builds a MeshRenderer and renders one view.
GBuffer render_gbuffer(const Mesh& mesh, const Camera& camera, const RenderOptions& options = {});

// View-space normals as an 8-bit-style colour image (n + 1) / 2 (DESIGN.md section 2), white
// background; and depth as a grey image (near = dark) normalised over the foreground.
Image normal_to_color(const GBuffer& gbuffer);
Image depth_to_gray(const GBuffer& gbuffer);

}  // namespace e3d
