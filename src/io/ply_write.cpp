// PLY writer: binary little-endian (the compact form every PLY reader takes), written by hand
// since the layout is a few lines of header and two packed arrays. See write_ply in mesh_io.hpp.

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>

#include "core/atomic_write.hpp"
#include "core/error.hpp"
#include "io/io_common.hpp"
#include "io/mesh_io.hpp"

namespace e3d {

namespace fs = std::filesystem;

namespace {

// Appends the little-endian bytes of a 4-byte value.
template <typename T>
void put(std::string& out, T value) {
  static_assert(sizeof(T) == 4);
  char b[4];
  std::memcpy(b, &value, 4);
  if constexpr (std::endian::native == std::endian::big) std::reverse(b, b + 4);
  out.append(b, 4);
}

std::uint8_t to_uchar(float c) {
  // NaN → 0; otherwise clamp to [0, 1] and round, the inverse of the reader's c / 255.
  if (!(c > 0.0f)) return 0;
  return static_cast<std::uint8_t>(std::lround(std::min(c, 1.0f) * 255.0f));
}

// Normals go out per vertex only when they already are per vertex; other layouts (per corner,
// per face) would need the vertices split, which PLY users do not expect from a patch mesh.
bool has_vertex_normals(const Mesh& mesh) {
  return mesh.has_normals() && mesh.normal_faces == mesh.faces &&
         mesh.normals.size() == mesh.positions.size();
}

}  // namespace

void write_ply(const fs::path& path, const Mesh& mesh) {
  io_detail::check_writable(mesh, path);
  const bool normals = has_vertex_normals(mesh);
  const bool colors = mesh.has_colors();

  std::string out = "ply\nformat binary_little_endian 1.0\ncomment written by elevate3d\n";
  out += "element vertex " + std::to_string(mesh.positions.size()) + "\n";
  out += "property float x\nproperty float y\nproperty float z\n";
  if (normals) out += "property float nx\nproperty float ny\nproperty float nz\n";
  if (colors) out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out += "element face " + std::to_string(mesh.faces.size()) + "\n";
  out += "property list uchar int vertex_indices\nend_header\n";

  const std::size_t vertex_bytes = 12 + (normals ? 12 : 0) + (colors ? 3 : 0);
  out.reserve(out.size() + mesh.positions.size() * vertex_bytes + mesh.faces.size() * 13);
  for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
    for (int k = 0; k < 3; ++k) put(out, mesh.positions[v][k]);
    if (normals) {
      for (int k = 0; k < 3; ++k) put(out, mesh.normals[v][k]);
    }
    if (colors) {
      for (int k = 0; k < 3; ++k) out.push_back(static_cast<char>(to_uchar(mesh.colors[v][k])));
    }
  }
  for (const Eigen::Vector3i& f : mesh.faces) {
    out.push_back(3);
    for (int k = 0; k < 3; ++k) put(out, static_cast<std::int32_t>(f[k]));
  }

  write_atomically(path, [&](const fs::path& tmp) {
    std::ofstream file(tmp, std::ios::binary);
    if (!file) throw IoError("cannot write '" + path.string() + "': cannot create the file");
    file.write(out.data(), static_cast<std::streamsize>(out.size()));
    file.close();
    if (!file) throw IoError("cannot write '" + path.string() + "': write failed (disk full?)");
  });
}

}  // namespace e3d
