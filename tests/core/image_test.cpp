#include "core/image.hpp"

#include <gtest/gtest.h>

#include <unistd.h>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <opencv2/core.hpp>

#include "core/error.hpp"
#include "core/image_io.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

Image ramp(int h, int w, int c) {
  Image img(h, w, c);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int k = 0; k < c; ++k) {
        img.at(y, x, k) = static_cast<float>((x * 7 + y * 13 + k * 29) % 256) / 255.0f;
      }
    }
  }
  return img;
}

fs::path temp_dir() {
  const fs::path dir = fs::temp_directory_path() / ("e3d_image_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return dir;
}

TEST(Image, RejectsBadShapes) {
  EXPECT_THROW(Image(0, 4, 3), InputError);
  EXPECT_THROW(Image(4, 4, 2), InputError);
  EXPECT_THROW(Image(20000, 20000, 1), InputError);
}

TEST(Image, MatRoundTripKeepsValuesAndOrder) {
  const Image img = ramp(5, 7, 3);
  const cv::Mat m = to_mat(img);
  ASSERT_EQ(m.type(), CV_32FC3);
  EXPECT_FLOAT_EQ(m.at<cv::Vec3f>(2, 3)[1], img.at(2, 3, 1));
  EXPECT_EQ(from_mat(m), img);
  cv::Mat m8(2, 2, CV_8UC1, cv::Scalar(255));
  EXPECT_FLOAT_EQ(from_mat(m8).at(1, 1), 1.0f);
}

TEST(ImageIo, EightBitPngRoundTripIsExact) {
  const fs::path p = temp_dir() / "ramp8.png";
  const Image img = ramp(9, 11, 4);
  write_image(p, img);
  const Image back = read_image(p);
  ASSERT_EQ(back.channels(), 4);
  float worst = 0.0f;
  for (std::size_t i = 0; i < img.data().size(); ++i) {
    worst = std::max(worst, std::abs(back.data()[i] - img.data()[i]));
  }
  EXPECT_LT(worst, 1e-6f);  // values are k/255: no quantization loss
}

TEST(ImageIo, SixteenBitPngKeepsSixteenBits) {
  const fs::path p = temp_dir() / "fine16.png";
  Image img(1, 3, 1);
  img.at(0, 0) = 0.0f;
  img.at(0, 1) = 1000.0f / 65535.0f;  // not representable in 8 bits
  img.at(0, 2) = 1.0f;
  write_image(p, img, BitDepth::k16);
  const Image back = read_image(p);
  EXPECT_NEAR(back.at(0, 1), 1000.0f / 65535.0f, 1e-7f);
}

TEST(ImageIo, ExrKeepsFloatsAndInfinity) {
  const fs::path p = temp_dir() / "depth.exr";
  Image img(2, 2, 1, 0.25f);
  img.at(0, 1) = 3.75e-3f;
  img.at(1, 0) = std::numeric_limits<float>::infinity();
  write_image(p, img, BitDepth::kFloat);
  const Image back = read_image(p);
  EXPECT_FLOAT_EQ(back.at(0, 1), 3.75e-3f);
  EXPECT_TRUE(std::isinf(back.at(1, 0)));
}

TEST(ImageIo, JpegIsCloseAndColourOrderIsRgb) {
  const fs::path p = temp_dir() / "red.jpg";
  Image img(16, 16, 3, 0.0f);
  for (int y = 0; y < 16; ++y) {
    for (int x = 0; x < 16; ++x) img.at(y, x, 0) = 1.0f;
  }
  write_image(p, img);
  const Image back = read_image(p);
  EXPECT_GT(back.at(8, 8, 0), 0.9f);
  EXPECT_LT(back.at(8, 8, 2), 0.1f);
}

TEST(ImageIo, ErrorsNameTheFile) {
  const fs::path dir = temp_dir();
  try {
    read_image(dir / "missing.png");
    FAIL();
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("missing.png"), std::string::npos);
  }
  const fs::path junk = dir / "junk.png";
  { std::ofstream(junk) << "this is not a png"; }
  EXPECT_THROW(read_image(junk), InputError);
  EXPECT_THROW(write_image(dir / "x.bmpx", ramp(2, 2, 3)), InputError);
  EXPECT_THROW(write_image(dir / "no_such_dir" / "x.png", ramp(2, 2, 3)), IoError);
  EXPECT_FALSE(fs::exists(dir / "x.bmpx"));
}

}  // namespace
}  // namespace e3d
