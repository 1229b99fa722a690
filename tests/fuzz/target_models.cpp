// Fuzz targets of the model readers (targets.hpp).
#include <cstring>

#include "fuzz/fuzz_files.hpp"
#include "fuzz/targets.hpp"
#include "io/mesh_io.hpp"

namespace e3d::fuzz {

void run_gltf(std::span<const std::uint8_t> input) {
  const bool glb = input.size() >= 4 && std::memcmp(input.data(), "glTF", 4) == 0;
  (void)read_mesh(write_parts(input, glb ? "m.glb" : "m.gltf"));
}

void run_obj(std::span<const std::uint8_t> input) { (void)read_mesh(write_parts(input, "m.obj")); }

void run_ply(std::span<const std::uint8_t> input) { (void)read_mesh(write_parts(input, "m.ply")); }

}  // namespace e3d::fuzz
