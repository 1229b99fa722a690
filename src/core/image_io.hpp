#pragma once
// Image files: PNG (8 and 16 bit), JPEG and OpenEXR (32-bit float), through OpenCV's imgcodecs.
// Read images come back as float32 RGB(A) or grey in [0, 1] (EXR values as stored).

#include <cstdint>
#include <filesystem>
#include <span>
#include <vector>

#include "core/image.hpp"

namespace e3d {

enum class BitDepth { k8, k16, kFloat };

// Reads a PNG/JPEG/EXR (or any format OpenCV decodes) into float RGB(A)/grey. BGR is converted
// to RGB. Throws IoError if the file cannot be opened and InputError if it is not a decodable
// image or is larger than Image::kMaxPixels.
Image read_image(const std::filesystem::path& path);

// Decodes an encoded image held in memory (e.g. a PNG embedded in a GLB). `what` names the
// source in error messages. Same conventions and errors as read_image; a header that
// read_image_header() understands (core/image_header.hpp) is checked against Image::kMaxPixels
// before anything is decoded.
Image decode_image(std::span<const std::uint8_t> bytes, const std::string& what);

// Writes `image` with the format chosen by the extension (.png, .jpg/.jpeg, .exr). PNG takes
// k8 or k16, JPEG only k8, EXR always stores float32 whatever `depth` says. Colour is clamped to
// [0, 1] and rounded for integer formats. The file is written to a temporary name beside `path`
// and renamed, so a failed write never leaves a half-written file. Throws IoError/InputError.
void write_image(const std::filesystem::path& path, const Image& image,
                 BitDepth depth = BitDepth::k8);

// Encodes to PNG bytes in memory (8 or 16 bit), for embedding in GLB files.
std::vector<std::uint8_t> encode_png(const Image& image, BitDepth depth = BitDepth::k8);

}  // namespace e3d
