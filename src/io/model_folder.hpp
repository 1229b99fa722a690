#pragma once
// Confinement of a model's external references to its folder (internal to src/io; the rule is
// ReadOptions' in io/mesh_io.hpp): one object per read, asked by each reader before it opens a
// file the model names.

#include <filesystem>
#include <optional>
#include <string>

#include "io/mesh_io.hpp"

namespace e3d::io_detail {

class ModelFolder {
 public:
  // How a reference is written: a file path (OBJ mtllib, MTL map_Kd, PLY TextureFile; '\' is
  // read as '/', as exporters on Windows write them) or a glTF URI reference (percent-decoded
  // first, schemes refused, data: URIs handled by the caller).
  enum class Kind { kPath, kUri };

  // `model`: the model file as given to the reader, which must exist. Throws IoError when its
  // folder cannot be resolved.
  ModelFolder(const std::filesystem::path& model, const ReadOptions& options);

  // The file that `reference` (as written; `what` says where, e.g. "mtllib" or "images[2].uri")
  // names, relative to `base` (the model's folder, or the folder of the MTL that names it). The
  // file need not exist: the caller warns when it does not. When confined, throws InputError
  // naming the model file, `what`, the reference and the reason when it is absolute, leaves the
  // folder through '..', reaches outside through a symbolic link, has a URI scheme or a
  // malformed percent-escape. `beside_fallback`: an absolute path is looked up by its file name
  // in `base` first (exporters' absolute texture paths), and read from there when found.
  [[nodiscard]] std::filesystem::path resolve(const std::string& reference, Kind kind,
                                              const std::filesystem::path& base,
                                              const std::string& what,
                                              bool beside_fallback = false) const;

  // Whether `path` (absolute, or relative to the working directory) lies inside the folder once
  // '..' and, for the part that exists, symbolic links are resolved. Always true when references
  // may leave the folder.
  [[nodiscard]] bool contains(const std::filesystem::path& path) const;

  // The model's folder, absolute and lexically normal.
  [[nodiscard]] const std::filesystem::path& folder() const { return folder_; }
  [[nodiscard]] bool confined() const { return confined_; }

 private:
  [[noreturn]] void refuse(const std::string& what, const std::string& reference,
                           const std::string& reason) const;

  std::filesystem::path model_;
  std::filesystem::path folder_;
  std::filesystem::path canonical_folder_;
  bool confined_ = true;
};

// A URI reference percent-decoded the way tinygltf decodes it before opening the file ('+' is a
// space), so that what is checked is what is opened. nullopt for a '%' not followed by two hex
// digits, or an escape that decodes to NUL.
[[nodiscard]] std::optional<std::string> decode_uri(const std::string& uri);

// The scheme of a URI ("http" for "http://host/x", "data" for "data:..."), or "" when the
// reference has none (RFC 3986: a letter, then letters, digits, '+', '-' or '.', then ':' before
// any '/', '?' or '#').
[[nodiscard]] std::string uri_scheme(const std::string& uri);

}  // namespace e3d::io_detail
