#pragma once
// Reading and writing textured meshes.
//
// Readers (all return a mesh that passed sanitize_mesh(), in the file's own frame and units, with
// at least one material; UVs in the glTF convention of core/mesh.hpp):
//   .gltf / .glb  glTF 2.0 via tinygltf: every triangle primitive of every node of the default
//                 scene (or of scene 0, or of all root nodes), each node instance read again
//                 (CesiumMilkTruck: 2,856 distinct triangles, 3,624 in its scene, since the wheel
//                 mesh is instanced twice); node transforms (matrix or TRS) composed down the
//                 hierarchy, normals by the inverse transpose and renormalized, winding flipped
//                 under a negative determinant; strips and fans triangulated, points and lines
//                 skipped with a warning; float or (KHR_mesh_quantization) integer attributes,
//                 normalized integer UVs and colours, byteStride, sparse accessors, all checked
//                 against their buffers. Positions are the glTF vertices (not welded), uv_faces and
//                 normal_faces equal faces; primitives without NORMAL get flat normals when others
//                 have normals (a file without any has none), without UVs get (0, 0) when others
//                 have UVs. Materials are the file's, in its order (a white "default" is appended
//                 for primitives without one); base-colour texture (decoded with
//                 e3d::decode_image, shared between materials that use the same image) with its
//                 sampler's wrap modes and KHR_texture_transform applied to the UVs, base-colour
//                 factor, COLOR_0 (RGB kept, alpha dropped). A missing external image is a warning
//                 (flat colour); an undecodable one an InputError. Draco/meshopt-compressed files
//                 are refused (InputError).
//   .obj          OBJ + MTL via tinyobjloader: separate v/vt/vn indices kept, polygons
//                 triangulated, several materials with map_Kd (paths relative to the MTL that
//                 names them; `-clamp on` gives kClamp), Kd × map_Kd (factor 1 where the MTL gives
//                 no Kd), alpha from d / Tr (a dissolve of 0 is read as opaque, with a warning),
//                 normals normalized, vertex colours when every vertex has them. Faces without vt
//                 among faces with vt get one extra UV (0, 0), faces without vn flat normals, both
//                 with a warning; faces without a material a white "default" one. A missing MTL or
//                 texture file is a warning: the material falls back to its flat Kd colour.
//   .ply          ASCII or binary PLY (own reader; Open3D 0.16's crashes on hostile files and
//                 drops UVs): positions, normals, vertex colours, UVs per vertex (s/t, u/v,
//                 texture_u/texture_v) or per corner (face list `texcoord`), the texture named by
//                 `comment TextureFile`. PLY's v is upward, like OBJ's, and flipped on read.
// Every reader throws IoError when the file cannot be opened and InputError (naming the file and
// the problem) for malformed, truncated, hostile (counts larger than the file can hold, sizes over
// the ReadLimits below) or unsupported content, including a texture that exists but is not an
// image (textures are read as PNG, JPEG, WebP or BMP), and for a reference that leaves the
// model's folder (ReadOptions below). Warnings go to spdlog and, when given, to the ReadReport.
//
// Writers write to temporary names and rename at the end (no half-written outputs); all throw
// InputError for a mesh without faces or with out-of-range indices, IoError when the directory
// does not exist or the file system refuses:
//   .glb          one mesh, one primitive per material that has faces (faces keep their order
//                 within a material, so a mesh read back has its faces grouped by material),
//                 one glTF vertex per distinct (position, uv, normal) corner, POSITION (with
//                 min/max), NORMAL, TEXCOORD_0, COLOR_0, UNSIGNED_INT indices; every material
//                 (unused ones too) with baseColorFactor, metallicFactor 0, alphaMode BLEND when
//                 the factor or texture has alpha < 1; embedded 8-bit PNG base-colour textures
//                 (sRGB by glTF's definition of baseColorTexture), one per distinct Image;
//                 samplers with the wrap modes.
//   .obj          OBJ + `<stem>.mtl` + one PNG per distinct texture beside it
//   (`<stem>_texture.png`,
//                 or `<stem>_texture_<k>.png` when there are several; spaces in the stem become
//                 '_'), written PNGs first and the OBJ last. Material names lose whitespace and are
//                 made unique; `-clamp on` when both wrap modes are kClamp (OBJ has no mirror).
//   .ply          binary little-endian PLY of positions, faces, per-vertex normals and colours
//                 (write_ply below); no UVs or textures.
// A mesh written and read back has the same faces, per-corner positions, UVs, normals and
// colours, materials (names, factors, wrap modes where the format has them) and texels (up to
// 8-bit quantization of textures that were not 8-bit).

