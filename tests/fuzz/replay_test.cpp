// The regression corpus of the fuzz targets (tests/fuzz_corpus/<target>/: every crashing or
// otherwise interesting input the fuzzers found, and the seeds), replayed through the normal
// build on every test run: each input must be accepted or refused with an e3d::Error; a crash, an
// abort (a broken invariant, targets.hpp) or another exception fails the test, naming the file.
#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "fuzz/targets.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

using Run = void (*)(std::span<const std::uint8_t>);

std::vector<fs::path> corpus(const std::string& target) {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(fs::path(E3D_FUZZ_CORPUS_DIR) / target)) {
    if (e.is_regular_file()) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

void replay(const std::string& target, Run run) {
  spdlog::set_level(spdlog::level::off);
  const std::vector<fs::path> files = corpus(target);
  ASSERT_FALSE(files.empty()) << "no corpus for " << target;
  int accepted = 0, refused = 0;
  for (const fs::path& f : files) {
    std::ifstream in(f, std::ios::binary);
    const std::vector<std::uint8_t> bytes{std::istreambuf_iterator<char>(in),
                                          std::istreambuf_iterator<char>()};
    try {
      run(bytes);
      ++accepted;
    } catch (const Error&) {
      ++refused;
    } catch (const std::exception& e) {
      ADD_FAILURE() << f << ": " << e.what();
    } catch (...) {
      ADD_FAILURE() << f << ": an exception of unknown type";
    }
  }
  spdlog::set_level(spdlog::level::info);
  std::printf("%s: %zu inputs, %d accepted, %d refused with an e3d::Error\n", target.c_str(),
              files.size(), accepted, refused);
}

TEST(FuzzReplay, Gltf) { replay("gltf", fuzz::run_gltf); }
TEST(FuzzReplay, Obj) { replay("obj", fuzz::run_obj); }
TEST(FuzzReplay, Ply) { replay("ply", fuzz::run_ply); }
TEST(FuzzReplay, Image) { replay("image", fuzz::run_image); }
TEST(FuzzReplay, Oip) { replay("oip", fuzz::run_oip); }
TEST(FuzzReplay, Config) { replay("config", fuzz::run_config); }

}  // namespace
}  // namespace e3d
