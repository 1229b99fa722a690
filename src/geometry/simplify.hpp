#pragma once
// Mesh simplification that keeps texture seams (meshoptimizer's quadric edge-collapse simplifier
// on a "wedge" mesh in which a vertex is split wherever its UV, normal or material differs, so
// that seams are simplifier borders that only collapse along themselves).

#include <cstddef>

#include "core/mesh.hpp"

namespace e3d {

struct SimplifyOptions {
  double face_fraction = 0.2;   // target faces = round(fraction × input faces)
  double max_error = 0.05;      // meshopt target error, relative to the mesh extent
  bool lock_border = false;     // keep the mesh's open boundary edges as they are
};

struct SimplifyReport {
  std::size_t faces_before = 0;
  std::size_t faces_after = 0;
  double error = 0.0;  // meshopt's reported relative error
};

// Returns the simplified mesh: same materials, UVs and normals carried by the kept wedges, vertex
// colours kept. Throws InputError for a fraction outside (0, 1].
Mesh simplify_mesh(const Mesh& mesh, const SimplifyOptions& options,
                   SimplifyReport* report = nullptr);

}  // namespace e3d
