#pragma once
// The building blocks of the run directory (pipeline/run_directory.hpp, which owns its layout and
// records): the fingerprints run.json holds, atomic writes that name the system's reason when they
// fail, and the lossless raw formats of the state a resume reads back bit for bit.

#include <filesystem>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "core/image.hpp"
#include "core/mesh.hpp"
#include "pipeline/config.hpp"

namespace e3d {

// 64-bit FNV-1a of everything of `mesh` that the loop reads (positions, faces, UVs, normals,
// colours, face materials, material factors, wrap modes and texture pixels), as 16 hex digits.
[[nodiscard]] std::string mesh_fingerprint(const Mesh& mesh);
// FNV-1a of config_to_yaml(config), as 16 hex digits.
[[nodiscard]] std::string config_fingerprint(const RefineConfig& config);
// The keys of config_keys() whose values differ between `a` and `b`, in config_keys() order.
[[nodiscard]] std::vector<std::string> differing_config_keys(const RefineConfig& a,
                                                             const RefineConfig& b);

// Throws IoError naming `dir`, `what` it is ("the run directory", "the output's folder") and the
// system's reason (strerror) when a probe file cannot be created, written, flushed and removed in
// `dir`, which must exist. The probe's name starts with kWriteProbePrefix (a process killed
// during the probe leaves it behind).
void check_writable_directory(const std::filesystem::path& dir, const std::string& what);
inline constexpr const char* kWriteProbePrefix = ".e3d-write-probe-";

// Writes `bytes` to `path` atomically (temporary name, fsync, rename). Throws IoError with the
// path and strerror on any failure (disk full, file size limit, ...); no partial file remains.
void write_file_atomically(const std::filesystem::path& path, std::span<const char> bytes);
// Runs `write` (a writer of another module: write_image, write_mesh, ...); when it throws IoError
// and errno holds a reason that explains a failed write (EFBIG: the file size limit; ENOSPC: disk
// full; EDQUOT, EIO, EROFS), rethrows with that reason (strerror) appended.
void with_write_reason(const std::function<void()>& write);
// The whole file; throws IoError with the path and strerror.
[[nodiscard]] std::string read_file(const std::filesystem::path& path);

// Lossless binary images and meshes (little-endian, as the machine holds them; run directories
// are not meant to move between architectures). Readers throw InputError naming the file for a
// wrong magic, a truncated file or sizes out of range, IoError when it cannot be opened.
void write_raw_image(const std::filesystem::path& path, const Image& image);
[[nodiscard]] Image read_raw_image(const std::filesystem::path& path);
// Every field of Mesh, materials included (texture pixels stored, shared textures stored once
// per material).
void write_raw_mesh(const std::filesystem::path& path, const Mesh& mesh);
[[nodiscard]] Mesh read_raw_mesh(const std::filesystem::path& path);

}  // namespace e3d
