#pragma once
// MeshColorSource: the colour of a textured mesh's own surface at arbitrary points, so that its
// look can be baked onto another parameterization of (nearly) the same surface: `elevate3d
// unwrap`'s new atlas on the mesh itself or on a decimated copy (issue 18).
//
// Each query point takes the colour of its closest point on the source mesh (Open3D's
// RaycastingScene::ComputeClosestPoints, Embree's point query; the same as geometry/uv_refit.hpp):
// the face's material base-colour texture at the barycentric interpolation of the face's UVs
// (bilinear, the material's wrap modes: render/texture_sample.hpp) × base_color_factor, or the
// interpolated vertex colour × factor, or the factor alone — what the renderer shows at that
// point (render/gbuffer.hpp). Alpha is 1 for every point (the bake's "seen"; texture alpha,
// transparency, is not carried). The query normals are not used: where two sheets of the source
// lie closer than the distance between the surfaces, a point may take the other sheet's colour.

#include <memory>
#include <span>

#include <Eigen/Core>

#include "core/mesh.hpp"
#include "render/surface_color.hpp"

namespace e3d {

class MeshColorSource final : public SurfaceColorSource {
 public:
  // Builds the closest-point scene over `mesh` (which must outlive this object; its textures
  // are read at every query). Throws InputError for a mesh without faces, with indices out of
  // range or non-finite positions, or with a material index out of range.
  explicit MeshColorSource(const Mesh& mesh);
  ~MeshColorSource() override;
  MeshColorSource(const MeshColorSource&) = delete;
  MeshColorSource& operator=(const MeshColorSource&) = delete;

  // Thread-safe (the scene is committed in the constructor); from inside an OpenMP parallel
  // region each call runs on its caller's thread alone.
  void colors(std::span<const Eigen::Vector3f> points, std::span<const Eigen::Vector3f> normals,
              std::span<Eigen::Vector4f> out) const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace e3d
