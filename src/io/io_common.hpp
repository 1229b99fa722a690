#pragma once
// Helpers shared by the readers and writers of src/io (not part of the library's interface).

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/image.hpp"
#include "core/mesh.hpp"
#include "io/mesh_io.hpp"

namespace e3d::io_detail {

// Vertices a reader accepts under `limits`: three per face (every triangle with corners of its
// own, as a glTF primitive without indices has them).
[[nodiscard]] std::size_t max_vertices(const ReadLimits& limits);

// The InputError for a declared size over a limit: "<source>: <what>, more than the limit of
// <limit> (<option> raises it)", where `what` gives the size ("the header declares 10^12
// vertices") and `option` names the read option and, where there is one, the command-line flag
// ("max_faces, --max-faces").
[[nodiscard]] InputError over_limit(const std::string& source, const std::string& what,
                                    std::size_t limit, const std::string& option);

// Lower-case extension with the dot (".glb"), "" when there is none.
std::string lower_extension(const std::filesystem::path& path);

// The whole file. Throws IoError when it cannot be opened or read (or is not a regular file),
// InputError (over_limit, option max_file_bytes) when it is larger than `max_bytes`.
std::vector<std::uint8_t> read_file_bytes(const std::filesystem::path& path, std::size_t max_bytes);

// Logs `message` (prefixed with `source`) through spdlog and appends it to `report`, if any.
void add_warning(ReadReport* report, const std::string& source, const std::string& message);

// The last step of every reader: sanitize_mesh() with the file's name, its warnings appended
// to `report`.
void finish_mesh(Mesh& mesh, const std::filesystem::path& path, ReadReport* report);

// A model's texture from its encoded bytes (`what` names it in messages), in the form Material
// expects (grey is expanded to RGB, RGB(A) kept). The header must be PNG, JPEG, WebP or BMP
// (core/image_header.hpp) and declare at most limits.max_texture_pixels, checked before decoding.
// Throws InputError otherwise, or when the image does not decode.
std::shared_ptr<const Image> decode_texture(std::span<const std::uint8_t> bytes,
                                            const std::string& what, const ReadLimits& limits);
// The same for a texture file (at most limits.max_file_bytes). IoError when it cannot be read.
std::shared_ptr<const Image> read_texture(const std::filesystem::path& path,
                                          const std::string& what, const ReadLimits& limits);

// Checks what a writer relies on: at least one face, index arrays sized like faces, every index in
// range, finite positions. Throws InputError naming `target` otherwise.
void check_writable(const Mesh& mesh, const std::filesystem::path& target);

// Shortest decimal text that reads back as the same float (std::to_chars).
void append_float(std::string& out, float value);

}  // namespace e3d::io_detail
