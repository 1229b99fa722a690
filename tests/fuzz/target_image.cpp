// Fuzz target of the texture decoding path (targets.hpp).
#include <string>

#include "core/image_header.hpp"
#include "fuzz/targets.hpp"
#include "io/io_common.hpp"

namespace e3d::fuzz {

void run_image(std::span<const std::uint8_t> input) {
  // Under a 2048² texture limit, not the default 8192²: lossless WebP has no bound on pixels per
  // byte (a one-symbol Huffman code costs nothing), so a 38-byte file legitimately decodes into
  // 13185x4097 pixels, 2.5 s in a release build and over 20 s under ASan; at the default limit
  // the fuzzer stopped on such timeouts, which are the documented cost of the limit (README),
  // instead of exploring. The limit check itself is the same code at any value.
  ReadLimits limits;
  limits.max_texture_pixels = std::size_t{2048} * 2048;
  const auto header = read_image_header(input);
  const auto texture = io_detail::decode_texture(input, "fuzz input", limits);
  // What decoded is what the header declared (the pixel limit relies on it).
  if (!header || texture->width() != header->width || texture->height() != header->height) {
    std::abort();
  }
}

}  // namespace e3d::fuzz
