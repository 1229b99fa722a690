// glTF 2.0 reader (.gltf + .bin + images, .glb), the file side: tinygltf parses the JSON and
// loads buffers; the loader callback only keeps the bytes of URI images (decoded later, in the
// scene walk of gltf_scene.cpp, whose accessor reads go through gltf_accessors.hpp).

#include <tiny_gltf.h>

#include <cstring>
#include <limits>

#include "core/error.hpp"
#include "io/gltf_scene.hpp"
#include "io/io_common.hpp"
#include "io/mesh_io.hpp"

namespace e3d {

namespace fs = std::filesystem;
using io_detail::add_warning;
using io_detail::ImageStash;

namespace {

// tinygltf takes the GLB length as an unsigned int.
constexpr std::size_t kMaxGltfBytes = std::numeric_limits<std::uint32_t>::max();

bool stash_image(tinygltf::Image* image, const int image_idx, std::string* err, std::string*, int,
                 int, const unsigned char* bytes, int size, void* user) {
  try {
    if (image == nullptr || image->bufferView >= 0) return true;
    if (bytes != nullptr && size > 0 && image_idx >= 0) {
      auto* stash = static_cast<ImageStash*>(user);
      stash->bytes[image_idx].assign(bytes, bytes + size);
    }
    return true;
  } catch (const std::exception& e) {
    if (err != nullptr) *err += std::string("cannot keep image data: ") + e.what() + "\n";
    return false;
  }
}

}  // namespace

Mesh read_gltf(const fs::path& path, ReadReport* report) {
  const std::string source = path.string();
  const std::vector<std::uint8_t> bytes = io_detail::read_file_bytes(path, kMaxGltfBytes);
  const bool binary = bytes.size() >= 4 && std::memcmp(bytes.data(), "glTF", 4) == 0;
  const std::string ext = io_detail::lower_extension(path);
  if (ext == ".glb" && !binary) {
    throw InputError(source +
                     ": not a binary glTF file (the first 4 bytes are not 'glTF'); the "
                     "file is corrupt or has the wrong extension");
  }
  if (bytes.empty()) throw InputError(source + ": the file is empty");

  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  ImageStash stash;
  loader.SetImageLoader(&stash_image, &stash);
  std::string err, warn;
  std::string base_dir = path.parent_path().string();
  if (base_dir.empty()) base_dir = ".";
  bool ok = false;
  try {
    if (binary) {
      ok = loader.LoadBinaryFromMemory(&model, &err, &warn, bytes.data(),
                                       static_cast<unsigned int>(bytes.size()), base_dir);
    } else {
      ok = loader.LoadASCIIFromString(&model, &err, &warn,
                                      reinterpret_cast<const char*>(bytes.data()),
                                      static_cast<unsigned int>(bytes.size()), base_dir);
    }
  } catch (const std::exception& e) {
    err += e.what();
    ok = false;
  }
  auto trim = [](std::string s) {
    while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
    return s;
  };
  if (!ok) {
    throw InputError(source + ": cannot read this glTF 2.0 " + (binary ? "binary " : "") +
                     "file (truncated, corrupt, or a file it refers to is missing): " + trim(err));
  }
  // tinygltf's warnings come one per line.
  std::size_t start = 0;
  while (start < warn.size()) {
    std::size_t end = warn.find('\n', start);
    if (end == std::string::npos) end = warn.size();
    const std::string line = trim(warn.substr(start, end - start));
    if (!line.empty()) add_warning(report, source, line);
    start = end + 1;
  }

  Mesh mesh = io_detail::gltf_scene_to_mesh(model, stash, source, report);
  io_detail::finish_mesh(mesh, path, report);
  return mesh;
}

}  // namespace e3d
