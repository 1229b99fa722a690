#include "core/image_header.hpp"

#include <cstring>

namespace e3d {

namespace {

// Bounds-checked little- and big-endian reads: a read past the end gives nullopt.
class Bytes {
 public:
  explicit Bytes(std::span<const std::uint8_t> b) : b_(b) {}
  [[nodiscard]] bool has(std::size_t offset, std::size_t n) const {
    return offset <= b_.size() && n <= b_.size() - offset;
  }
  [[nodiscard]] bool starts(std::size_t offset, const char* text) const {
    const std::size_t n = std::strlen(text);
    return has(offset, n) && std::memcmp(b_.data() + offset, text, n) == 0;
  }
  [[nodiscard]] std::uint8_t u8(std::size_t i) const { return b_[i]; }
  [[nodiscard]] std::uint32_t le(std::size_t offset, int n) const {
    std::uint32_t v = 0;
    for (int k = n - 1; k >= 0; --k) v = (v << 8) | b_[offset + static_cast<std::size_t>(k)];
    return v;
  }
  [[nodiscard]] std::uint32_t be(std::size_t offset, int n) const {
    std::uint32_t v = 0;
    for (int k = 0; k < n; ++k) v = (v << 8) | b_[offset + static_cast<std::size_t>(k)];
    return v;
  }

 private:
  std::span<const std::uint8_t> b_;
};

std::optional<ImageHeader> make(const char* format, std::uint64_t w, std::uint64_t h,
                                double max_pixels_per_byte) {
  constexpr std::uint64_t kIntMax = 0x7fffffff;
  if (w == 0 || h == 0) return std::nullopt;
  // Sizes beyond int are kept as the largest int: still far over any pixel limit.
  return ImageHeader{format, static_cast<int>(w > kIntMax ? kIntMax : w),
                     static_cast<int>(h > kIntMax ? kIntMax : h), max_pixels_per_byte};
}

std::optional<ImageHeader> png(const Bytes& b) {
  // Signature, then the IHDR chunk (length, type, width, height), which must come first.
  if (!b.has(0, 24) || !b.starts(12, "IHDR")) return std::nullopt;
  return make("PNG", b.be(16, 4), b.be(20, 4), 8256.0);
}

std::optional<ImageHeader> jpeg(const Bytes& b) {
  std::size_t pos = 2;  // after SOI
  while (b.has(pos, 2)) {
    if (b.u8(pos) != 0xFF) return std::nullopt;
    std::uint8_t marker = b.u8(pos + 1);
    ++pos;
    while (marker == 0xFF && b.has(pos, 2)) {  // fill bytes
      ++pos;
      marker = b.u8(pos);
    }
    ++pos;
    if (marker == 0xD8 || marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;
    if (marker == 0xD9 || marker == 0xDA || !b.has(pos, 2)) return std::nullopt;  // no SOF
    const std::uint32_t length = b.be(pos, 2);
    if (length < 2) return std::nullopt;
    const bool sof =
        marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (sof) {
      if (length < 7 || !b.has(pos, 7)) return std::nullopt;
      // SOF9-SOF15 are arithmetic-coded: no bound on how little a block takes.
      return make("JPEG", b.be(pos + 5, 2), b.be(pos + 3, 2), marker >= 0xC9 ? 0.0 : 1024.0);
    }
    pos += length;
  }
  return std::nullopt;
}

std::optional<ImageHeader> webp(const Bytes& b) {
  if (!b.has(0, 30)) return std::nullopt;
  if (b.starts(12, "VP8 ")) {
    // Frame tag (3 bytes), start code 9d 01 2a, then 14-bit width and height.
    if (b.u8(23) != 0x9D || b.u8(24) != 0x01 || b.u8(25) != 0x2A) return std::nullopt;
    return make("WebP", b.le(26, 2) & 0x3FFF, b.le(28, 2) & 0x3FFF, 0.0);
  }
  if (b.starts(12, "VP8L")) {
    if (b.u8(20) != 0x2F) return std::nullopt;
    const std::uint32_t bits = b.le(21, 4);
    return make("WebP", (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1, 0.0);
  }
  if (b.starts(12, "VP8X")) {
    return make("WebP", std::uint64_t{b.le(24, 3)} + 1, std::uint64_t{b.le(27, 3)} + 1, 0.0);
  }
  return std::nullopt;
}

std::optional<ImageHeader> bmp(const Bytes& b) {
  if (!b.has(0, 18)) return std::nullopt;
  const std::uint32_t dib = b.le(14, 4);
  if (dib == 12) {
    if (!b.has(18, 4)) return std::nullopt;
    return make("BMP", b.le(18, 2), b.le(20, 2), 8.0);
  }
  if (dib < 40 || !b.has(18, 8)) return std::nullopt;
  const auto w = static_cast<std::int32_t>(b.le(18, 4));
  const auto h = static_cast<std::int32_t>(b.le(22, 4));  // negative: rows top-down
  if (w <= 0 || h == 0 || h == INT32_MIN) return std::nullopt;
  // Compression 1 and 2 are run-length coded (a delta escape skips 255x255 pixels in 4 bytes).
  const bool rle = b.has(30, 4) && (b.le(30, 4) == 1 || b.le(30, 4) == 2);
  return make("BMP", static_cast<std::uint64_t>(w), static_cast<std::uint64_t>(h < 0 ? -h : h),
              rle ? 0.0 : 8.0);
}

}  // namespace

bool declares_more_than_it_holds(const ImageHeader& header, std::size_t bytes) {
  const double pixels = static_cast<double>(header.width) * static_cast<double>(header.height);
  return header.max_pixels_per_byte > 0.0 &&
         pixels > header.max_pixels_per_byte * static_cast<double>(bytes);
}

std::optional<ImageHeader> read_image_header(std::span<const std::uint8_t> bytes) {
  const Bytes b(bytes);
  if (b.starts(0, "\x89PNG\r\n\x1a\n")) return png(b);
  if (b.has(0, 3) && b.u8(0) == 0xFF && b.u8(1) == 0xD8 && b.u8(2) == 0xFF) return jpeg(b);
  if (b.starts(0, "RIFF") && b.starts(8, "WEBP")) return webp(b);
  if (b.starts(0, "BM")) return bmp(b);
  return std::nullopt;
}

}  // namespace e3d
