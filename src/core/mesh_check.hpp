#pragma once
// Validation and repair of loaded meshes. Every loader calls sanitize_mesh() before returning, so
// the rest of the library can rely on: no NaN/inf positions, every index in range, at least one
// face, no degenerate or duplicate faces, index arrays sized consistently.

#include <string>
#include <vector>

#include "core/mesh.hpp"

namespace e3d {

struct SanitizeReport {
  std::size_t degenerate_faces_dropped = 0;  // repeated vertex index or zero area
  std::size_t duplicate_faces_dropped = 0;   // same three vertices as an earlier face, any order
  std::vector<std::string> warnings;         // one line each, already logged
};

// Checks `mesh` (read from `source`, used in messages) and drops degenerate and duplicate faces
// with a warning. Throws InputError, naming the source, when: positions hold NaN/inf (the message
// gives how many), an index of faces / uv_faces / normal_faces / face_materials is out of range,
// index arrays have inconsistent sizes, or no face is left.
SanitizeReport sanitize_mesh(Mesh& mesh, const std::string& source);

}  // namespace e3d
