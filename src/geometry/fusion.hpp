#pragma once
// Fusion of integrated view patches into the mesh (DESIGN.md section 6, "Fusion"; paper section
// 4.2 and supplementary A.3): delete the faces of the current mesh that the merged views see
// frontally, add the accumulated patches, clean, sample oriented points and reconstruct a
// watertight surface with screened Poisson (Kazhdan & Hoppe 2013, as shipped by Open3D 0.16).
//
// Orientation. Poisson needs outward normals. The mesh convention (core/mesh.hpp) winds faces
// counter-clockwise seen from outside, and geometry/unproject.hpp's patch_mesh winds its triangles
// counter-clockwise seen from the camera with the pixel normals pointing toward it, so both the
// face normals and the vertex normals of a front surface point outward. The samples take the
// interpolated vertex normal where the mesh has normals, the face normal otherwise; the
// reconstruction is then wound counter-clockwise seen from outside like any other Mesh.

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
  // components with fewer than this fraction of all faces are dropped. Note that the second rule
  // counts faces, so it depends on the patch resolution: a 1024² patch has ~1M faces and then
  // drops any part of the current mesh with fewer than ~10k faces.
  double merge_distance_fraction = 1e-6;
  double min_component_fraction = 0.01;
  // Oriented points sampled from the cleaned mesh (area-weighted, interpolated vertex normals or
  // face normals) for the reconstruction.
  std::int64_t sample_points = 1'000'000;
  int octree_depth = 9;  // screened Poisson octree depth, 1..12
  // Vertices whose Poisson density is below this quantile of all densities are removed, with
  // their faces (0: off, as in the authors' code; a trimmed mesh is no longer watertight).
  double density_trim_quantile = 0.0;
  std::uint64_t seed = 0;  // point sampling
  // Threads of the reconstruction (0: all cores). Open3D's PoissonRecon runs thousands of short
  // OpenMP loops: on a machine busy with other work each barrier waits for a descheduled thread,
  // and one thread can then be many times faster (bench_fusion with THREADS=1 and unset).
  int threads = 0;
};

struct FusionStats {
  std::int64_t faces_in = 0, faces_removed = 0;
  std::int64_t patch_faces = 0, patch_faces_dropped = 0;  // islands
  std::int64_t faces_cleaned = 0;                         // faces after the clean step
  std::int64_t components_dropped = 0;
  std::int64_t points = 0;
  std::int64_t faces_out = 0, vertices_out = 0;
  // Wall-clock seconds: remove = frontal_faces + remove_faces; clean = islands, concatenation and
  // clean_mesh; sample; poisson = reconstruction, trim and vertex normals.
  double seconds_remove = 0.0, seconds_clean = 0.0, seconds_sample = 0.0, seconds_poisson = 0.0;
};

// Indices of the faces of `mesh` seen frontally in any of `views` (see frontal_cosine), sorted and
// unique. Each view is rendered with MeshRenderer at its own size; only the first hit of each
// pixel counts, so occluded faces are kept. The absolute value makes back-facing hits (open or
// inside-out surfaces) count too. Throws InputError for a mesh MeshRenderer refuses (no faces,
// non-finite positions, bad indices) or a camera it refuses.
[[nodiscard]] std::vector<int> frontal_faces(const Mesh& mesh, std::span<const Camera> views,
                                             double frontal_cosine);

// `mesh` without the faces listed in `faces_to_remove` (any order, duplicates allowed); positions
// no kept face uses are dropped. Normals are kept where the mesh has them (they orient the Poisson
// samples); UVs, colours and materials are dropped: the fused surface is colourless
// (texture/projection_texture.hpp). Throws InputError for an index out of range.
[[nodiscard]] Mesh remove_faces(const Mesh& mesh, std::span<const int> faces_to_remove);

// `patch` without its connected components (faces sharing vertex indices) whose bounding-box
// diagonal is below `min_diagonal` (world units). Normals are kept, nothing else. `faces_dropped`
// (optional) receives the number of faces removed.
[[nodiscard]] Mesh drop_small_islands(const Mesh& patch, double min_diagonal,
                                      std::int64_t* faces_dropped = nullptr);

// The clean step: vertices within merge_distance_fraction × (bounding-box diagonal) of an earlier
// vertex are merged into it (spatial hashing, in index order, so the result is deterministic);
// faces that collapse are dropped; then the connected components (through shared vertices) with
// less than min_component_fraction of the total area are dropped (by area, not by face count as
// DESIGN.md's "< 1%" may be read: patches are far denser than the mesh they join, see fusion_cleanup.cpp). Unused positions are
// removed; normals are kept, nothing else. `components_dropped` (optional) receives their number.
// Throws InputError for negative fractions.
[[nodiscard]] Mesh clean_mesh(const Mesh& mesh, double merge_distance_fraction,
                              double min_component_fraction,
                              std::int64_t* components_dropped = nullptr);

// `count` area-weighted random points on the mesh (world space) with unit normals: the
// interpolated vertex normal where the mesh has normals (the face normal where that is zero), the
// face normal otherwise. `pixels` stays empty. Reproducible for a seed whatever the thread count
// (points are drawn in fixed blocks, each from its own std::mt19937_64 seeded by (seed, block)).
// Throws InputError for count ≤ 0, a mesh without faces or of zero area, non-finite positions or
// bad indices.
[[nodiscard]] OrientedPoints sample_oriented_points(const Mesh& mesh, std::int64_t count,
                                                    std::uint64_t seed);

// Screened Poisson reconstruction of oriented points (Open3D's
// TriangleMesh::CreateFromPointCloudPoisson with width 0, scale 1.1, no linear fit) at
// `octree_depth`, then the density trim (0: off), then a weld of coincident vertices (within
// 1e-7 of the diagonal: PoissonRecon emits several vertices at one position where the indicator
// is exactly at the iso-value on an octree corner, which pinches the surface once positions are
// compared). The result has smooth vertex normals, one default material, no UVs or colours. Throws
// InputError for fewer than 10 points, mismatched sizes, non-finite values, a depth outside 1..12
// or a quantile outside [0, 1); BackendError if Open3D fails or returns no triangles.
[[nodiscard]] Mesh poisson_reconstruct(const OrientedPoints& points, int octree_depth,
                                       double density_trim_quantile = 0.0, int threads = 0);

// The whole fusion step: remove the faces of `current` seen frontally in `views`, add `patches`
// (world space, e.g. geometry/unproject.hpp's patch_mesh of each view) without their small
// islands, clean, sample, reconstruct. Returns a watertight mesh (no UVs or colours) with smooth
// vertex normals. Throws InputError for an empty `current`, meshes with non-finite positions or
// bad indices, options out of range, or nothing left to sample after the clean step;
// BackendError from the reconstruction.
[[nodiscard]] Mesh fuse_patches(const Mesh& current, std::span<const Camera> views,
                                std::span<const Mesh> patches, const FusionOptions& options = {},
                                FusionStats* stats = nullptr);

}  // namespace e3d
