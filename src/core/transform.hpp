#pragma once
// Normalization of inputs (DESIGN.md section 2): the bounding-box centre moves to the origin and
// the largest extent becomes 1. The similarity is kept so that outputs land where the input was.

#include <Eigen/Core>

#include "core/mesh.hpp"

namespace e3d {

// p' = scale · p + translation, with scale > 0.
struct Similarity {
  float scale = 1.0f;
  Eigen::Vector3f translation = Eigen::Vector3f::Zero();

  [[nodiscard]] Eigen::Vector3f apply(const Eigen::Vector3f& p) const {
    return scale * p + translation;
  }
  [[nodiscard]] Similarity inverse() const { return {1.0f / scale, -translation / scale}; }
};

// The similarity that maps `mesh` into the unit box centred at the origin. Throws InputError if
// the mesh has zero extent (all vertices at one point).
Similarity normalization_of(const Mesh& mesh);

// Applies `s` to positions (normals are unchanged by a uniform positive scale).
void apply_similarity(Mesh& mesh, const Similarity& s);

// normalization_of + apply_similarity; returns the transform applied.
Similarity normalize_mesh(Mesh& mesh);

}  // namespace e3d
