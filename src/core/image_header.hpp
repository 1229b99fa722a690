#pragma once
// What an encoded image declares about itself, read from its first bytes without decoding, so that
// a header announcing 100000×100000 pixels is refused before a decoder allocates for it (a
// decompression bomb: a few kilobytes of PNG can declare gigabytes of pixels).
//
// Recognized: PNG (IHDR), JPEG (the first SOF marker), WebP (VP8, VP8L and VP8X chunks) and BMP
// (BITMAPINFOHEADER and the OS/2 BITMAPCOREHEADER). These are the formats glTF allows for
// textures (PNG, JPEG; WebP through EXT_texture_webp) and the ones OBJ and PLY models use in
// practice besides formats OpenCV does not read (TGA, DDS).

#include <cstdint>
#include <optional>
#include <span>
#include <string>

namespace e3d {

struct ImageHeader {
  std::string format;  // "PNG", "JPEG", "WebP" or "BMP"
  int width = 0;       // pixels, as declared (> 0)
  int height = 0;
};

// The declared format and size, or nullopt when the bytes start like none of the recognized
// formats, or the header is cut short or declares a zero size. Never throws; reads only inside
// `bytes`.
[[nodiscard]] std::optional<ImageHeader> read_image_header(std::span<const std::uint8_t> bytes);

}  // namespace e3d
