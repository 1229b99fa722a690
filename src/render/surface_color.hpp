#pragma once
// SurfaceColorSource: colour of arbitrary surface points, for meshes that carry no UVs or vertex
// colours (the Poisson meshes of the refinement loop). The renderer asks it for the colour of each
// hit (RenderOptions::surface_color); the baker asks it for the colour of each texel's surface
// point, or, for a residual source (below), for the change of each one's own colour.
// texture/projection_texture.hpp implements it with the view images (DESIGN.md section 7).

#include <Eigen/Core>
#include <span>

namespace e3d {

class SurfaceColorSource {
 public:
  virtual ~SurfaceColorSource() = default;

  // Straight-alpha RGBA in [0, 1] at `points` (world space) with `normals` (world space, unit,
  // pointing out of the side of the surface being coloured), one entry of `out` per point; alpha 0
  // where the source has no colour for the point. The three spans have the same length (the
  // implementation may assume it). Must be safe to call concurrently from several threads: the
  // renderer calls it once per 32×32 pixel tile with that tile's hits, from inside its OpenMP
  // parallel region (an implementation that parallelizes should check omp_in_parallel() rather
  // than open a nested team). Callers batch points: a virtual call per point is not the intent.
  virtual void colors(std::span<const Eigen::Vector3f> points,
                      std::span<const Eigen::Vector3f> normals,
                      std::span<Eigen::Vector4f> out) const = 0;

  // A residual source gives a change of the surface's own colour instead of a colour: RGB to add
  // to what the mesh shows there (its texture × factor; any sign), alpha > 0 where it has one,
  // alpha 0 where the own colour stays as it is. The renderer then shows clamp(own + RGB, 0, 1)
  // with the own alpha; texture/bake.hpp's bake_into_input_uvs adds it to the texture's texels.
  // So a residual of exactly 0 shows the mesh's own colour bit for bit.
  [[nodiscard]] virtual bool residual() const { return false; }
};

}  // namespace e3d
