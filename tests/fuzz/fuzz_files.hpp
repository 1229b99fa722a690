#pragma once
// Helpers of the model fuzz targets: the scratch folder and the multi-file input format of
// targets.hpp.

#include <cstdint>
#include <filesystem>
#include <span>

namespace e3d::fuzz {

// Empties this process's scratch folder (in /dev/shm when there is one), writes the input's
// parts there, the first as `model_name`, and returns the model's path.
std::filesystem::path write_parts(std::span<const std::uint8_t> input, const char* model_name);

}  // namespace e3d::fuzz
