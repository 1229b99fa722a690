#pragma once
// Mesh and Material: the triangle-mesh value type every stage passes around.
//
// Layout (libigl-style separate index sets, as OBJ has them):
//   positions      P×3 world-space vertex positions
//   faces          F×3 indices into positions, counter-clockwise seen from the front
//   uvs, uv_faces  optional: T×2 texture coordinates and F×3 indices into them. Per-corner UVs are
//                  the special case uv_faces[f] = (3f, 3f+1, 3f+2).
//                  UV convention is glTF's: u to the right, v DOWN, (0, 0) is the top-left corner
//                  of texel (0, 0) (row 0 of the Image). OBJ's vt is converted on read and write.
//   normals, normal_faces  optional: N×3 unit normals and F×3 indices into them
//   colors         optional: P×3 per-vertex colour in [0, 1] (same indexing as positions)
//   face_materials optional: F material indices into materials (empty: every face uses material 0)
//   materials      at least one when the mesh comes from a loader
//
// Colours and textures are kept as the file stores them (sRGB-encoded for glTF base colour).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <string>
#include <vector>

#include "core/image.hpp"

namespace e3d {

// How texture coordinates outside [0, 1] are mapped (glTF sampler wrapS / wrapT).
enum class WrapMode { kRepeat, kClamp, kMirror };

const char* to_string(WrapMode mode);

struct Material {
  std::string name{};
  Eigen::Vector4f base_color_factor = Eigen::Vector4f::Ones();  // RGBA multiplier
  // Base-colour texture, shared so that copies of a mesh do not copy texels. Null: no texture.
  std::shared_ptr<const Image> base_color_texture{};
  std::string texture_name{};  // file name or glTF image name, for reports and export
  WrapMode wrap_u = WrapMode::kRepeat;
  WrapMode wrap_v = WrapMode::kRepeat;
};

struct Mesh {
  std::vector<Eigen::Vector3f> positions;
  std::vector<Eigen::Vector3i> faces;
  std::vector<Eigen::Vector2f> uvs;
  std::vector<Eigen::Vector3i> uv_faces;
  std::vector<Eigen::Vector3f> normals;
  std::vector<Eigen::Vector3i> normal_faces;
  std::vector<Eigen::Vector3f> colors;
  std::vector<int> face_materials;
  std::vector<Material> materials;

  [[nodiscard]] bool has_uvs() const { return !uv_faces.empty(); }
  [[nodiscard]] bool has_normals() const { return !normal_faces.empty(); }
  [[nodiscard]] bool has_colors() const { return !colors.empty(); }
  [[nodiscard]] int material_of(std::size_t face) const {
    return face_materials.empty() ? 0 : face_materials[face];
  }
};

struct Bounds {
  Eigen::Vector3f min = Eigen::Vector3f::Constant(0.0f);
  Eigen::Vector3f max = Eigen::Vector3f::Constant(0.0f);
  [[nodiscard]] Eigen::Vector3f center() const { return 0.5f * (min + max); }
  [[nodiscard]] Eigen::Vector3f extent() const { return max - min; }
  [[nodiscard]] float diagonal() const { return extent().norm(); }
};

// Axis-aligned bounding box of the positions referenced by faces (all positions if no faces).
Bounds bounding_box(const Mesh& mesh);

// Unit normal of face f (zero vector for a degenerate face).
Eigen::Vector3f face_normal(const Mesh& mesh, std::size_t f);
double face_area(const Mesh& mesh, std::size_t f);

// Replaces the mesh's normals by area-weighted smooth normals indexed like positions
// (normal_faces = faces). Used where a file carries none.
void compute_vertex_normals(Mesh& mesh);

}  // namespace e3d
