#pragma once
// Reading and writing textured meshes.
//
// Readers (all return a mesh that passed sanitize_mesh(), in the file's own frame and units):
//   .gltf / .glb  glTF 2.0 via tinygltf: every triangle primitive of every node of the default
//                 scene (or of scene 0, or of all root nodes), node transforms applied (normals by
//                 the inverse transpose), strips and fans triangulated, points and lines skipped
//                 with a warning; base-colour texture with its sampler's wrap modes, base-colour
//                 factor, COLOR_0 vertex colours. Images are decoded with OpenCV.
//   .obj          OBJ + MTL via tinyobjloader: separate v/vt/vn indices, several materials with
//                 map_Kd (paths relative to the MTL), faces without UVs. A missing texture file is
//                 a warning: the material falls back to its flat Kd colour.
//   .ply          via Open3D: vertex colours, optional per-corner UVs.
// Every reader throws IoError when the file cannot be opened and InputError (naming the file and
// the problem) for malformed, truncated or unsupported content, including a texture that exists
// but is not an image.
//
// Writers write to temporary names and rename at the end (no half-written outputs):
//   .glb          one mesh, one primitive per material, embedded PNG base-colour textures (sRGB
//                 by glTF's definition of baseColorTexture), samplers with the wrap modes.
//   .obj          OBJ + `<stem>.mtl` + one PNG per textured material beside it.
// A mesh written and read back has the same positions, faces, UVs, normals, materials and texels
// (up to 8-bit quantization of textures that were not 8-bit).

#include <filesystem>
#include <string>
#include <vector>

#include "core/mesh.hpp"

namespace e3d {

// Warnings a reader met (also logged through spdlog), for `elevate3d info`.
struct ReadReport {
  std::vector<std::string> warnings;
};

// Dispatches on the extension (case-insensitive). Throws InputError for an unknown extension.
Mesh read_mesh(const std::filesystem::path& path, ReadReport* report = nullptr);
Mesh read_gltf(const std::filesystem::path& path, ReadReport* report = nullptr);
Mesh read_obj(const std::filesystem::path& path, ReadReport* report = nullptr);
Mesh read_ply(const std::filesystem::path& path, ReadReport* report = nullptr);

// Dispatches on the extension: .glb or .obj. Throws InputError for any other.
void write_mesh(const std::filesystem::path& path, const Mesh& mesh);
void write_glb(const std::filesystem::path& path, const Mesh& mesh);
void write_obj(const std::filesystem::path& path, const Mesh& mesh);

// The extensions read_mesh accepts, for help texts: ".gltf .glb .obj .ply".
const char* supported_mesh_extensions();

}  // namespace e3d
