#pragma once
// Mesh simplification that keeps texture seams (meshoptimizer's quadric edge-collapse simplifier
// on a "wedge" mesh in which a vertex is split wherever its UV, normal or material differs, so
// that seams are simplifier borders that only collapse along themselves).
//
// How it works:
//   1. Wedges: one vertex per unique (position index, uv index, normal index, material) of the
//      face corners. Wedges split from one position share its coordinates bit for bit, which is
//      how meshopt_simplify recognises a seam: a seam vertex may only collapse onto another seam
//      vertex along the seam, every wedge of it together, and a vertex where three or more
//      charts meet is locked. So UV seams, normal creases and material boundaries stay where
//      they are and no face ever gets UVs from two charts (tests/geometry checks this).
//   2. meshopt_simplify (0.18) on the wedge positions towards round(fraction × faces) faces, at
//      most `max_error` of relative deformation. If it stops above the target, the error bound
//      is raised and the simplification restarted from the input (see SimplifyOptions).
//   3. Repair of what meshopt 0.18 gets wrong: it does not check the link condition and its flip
//      test passes zero normals, so it can leave "flaps" (two triangles back to back on the same
//      three vertices), exactly flat triangles (on planar regions) and folds (faces turned upside
//      down). Measured at 20%: spot's positions alone, 3 folded of 1,170; an 81,920-face icosphere,
//      192 folded of 16,384 and 31 flaps, of which 2 folded faces are left after the repair.
//      Flaps are removed (they cover no area); flat and folded triangles are repaired by edge
//      flips with a neighbour of the same chart (never across a seam), which keeps the face
//      count. The report counts what was repaired and what was left.
//   4. The kept wedges are split back into the separate index sets: faces index the original
//      positions (not merged coordinates), uv_faces the original UVs, normal_faces the original
//      normals, face_materials the wedge's material. Positions (with their colours), UVs and
//      normals that no face uses any more are dropped; the materials list is kept as it is.
//   5. UV refit (SimplifyOptions::refit_uvs, on by default; geometry/uv_refit.hpp): before the
//      unused UVs are dropped, the UV values of the kept wedges are re-solved by least squares so
//      that the simplified surface samples the texture where the original did (meshopt 0.18
//      ignores UVs, so a kept vertex keeps its old UV over much larger faces and texture features
//      shift). Charts, seams and uv_faces stay as they are; only UV values move, so with the
//      refit an output UV is in general no longer one of the input's values. Without UVs it does
//      nothing.
// The result has passed sanitize_mesh (faces that became degenerate are dropped and counted).

#include <cstddef>

#include "core/mesh.hpp"
#include "geometry/uv_refit.hpp"

namespace e3d {

struct SimplifyOptions {
  double face_fraction = 0.2;  // target faces = round(fraction × input faces), at least 1
  // meshopt target error, relative to the mesh extent (0.01 = 1% deformation). When meshopt stops
  // above the target face count at this bound, the bound is raised by the schedule
  //     e₀ = max_error,  e_{k+1} = min(1, max(2·e_k, 1e-3))
  // and the simplification restarted from the input, until the target is met or e = 1 (any
  // deformation) has been tried. The simplifier never falls back to a method that breaks seams:
  // a mesh whose seams or topology forbid the target stays above it (logged as a warning).
  double max_error = 0.05;
  bool lock_border = false;   // keep the mesh's open boundary vertices (meshopt_SimplifyLockBorder)
  bool refit_uvs = true;      // step 5: re-solve the kept UV values (uv_refit.hpp); false keeps
                              // every output UV one of the input's values
  UvRefitOptions uv_refit{};  // its options (sample distance cut-off, regularisation)
};

struct SimplifyReport {
  std::size_t faces_before = 0;
  std::size_t faces_target = 0;  // round(fraction × faces_before), at least 1
  std::size_t faces_after = 0;   // after sanitize_mesh
  double error = 0.0;            // meshopt's reported relative error of the result
  double error_bound = 0.0;      // the bound of the attempt that was kept (max_error or raised)
  int attempts = 0;              // meshopt_simplify calls made
  std::size_t flap_faces_removed = 0;  // back-to-back triangle pairs meshopt pinched out (step 3)
  std::size_t edges_flipped = 0;       // edge flips that repaired flat or folded faces (step 3)
  std::size_t faces_folded = 0;   // faces still upside down after the repair (logged; expect 0)
  std::size_t faces_dropped = 0;  // degenerate or duplicate faces sanitize_mesh removed
  UvRefitReport uv_refit{};       // step 5 (all zero when refit_uvs is off or there are no UVs)
};

// Returns the simplified mesh: same materials, UVs and normals carried by the kept wedges, vertex
// colours kept. The input must satisfy sanitize_mesh's guarantees (every loader ensures it).
// Throws InputError for a fraction outside (0, 1], a negative or non-finite max_error, a mesh
// without faces or an index out of range, and whatever refit_uvs throws (InputError for
// non-positive uv_refit options, SolverError if its linear system fails).
Mesh simplify_mesh(const Mesh& mesh, const SimplifyOptions& options,
                   SimplifyReport* report = nullptr);

}  // namespace e3d
