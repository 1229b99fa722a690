// Fuzz target of the texture decoding path (targets.hpp).
#include <string>

#include "core/image_header.hpp"
#include "fuzz/targets.hpp"
#include "io/io_common.hpp"

namespace e3d::fuzz {

void run_image(std::span<const std::uint8_t> input) {
  const auto header = read_image_header(input);
  const auto texture = io_detail::decode_texture(input, "fuzz input", ReadLimits{});
  // What decoded is what the header declared (the pixel limit relies on it).
  if (!header || texture->width() != header->width || texture->height() != header->height) {
    std::abort();
  }
}

}  // namespace e3d::fuzz
