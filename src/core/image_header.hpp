#pragma once
// What an encoded image declares about itself, read from its first bytes without decoding, so that
// a header announcing 100000×100000 pixels is refused before a decoder allocates for it (a
// decompression bomb: a few kilobytes of PNG can declare gigabytes of pixels).
//
// Recognized: PNG (IHDR), JPEG (the first SOF marker), WebP (VP8, VP8L and VP8X chunks) and BMP
// (BITMAPINFOHEADER and the OS/2 BITMAPCOREHEADER). These are the formats glTF allows for
// textures (PNG, JPEG; WebP through EXT_texture_webp) and the ones OBJ and PLY models use in
// practice besides formats OpenCV does not read (TGA, DDS).

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>

namespace e3d {

struct ImageHeader {
  std::string format;  // "PNG", "JPEG", "WebP" or "BMP"
  int width = 0;       // pixels, as declared (> 0)
  int height = 0;
  // The most pixels one byte of this encoding can describe, by the format's best compression;
  // 0 where there is no such bound. A header declaring more pixels than the file's size allows
  // describes data the file does not hold (truncated, or a size lie: 121 bytes of JPEG that
  // declare 16399x2813 took the decoder 10 s and 0.7 GB under the fuzzer). PNG: 8256 (deflate's
  // 1032:1 on one-bit rows); Huffman-coded JPEG: 1024 (at least one bit per 8x8 block even in a
  // progressive scan, halved for margin); uncompressed BMP: 8 (one bit per pixel). Arithmetic-
  // coded JPEG, run-length BMP and WebP (lossless WebP encodes a uniform image of any size in a
  // few bytes) have none.
  double max_pixels_per_byte = 0.0;
};

// Whether `header` declares more pixels than `bytes` bytes of its encoding can hold (see
// ImageHeader::max_pixels_per_byte).
[[nodiscard]] bool declares_more_than_it_holds(const ImageHeader& header, std::size_t bytes);

// The declared format and size, or nullopt when the bytes start like none of the recognized
// formats, or the header is cut short or declares a zero size. Never throws; reads only inside
// `bytes`.
[[nodiscard]] std::optional<ImageHeader> read_image_header(std::span<const std::uint8_t> bytes);

}  // namespace e3d
