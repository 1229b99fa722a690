#pragma once
// Fusion of integrated view patches into the mesh (DESIGN.md section 6, "Fusion"; paper section
// 4.2 and supplementary A.3): delete the faces of the current mesh that the merged views see
// frontally, add the accumulated patches, clean, sample oriented points and reconstruct a
// watertight surface with screened Poisson (Kazhdan & Hoppe 2013, as shipped by Open3D).

#include <cstdint>
#include <span>
#include <vector>

#include "core/camera.hpp"
#include "core/mesh.hpp"
#include "geometry/unproject.hpp"

namespace e3d {

struct FusionOptions {
  // A face of the current mesh is removed when it is hit in the face-id raster of one of the
  // merged views (rendered at that view's camera size) and |n_face · d| ≥ frontal_cosine.
  double frontal_cosine = 0.1;
  // Patch islands (connected components of the patches) whose bounding-box diagonal is below
  // this fraction of the current mesh's bounding-box diagonal are dropped.
  double min_island_fraction = 0.05;
  // Clean: vertices closer than this fraction of the bounding-box diagonal are merged; connected
  // components with fewer than this fraction of all faces are dropped.
  double merge_distance_fraction = 1e-6;
  double min_component_fraction = 0.01;
  // Oriented points sampled from the cleaned mesh (area-weighted, face normals / interpolated
  // normals) for the reconstruction.
  std::int64_t sample_points = 1'000'000;
  int octree_depth = 9;  // screened Poisson octree depth
  // Vertices whose Poisson density is below this quantile of all densities are removed (0: off,
  // as in the authors' code).
  double density_trim_quantile = 0.0;
  std::uint64_t seed = 0;  // point sampling
  int threads = 0;         // 0: all
};

struct FusionStats {
  std::int64_t faces_in = 0, faces_removed = 0;
  std::int64_t patch_faces = 0, patch_faces_dropped = 0;  // islands
  std::int64_t faces_cleaned = 0;                         // faces after the clean step
  std::int64_t components_dropped = 0;
  std::int64_t points = 0;
  std::int64_t faces_out = 0, vertices_out = 0;
  double seconds_remove = 0.0, seconds_clean = 0.0, seconds_sample = 0.0, seconds_poisson = 0.0;
};

// Indices of the faces of `mesh` seen frontally in any of `views` (see frontal_cosine), sorted.
[[nodiscard]] std::vector<int> frontal_faces(const Mesh& mesh, std::span<const Camera> views,
                                             double frontal_cosine);

// `mesh` without the faces flagged in `remove` (positions kept; unused ones dropped). UVs and
// other attributes are dropped: the fused surface is colourless (texture/projection_texture.hpp).
[[nodiscard]] Mesh remove_faces(const Mesh& mesh, std::span<const int> faces_to_remove);

// Area-weighted random points on the mesh with their normals (world space), reproducible for a
// seed.
[[nodiscard]] OrientedPoints sample_oriented_points(const Mesh& mesh, std::int64_t count,
                                                    std::uint64_t seed);

// Screened Poisson reconstruction of oriented points (Open3D's
// TriangleMesh::CreateFromPointCloudPoisson) at `octree_depth`, then the density trim. Throws
// InputError for fewer than 10 points or non-finite values, BackendError if Open3D fails.
[[nodiscard]] Mesh poisson_reconstruct(const OrientedPoints& points, int octree_depth,
                                       double density_trim_quantile = 0.0, int threads = 0);

// The whole fusion step: remove the faces of `current` seen frontally in `views`, add `patches`
// (world space, e.g. geometry/unproject.hpp's patch_mesh of each view), drop small islands, clean,
// sample, reconstruct. Returns a watertight mesh (no UVs or colours) with smooth vertex normals.
// Throws InputError for an empty `current` or patches with non-finite positions.
[[nodiscard]] Mesh fuse_patches(const Mesh& current, std::span<const Camera> views,
                                std::span<const Mesh> patches, const FusionOptions& options = {},
                                FusionStats* stats = nullptr);

}  // namespace e3d
