#pragma once
// Helpers shared by the readers and writers of src/io (not part of the library's interface).

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "core/image.hpp"
#include "core/mesh.hpp"
#include "io/mesh_io.hpp"

namespace e3d::io_detail {

// Limits that keep a hostile file from making a reader allocate without bound. A real model this
// large is beyond what the pipeline can process anyway; the message says so.
inline constexpr std::size_t kMaxTriangles = std::size_t{1} << 25;  // 33.5M
inline constexpr std::size_t kMaxVertices = std::size_t{1} << 25;

// Lower-case extension with the dot (".glb"), "" when there is none.
std::string lower_extension(const std::filesystem::path& path);

// The whole file. Throws IoError when it cannot be opened or read, InputError when it is larger
// than `max_bytes`.
std::vector<std::uint8_t> read_file_bytes(const std::filesystem::path& path, std::size_t max_bytes);

// Logs `message` (prefixed with `source`) through spdlog and appends it to `report`, if any.
void add_warning(ReadReport* report, const std::string& source, const std::string& message);

// The last step of every reader: sanitize_mesh() with the file's name, its warnings appended
// to `report`.
void finish_mesh(Mesh& mesh, const std::filesystem::path& path, ReadReport* report);

// A decoded texture in the form Material expects: grey is expanded to RGB, RGB(A) kept.
std::shared_ptr<const Image> make_texture(Image image);

// Checks what a writer relies on: at least one face, index arrays sized like faces, every index in
// range, finite positions. Throws InputError naming `target` otherwise.
void check_writable(const Mesh& mesh, const std::filesystem::path& target);

// Shortest decimal text that reads back as the same float (std::to_chars).
void append_float(std::string& out, float value);

}  // namespace e3d::io_detail
