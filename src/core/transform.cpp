#include "core/transform.hpp"

#include "core/error.hpp"

namespace e3d {

Similarity normalization_of(const Mesh& mesh) {
  const Bounds b = bounding_box(mesh);
  const float largest = b.extent().maxCoeff();
  if (!(largest > 0.0f)) {
    throw InputError("the model has zero size (all vertices coincide); cannot normalize it");
  }
  Similarity s;
  s.scale = 1.0f / largest;
  s.translation = -s.scale * b.center();
  return s;
}

void apply_similarity(Mesh& mesh, const Similarity& s) {
  for (auto& p : mesh.positions) p = s.apply(p);
}

Similarity normalize_mesh(Mesh& mesh) {
  const Similarity s = normalization_of(mesh);
  apply_similarity(mesh, s);
  return s;
}

}  // namespace e3d
