// glTF 2.0 reader (.gltf + .bin + images, .glb), the file side: tinygltf parses the JSON and
// loads buffers; the loader callback only keeps the bytes of URI images (decoded later, in the
// scene walk of gltf_scene.cpp, whose accessor reads go through gltf_accessors.hpp).
//
// External files (buffer and image URIs) are confined to the model's folder (ReadOptions in
// io/mesh_io.hpp) twice: every reference is checked before tinygltf runs, with a message that
// names it, and tinygltf itself opens files only through callbacks that refuse anything outside
// the folder (also its fall-back search of the working directory), a FIFO or device, and a file
// over max_file_bytes, so that what it opens cannot differ from what was checked.

#include <tiny_gltf.h>

#include <array>
#include <cstring>
#include <limits>
#include <optional>

#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "io/gltf_scene.hpp"
#include "io/io_common.hpp"
#include "io/mesh_io.hpp"
#include "io/model_folder.hpp"

namespace e3d {

namespace fs = std::filesystem;
using io_detail::add_warning;
using io_detail::ImageStash;
using io_detail::ModelFolder;

namespace {

// tinygltf takes the GLB length as an unsigned int.
constexpr std::size_t kMaxGltfBytes = std::numeric_limits<std::uint32_t>::max();

// Extensions that change how buffers or images must be decoded; without them the data is garbage.
constexpr std::array<const char*, 4> kUnsupportedRequired = {
    "KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression",
    "KHR_texture_basisu"};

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

// The file system as tinygltf sees it.
struct FsGuard {
  const ModelFolder* folder = nullptr;
  std::size_t max_bytes = 0;
  std::string refused;  // the first path refused by ReadWholeFile
};

bool guarded_exists(const std::string& path, void* user) {
  const auto* guard = static_cast<const FsGuard*>(user);
  std::error_code ec;
  return guard->folder->contains(path) && fs::is_regular_file(path, ec);
}

std::string unexpanded(const std::string& path, void*) { return path; }

bool guarded_read(std::vector<unsigned char>* out, std::string* err, const std::string& path,
                  void* user) {
  auto* guard = static_cast<FsGuard*>(user);
  if (!guard->folder->contains(path)) {
    if (guard->refused.empty()) guard->refused = path;
    if (err != nullptr) *err += "'" + path + "' is outside the model's folder\n";
    return false;
  }
  try {
    *out = io_detail::read_file_bytes(path, guard->max_bytes);
    return true;
  } catch (const std::exception& e) {
    if (err != nullptr) *err += std::string(e.what()) + "\n";
    return false;
  }
}

bool no_write(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
  if (err != nullptr) *err += "the glTF reader writes no files\n";
  return false;
}

// The JSON text of a .gltf, or the JSON chunk of a .glb; nullopt when a GLB's header is broken
// (tinygltf then reports it).
std::optional<std::string_view> json_text(const std::vector<std::uint8_t>& bytes, bool binary) {
  const auto* text = reinterpret_cast<const char*>(bytes.data());
  if (!binary) return std::string_view(text, bytes.size());
  if (bytes.size() < 20) return std::nullopt;
  std::uint32_t length = 0, type = 0;
  std::memcpy(&length, bytes.data() + 12, 4);
  std::memcpy(&type, bytes.data() + 16, 4);
  if (type != 0x4E4F534A || length > bytes.size() - 20) return std::nullopt;
  return std::string_view(text + 20, length);
}

// Checks every buffer and image URI before tinygltf opens anything: confinement (ModelFolder),
// and a buffer's declared byteLength against max_file_bytes and the size of its file.
void check_references(std::string_view json, const ModelFolder& folder, const ReadLimits& limits,
                      const std::string& source) {
  // Only "buffers" and "images" are kept (the rest of a large file is parsed and dropped).
  const auto keep = [](int depth, nlohmann::json::parse_event_t event, nlohmann::json& parsed) {
    return depth != 1 || event != nlohmann::json::parse_event_t::key || parsed == "buffers" ||
           parsed == "images";
  };
  const nlohmann::json j =
      nlohmann::json::parse(json.begin(), json.end(), keep, /*allow_exceptions=*/false);
  if (!j.is_object()) return;  // malformed: tinygltf says what is wrong
  for (const char* array : {"buffers", "images"}) {
    const auto it = j.find(array);
    if (it == j.end() || !it->is_array()) continue;
    for (std::size_t i = 0; i < it->size(); ++i) {
      const nlohmann::json& entry = (*it)[i];
      if (!entry.is_object()) continue;
      const std::string name = std::string(array) + "[" + std::to_string(i) + "]";
      const auto length = entry.find("byteLength");
      std::optional<std::size_t> declared;
      if (length != entry.end() && length->is_number_unsigned()) {
        declared = length->get<std::size_t>();
        if (*declared > limits.max_file_bytes) {
          throw io_detail::over_limit(
              source, name + " declares a byteLength of " + std::to_string(*declared),
              limits.max_file_bytes, "the read option max_file_bytes");
        }
      }
      const auto uri = entry.find("uri");
      if (uri == entry.end() || !uri->is_string()) continue;
      const std::string& text = uri->get_ref<const std::string&>();
      if (text.rfind("data:", 0) == 0) continue;
      const fs::path file =
          folder.resolve(text, ModelFolder::Kind::kUri, folder.folder(), name + ".uri");
      std::error_code ec;
      const std::uintmax_t size = fs::file_size(file, ec);
      if (declared && !ec && fs::is_regular_file(file, ec) && size != *declared) {
        throw InputError(source + ": " + name + " declares a byteLength of " +
                         std::to_string(*declared) + " but its file '" + text + "' has " +
                         std::to_string(size) + " bytes; the file is truncated or corrupt");
      }
    }
  }
}

}  // namespace

Mesh read_gltf(const fs::path& path, ReadReport* report, const ReadOptions& options) {
  const std::string source = path.string();
  const ReadLimits& limits = options.limits;
  const std::vector<std::uint8_t> bytes =
      io_detail::read_file_bytes(path, std::min(kMaxGltfBytes, limits.max_file_bytes));
  const bool binary = bytes.size() >= 4 && std::memcmp(bytes.data(), "glTF", 4) == 0;
  const std::string ext = io_detail::lower_extension(path);
  if (ext == ".glb" && !binary) {
    throw InputError(source +
                     ": not a binary glTF file (the first 4 bytes are not 'glTF'); the "
                     "file is corrupt or has the wrong extension");
  }
  if (bytes.empty()) throw InputError(source + ": the file is empty");
  const ModelFolder folder(path, options);
  if (const auto json = json_text(bytes, binary)) check_references(*json, folder, limits, source);

  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  ImageStash stash;
  loader.SetImageLoader(&stash_image, &stash);
  FsGuard guard{&folder, limits.max_file_bytes, {}};
  loader.SetFsCallbacks({&guarded_exists, &unexpanded, &guarded_read, &no_write, &guard});
  std::string err, warn;
  const std::string base_dir = folder.folder().string();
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
  if (!guard.refused.empty()) {
    throw InputError(source + ": refers to '" + guard.refused + "', outside the model's folder '" +
                     folder.folder().string() +
                     "' (--allow-external-files, or the read option allow_external_files, "
                     "follows references anywhere)");
  }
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

  for (const std::string& extension : model.extensionsRequired) {
    for (const char* unsupported : kUnsupportedRequired) {
      if (extension == unsupported) {
        throw InputError(source + ": the file requires the glTF extension " + extension +
                         ", which this reader does not support; decompress it first (for example "
                         "with `gltf-transform copy` or `gltfpack -noq`)");
      }
    }
  }
  Mesh mesh = io_detail::gltf_scene_to_mesh(model, stash, source, limits, report);
  io_detail::finish_mesh(mesh, path, report);
  return mesh;
}

}  // namespace e3d
