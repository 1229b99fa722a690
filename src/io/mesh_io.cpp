#include "io/mesh_io.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <fstream>
#include <system_error>

#include <spdlog/spdlog.h>

#include "core/error.hpp"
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

std::vector<std::uint8_t> read_file_bytes(const fs::path& path, std::size_t max_bytes) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    throw IoError("cannot open '" + path.string() + "': no such file");
  }
  if (fs::is_directory(path, ec)) {
    throw IoError("cannot open '" + path.string() + "': it is a directory");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open '" + path.string() + "': permission denied or unreadable");
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) throw IoError("cannot read '" + path.string() + "'");
  if (static_cast<std::uintmax_t>(size) > max_bytes) {
    throw InputError(path.string() + ": the file is " + std::to_string(size) +
                     " bytes, more than the " + std::to_string(max_bytes) + " this reader accepts");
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

std::shared_ptr<const Image> make_texture(Image image) {
  if (image.channels() == 1) image = convert_channels(image, 3);
  return std::make_shared<const Image>(std::move(image));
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

Mesh read_mesh(const fs::path& path, ReadReport* report) {
  const std::string ext = io_detail::lower_extension(path);
  if (ext == ".gltf" || ext == ".glb") return read_gltf(path, report);
  if (ext == ".obj") return read_obj(path, report);
  if (ext == ".ply") return read_ply(path, report);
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
