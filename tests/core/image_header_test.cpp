// read_image_header against what OpenCV's encoders write (so the offsets are the real formats'),
// and against truncated and lying headers.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/image.hpp"
#include "core/image_header.hpp"
#include "core/image_io.hpp"

namespace e3d {
namespace {

std::vector<std::uint8_t> encoded(const std::string& ext, int w, int h, int channels) {
  const cv::Mat m(h, w, CV_8UC(channels), cv::Scalar(10, 200, 30, 255));
  std::vector<std::uint8_t> out;
  EXPECT_TRUE(cv::imencode(ext, m, out)) << ext;
  return out;
}

TEST(ImageHeader, ReadsTheSizeOpenCvsEncodersWrite) {
  struct Case {
    const char* ext;
    const char* format;
    int channels;
  };
  for (const Case c :
       {Case{".png", "PNG", 3}, Case{".png", "PNG", 4}, Case{".jpg", "JPEG", 3},
        Case{".bmp", "BMP", 3}, Case{".webp", "WebP", 3}, Case{".webp", "WebP", 4}}) {
    for (const auto& [w, h] : {std::pair{37, 5}, std::pair{1, 300}, std::pair{640, 480}}) {
      const auto bytes = encoded(c.ext, w, h, c.channels);
      const auto header = read_image_header(bytes);
      ASSERT_TRUE(header) << c.ext << " " << w << "x" << h;
      EXPECT_EQ(header->format, c.format);
      EXPECT_EQ(header->width, w) << c.ext;
      EXPECT_EQ(header->height, h) << c.ext;
    }
  }
  // WebP lossless (VP8L) too.
  const cv::Mat m(9, 13, CV_8UC3, cv::Scalar(1, 2, 3));
  std::vector<std::uint8_t> lossless;
  ASSERT_TRUE(cv::imencode(".webp", m, lossless, {cv::IMWRITE_WEBP_QUALITY, 101}));
  const auto h = read_image_header(lossless);
  ASSERT_TRUE(h);
  EXPECT_EQ(h->width, 13);
  EXPECT_EQ(h->height, 9);
}

TEST(ImageHeader, TruncatedOrUnknownGivesNothing) {
  const auto png = encoded(".png", 8, 8, 3);
  for (std::size_t n = 0; n < 24; ++n) {
    EXPECT_FALSE(read_image_header(std::span(png).first(n))) << n;
  }
  const auto jpg = encoded(".jpg", 8, 8, 3);
  EXPECT_FALSE(read_image_header(std::span(jpg).first(20)));
  const std::vector<std::uint8_t> ppm = {'P', '6', '\n', '2', ' ', '2', '\n'};
  EXPECT_FALSE(read_image_header(ppm));
  EXPECT_FALSE(read_image_header({}));
}

TEST(ImageHeader, DecodeImageRefusesAHeaderOverTheImageLimit) {
  std::vector<std::uint8_t> png = encoded(".png", 8, 8, 3);
  // IHDR width and height (big-endian, bytes 16-23) rewritten to 100000 × 100000.
  for (int k = 0; k < 2; ++k) {
    png[16 + 4 * k] = 0x00;
    png[17 + 4 * k] = 0x01;
    png[18 + 4 * k] = 0x86;
    png[19 + 4 * k] = 0xA0;
  }
  ASSERT_EQ(read_image_header(png)->width, 100000);
  try {
    (void)decode_image(png, "bomb.png");
    FAIL() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("100000x100000"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bomb.png"), std::string::npos) << e.what();
  }
}

// Found by the image fuzzer (tests/fuzz_corpus/image/slow-unit-*): 121 bytes of JPEG whose SOF
// declares 16399x2813 decoded, from data the file does not hold, into 46M grey pixels (10 s and
// 0.7 GB under the fuzzer). Refused from the header; uniform images that compress far better
// than real textures still decode.
TEST(ImageHeader, DecodeImageRefusesMorePixelsThanTheBytesCanHold) {
  std::vector<std::uint8_t> jpg = encoded(".jpg", 8, 8, 1);
  std::size_t sof = 2;
  while (!(jpg[sof] == 0xFF && jpg[sof + 1] == 0xC0)) ++sof;
  jpg[sof + 5] = 0x0A;  // height 2813
  jpg[sof + 6] = 0xFD;
  jpg[sof + 7] = 0x40;  // width 16399
  jpg[sof + 8] = 0x0F;
  const auto h = read_image_header(jpg);
  ASSERT_TRUE(h);
  EXPECT_EQ(h->width, 16399);
  EXPECT_EQ(h->height, 2813);
  EXPECT_TRUE(declares_more_than_it_holds(*h, jpg.size()));
  try {
    (void)decode_image(jpg, "tiny.jpg");
    FAIL() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("truncated or its header lies"), std::string::npos)
        << e.what();
  }
  for (const char* ext : {".png", ".jpg", ".bmp"}) {
    const std::vector<std::uint8_t> uniform = encoded(ext, 2000, 2000, 3);
    const auto u = read_image_header(uniform);
    ASSERT_TRUE(u) << ext;
    EXPECT_FALSE(declares_more_than_it_holds(*u, uniform.size()))
        << ext << ": " << uniform.size() << " bytes";
    EXPECT_EQ(decode_image(uniform, ext).width(), 2000);
  }
}

}  // namespace
}  // namespace e3d
