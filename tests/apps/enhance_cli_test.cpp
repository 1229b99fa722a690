// Runs `elevate3d enhance` as a user would on tiny images: outputs, progress and bad input.

#include <gtest/gtest.h>

#include <unistd.h>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "core/image.hpp"
#include "core/image_io.hpp"
#include "run_cli.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

using testing_cli::CliRun;

CliRun run(const std::string& args) { return testing_cli::run_cli("enhance " + args); }

using testing_cli::q;

Image stripes(int h, int w, double phase) {
  Image im(h, w, 3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        im.at(y, x, c) = static_cast<float>(0.5 + 0.4 * std::sin(0.6 * x + 0.25 * y + c + phase));
      }
    }
  }
  return im;
}

class EnhanceCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("e3d_enhance_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    in_ = dir_ / "in.png";
    write_image(in_, stripes(32, 32, 0.0));
    out_ = dir_ / "out.png";
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
  fs::path in_;
  fs::path out_;
};

TEST_F(EnhanceCli, RefinesAndReportsEveryStep) {
  // The exemplars hold the input's stripes (shifted): the prior can represent the input. (The
  // default self-exemplars alone cannot — downscaled stripes have twice the frequency — and a
  // local prior then loses such pure stripes: ~0.25 mean error, measured.)
  const fs::path exemplars = dir_ / "ex";
  fs::create_directories(exemplars);
  write_image(exemplars / "a.png", stripes(48, 48, 1.0));
  const fs::path steps = dir_ / "steps";
  const CliRun r = run(q(in_) + " -o " + q(out_) + " --steps 8 --seed 3 --save-steps " + q(steps) +
                       " --exemplars " + q(exemplars));
  ASSERT_EQ(r.code, 0) << r.out;
  const Image out = read_image(out_);
  EXPECT_EQ(out.height(), 32);
  EXPECT_EQ(out.width(), 32);
  // Strength 0.5 of 8 steps runs steps 5…8: a progress line and an x̂0 image per step.
  for (int s = 5; s <= 8; ++s) {
    EXPECT_NE(r.out.find("step " + std::to_string(s) + "/8"), std::string::npos) << r.out;
  }
  int files = 0;
  for (const auto& e : fs::directory_iterator(steps)) files += e.path().extension() == ".png";
  EXPECT_EQ(files, 4);
  // Content kept: the output stays close to the (clean) input.
  const Image in = read_image(in_);
  double err = 0.0;
  for (std::size_t i = 0; i < in.data().size(); ++i) err += std::abs(in.data()[i] - out.data()[i]);
  EXPECT_LT(err / static_cast<double>(in.data().size()), 0.05);  // measured 0.014
}

TEST_F(EnhanceCli, SameSeedSameOutputAndMethodsRun) {
  const fs::path exemplars = dir_ / "ex";
  fs::create_directories(exemplars);
  write_image(exemplars / "a.png", stripes(24, 40, 1.0));
  const fs::path again = dir_ / "again.png";
  for (const char* method : {"hfs", "sdedit", "nc-sdedit"}) {
    const std::string common = " --steps 6 --strength 0.5 --method " + std::string(method) +
                               " --exemplars " + q(exemplars);
    ASSERT_EQ(run(q(in_) + " -o " + q(out_) + common).code, 0) << method;
    ASSERT_EQ(run(q(in_) + " -o " + q(again) + common).code, 0) << method;
    EXPECT_EQ(read_image(out_), read_image(again)) << method;
  }
}

TEST_F(EnhanceCli, MaskZeroKeepsTheInput) {
  write_image(dir_ / "mask.png", Image(32, 32, 1, 0.0f));
  const CliRun r = run(q(in_) + " -o " + q(out_) + " --steps 6 --mask " + q(dir_ / "mask.png"));
  ASSERT_EQ(r.code, 0) << r.out;
  const Image in = read_image(in_);
  const Image out = read_image(out_);
  double worst = 0.0;
  for (std::size_t i = 0; i < in.data().size(); ++i) {
    worst = std::max(worst, static_cast<double>(std::abs(in.data()[i] - out.data()[i])));
  }
  EXPECT_LE(worst, 1.5 / 255.0);
}

TEST_F(EnhanceCli, BadInputExitsWithOneAndWritesNothing) {
  const fs::path text = dir_ / "notes.png";
  std::ofstream(text) << "not an image";
  write_image(dir_ / "small_mask.png", Image(16, 16, 1, 1.0f));
  fs::create_directories(dir_ / "empty");
  const std::string o = " -o " + q(out_);
  const std::array<std::string, 9> cases = {
      q(text) + o,
      q(dir_ / "missing.png") + o,
      q(in_) + o + " --mask " + q(dir_ / "small_mask.png"),
      q(in_) + o + " --exemplars " + q(dir_ / "empty"),
      q(in_) + o + " --strength 0",
      q(in_) + o + " --strength 1.5",
      q(in_) + o + " --sigma 0",
      q(in_) + o + " --steps 0",
      q(in_) + o + " --method flux",
  };
  for (const std::string& args : cases) {
    const CliRun r = run(args);
    EXPECT_EQ(r.code, 1) << args << "\n" << r.out;
    EXPECT_NE(r.out.find("error"), std::string::npos) << args << "\n" << r.out;
    EXPECT_FALSE(fs::exists(out_)) << args;
  }
  EXPECT_EQ(run(q(in_) + " -o " + q(in_)).code, 1);  // never overwrites the input
}

}  // namespace
}  // namespace e3d
