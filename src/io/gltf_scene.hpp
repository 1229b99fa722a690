#pragma once
// The scene walk of the glTF reader (internal to src/io): gltf_read.cpp loads the file with
// tinygltf, gltf_scene.cpp turns the model into a Mesh as io/mesh_io.hpp describes.

#include <tiny_gltf.h>

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/mesh.hpp"
#include "io/mesh_io.hpp"

namespace e3d::io_detail {

// Keeps the encoded bytes of images that tinygltf loaded from a URI (external file or data URI).
// Images in a bufferView are left alone: tinygltf hands over a pointer computed from an offset it
// has not checked, so those bytes are read later through a validated view instead.
struct ImageStash {
  std::map<int, std::vector<std::uint8_t>> bytes;
};

// The mesh of the default scene (or scene 0, or all root nodes) of `model`, before
// sanitize_mesh(). Throws InputError naming `source` (also for sizes over `limits`); warnings go
// to `report`.
[[nodiscard]] Mesh gltf_scene_to_mesh(const tinygltf::Model& model, const ImageStash& stash,
                                      const std::string& source, const ReadLimits& limits,
                                      ReadReport* report);

}  // namespace e3d::io_detail