#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

#include "core/mesh.hpp"

namespace e3d {

// Warnings a reader met (also logged through spdlog), for `elevate3d info`.
struct ReadReport {
  std::vector<std::string> warnings;
};

// What a reader accepts before it allocates: each limit is checked against what the file
// declares (header counts, accessor counts, buffer byteLength, image headers), so that a file
// that lies about its size is refused before memory is taken for it. A refusal is an InputError
// naming the file, the declared size, the limit and the option that raises it (the command-line
// flag where the tool has one: --max-faces, --max-texture-pixels).
struct ReadLimits {
  // Bytes of any one file a reader loads: the model, a glTF buffer, an MTL, a texture. 8 GiB.
  // (glTF files themselves are also limited to 4 GiB by the format's 32-bit lengths.)
  std::size_t max_file_bytes = std::size_t{8} << 30;
  // Triangles after triangulation and glTF node instancing (--max-faces); vertices (positions,
  // and for glTF the elements of any one accessor) are limited to three per face. 2^25 = 33.5M.
  std::size_t max_faces = std::size_t{1} << 25;
  // Width × height of one texture, from its header, before decoding (--max-texture-pixels).
  // 8192² = 67M: such a texture takes 1 GiB as a float RGBA Image. At most Image::kMaxPixels
  // (16384², a limit of the Image type).
  std::size_t max_texture_pixels = std::size_t{8192} * 8192;
};

// How a model's external references are resolved, and the limits above.
//
// Confinement (the default, allow_external_files = false): every file a model refers to (glTF
// buffer and image `uri`s, OBJ `mtllib`, the MTL's `map_Kd`, PLY `comment TextureFile`) must
// resolve inside the model's folder (the folder of the file given to the reader, subfolders
// included). Refused, with an InputError naming the model file and the reference as written: an
// absolute path, a path whose `..` leaves the folder, a path that reaches a file or folder
// outside it through a symbolic link, a URI with a scheme other than `data:` (http:, file:, ...),
// and in glTF URIs the percent-encoded forms of all of these (%2e%2e%2f), which are decoded
// before the check. `data:` URIs are read as before. The one tolerance: an OBJ/MTL/PLY texture
// given as an absolute path (as some exporters write them) is looked up by its file name in the
// folder that names it, and read from there when it is found. A reference inside the folder whose
// file is missing stays a warning (the material falls back to its flat colour, as before).
// With allow_external_files, references are followed anywhere the process can read (the
// behaviour before confinement; glTF URIs are still joined onto the model's folder, as tinygltf
// does, so an absolute URI names a file below it), the limits still apply.
struct ReadOptions {
  bool allow_external_files = false;
  ReadLimits limits;
};

// Dispatches on the extension (case-insensitive). Throws InputError for an unknown extension.
Mesh read_mesh(const std::filesystem::path& path, ReadReport* report = nullptr,
               const ReadOptions& options = {});
Mesh read_gltf(const std::filesystem::path& path, ReadReport* report = nullptr,
               const ReadOptions& options = {});
Mesh read_obj(const std::filesystem::path& path, ReadReport* report = nullptr,
              const ReadOptions& options = {});
Mesh read_ply(const std::filesystem::path& path, ReadReport* report = nullptr,
              const ReadOptions& options = {});

// Dispatches on the extension: .glb, .obj or .ply. Throws InputError for any other.
void write_mesh(const std::filesystem::path& path, const Mesh& mesh);
void write_glb(const std::filesystem::path& path, const Mesh& mesh);
void write_obj(const std::filesystem::path& path, const Mesh& mesh);
// Binary little-endian PLY: vertices (x, y, z; nx, ny, nz when the mesh has normals indexed like
// its positions; red, green, blue as uchar when it has vertex colours) and faces (vertex_indices).
// No UVs or textures (meshes with UVs: use GLB or OBJ). Read back by read_ply. Written atomically.
void write_ply(const std::filesystem::path& path, const Mesh& mesh);

// The extensions read_mesh accepts, for help texts: ".gltf .glb .obj .ply".
const char* supported_mesh_extensions();

}  // namespace e3d
