#include "io/mesh_io.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <fstream>
#include <limits>
#include <optional>
#include <system_error>

#include <spdlog/spdlog.h>

#include "core/error.hpp"
#include "core/image_header.hpp"
#include "core/image_io.hpp"
#include "core/mesh_check.hpp"
#include "io/io_common.hpp"

namespace e3d {

namespace fs = std::filesystem;

namespace io_detail {

std::string lower_extension(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

std::size_t max_vertices(const ReadLimits& limits) {
  constexpr std::size_t kMax = std::numeric_limits<std::size_t>::max() / 3;
  return limits.max_faces > kMax ? std::numeric_limits<std::size_t>::max() : 3 * limits.max_faces;
}

InputError over_limit(const std::string& source, const std::string& what, std::size_t limit,
                      const std::string& option) {
  return InputError(source + ": " + what + ", more than the limit of " + std::to_string(limit) +
                    " (" + option + " raises it)");
}

std::vector<std::uint8_t> read_file_bytes(const fs::path& path, std::size_t max_bytes) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    throw IoError("cannot open '" + path.string() + "': no such file");
  }
  if (fs::is_directory(path, ec)) {
    throw IoError("cannot open '" + path.string() + "': it is a directory");
  }
  // A FIFO or a device (/dev/zero) has no size to check and may never end.
  if (!fs::is_regular_file(path, ec)) {
    throw IoError("cannot read '" + path.string() + "': not a regular file");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open '" + path.string() + "': permission denied or unreadable");
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) throw IoError("cannot read '" + path.string() + "'");
  if (static_cast<std::uintmax_t>(size) > max_bytes) {
    throw over_limit(path.string(), "the file has " + std::to_string(size) + " bytes", max_bytes,
                     "the read option max_file_bytes");
  }
  std::vector<std::uint8_t> bytes(static_cast<std::size_t>(size));
  in.seekg(0, std::ios::beg);
  if (size > 0 && !in.read(reinterpret_cast<char*>(bytes.data()), size)) {
    throw IoError("cannot read '" + path.string() + "': read error");
  }
  return bytes;
}

void add_warning(ReadReport* report, const std::string& source, const std::string& message) {
  spdlog::warn("{}: {}", source, message);
  if (report != nullptr) report->warnings.push_back(message);
}

void finish_mesh(Mesh& mesh, const fs::path& path, ReadReport* report) {
  const SanitizeReport s = sanitize_mesh(mesh, path.string());  // logs its own warnings
  if (report != nullptr) {
    report->warnings.insert(report->warnings.end(), s.warnings.begin(), s.warnings.end());
  }
}

std::shared_ptr<const Image> decode_texture(std::span<const std::uint8_t> bytes,
                                            const std::string& what, const ReadLimits& limits) {
  const std::optional<ImageHeader> header = read_image_header(bytes);
  if (!header) {
    throw InputError(what +
                     ": not a PNG, JPEG, WebP or BMP image (the formats textures are read "
                     "in), or its header is damaged; convert the texture to PNG");
  }
  const std::size_t limit = std::min(limits.max_texture_pixels, Image::kMaxPixels);
  const std::size_t pixels =
      static_cast<std::size_t>(header->width) * static_cast<std::size_t>(header->height);
  if (pixels > limit) {
    throw over_limit(what,
                     "the " + header->format + " header declares " + std::to_string(header->width) +
                         "x" + std::to_string(header->height) + " = " + std::to_string(pixels) +
                         " pixels",
                     limit, "max_texture_pixels, --max-texture-pixels");
  }
  Image image = decode_image(bytes, what);
  if (image.channels() == 1) image = convert_channels(image, 3);
  return std::make_shared<const Image>(std::move(image));
}

std::shared_ptr<const Image> read_texture(const fs::path& path, const std::string& what,
                                          const ReadLimits& limits) {
  const std::vector<std::uint8_t> bytes = read_file_bytes(path, limits.max_file_bytes);
  return decode_texture(bytes, what, limits);
}

void check_writable(const Mesh& mesh, const fs::path& target) {
  const std::string what = "cannot write '" + target.string() + "': ";
  if (mesh.faces.empty()) throw InputError(what + "the mesh has no faces");
  const std::size_t nf = mesh.faces.size();
  if ((!mesh.uv_faces.empty() && mesh.uv_faces.size() != nf) ||
      (!mesh.normal_faces.empty() && mesh.normal_faces.size() != nf) ||
      (!mesh.face_materials.empty() && mesh.face_materials.size() != nf) ||
      (!mesh.colors.empty() && mesh.colors.size() != mesh.positions.size())) {
    throw InputError(what + "the mesh's index arrays have inconsistent sizes");
  }
  auto check = [&](const std::vector<Eigen::Vector3i>& faces, std::size_t n, const char* name) {
    for (const auto& f : faces) {
      if ((f.array() < 0).any() || (f.array() >= static_cast<int>(n)).any()) {
        throw InputError(what + "a face has a " + name + " index out of range");
      }
    }
  };
  check(mesh.faces, mesh.positions.size(), "vertex");
  check(mesh.uv_faces, mesh.uvs.size(), "UV");
  check(mesh.normal_faces, mesh.normals.size(), "normal");
  const int n_mat = std::max(1, static_cast<int>(mesh.materials.size()));
  for (int m : mesh.face_materials) {
    if (m < 0 || m >= n_mat) throw InputError(what + "a face has a material index out of range");
  }
  for (const auto& p : mesh.positions) {
    if (!p.allFinite()) throw InputError(what + "the mesh has NaN or infinite positions");
  }
}

void append_float(std::string& out, float value) {
  char buf[32];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), value);
  if (ec != std::errc{}) {
    out += '0';
    return;
  }
  out.append(buf, end);
}

}  // namespace io_detail

Mesh read_mesh(const fs::path& path, ReadReport* report, const ReadOptions& options) {
  const std::string ext = io_detail::lower_extension(path);
  if (ext == ".gltf" || ext == ".glb") return read_gltf(path, report, options);
  if (ext == ".obj") return read_obj(path, report, options);
  if (ext == ".ply") return read_ply(path, report, options);
  throw InputError("cannot read '" + path.string() + "': unknown mesh extension '" + ext +
                   "' (supported: " + supported_mesh_extensions() + ")");
}

void write_mesh(const fs::path& path, const Mesh& mesh) {
  const std::string ext = io_detail::lower_extension(path);
  if (ext == ".glb") return write_glb(path, mesh);
  if (ext == ".obj") return write_obj(path, mesh);
  if (ext == ".ply") return write_ply(path, mesh);
  throw InputError("cannot write '" + path.string() + "': unknown mesh extension '" + ext +
                   "' (use .glb, .obj or .ply)");
}

const char* supported_mesh_extensions() { return ".gltf .glb .obj .ply"; }

}  // namespace e3d
