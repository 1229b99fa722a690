// `elevate3d benchmark` end to end (issue 7): a tiny run with a broken asset among good ones
// (listed as failed, exit 1, tables written), its rerun (every asset skipped by its completion
// record, issue 19), and the refusals.
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "run_cli.hpp"

namespace {

namespace fs = std::filesystem;
using e3d::testing_cli::quoted;
using e3d::testing_cli::run_cli;

const fs::path kBox = fs::path(E3D_TEST_DATA_DIR) / "BoxTextured" / "BoxTextured.glb";
const fs::path kFuze = fs::path(E3D_TEST_DATA_DIR) / "fuze";

// 64 px, one view, 2 evaluation views at 64²: seconds per refine.
const std::string kTiny =
    " --resolution 64 --max-views 1 --set views.candidates=20 --set views.scoring_resolution=64"
    " --set sampler.steps=4 --set fusion.points=20000 --set fusion.octree_depth=5"
    " --set export.faces=1000 --set export.resolution=128 --views 2 --eval-resolution 64"
    " --samples 2000";

class BenchmarkCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("e3d_benchmark_cli_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "assets");
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {(std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>()};
}

TEST_F(BenchmarkCli, BrokenAssetFailsAloneAndARerunSkipsTheRest) {
  fs::copy_file(kBox, dir_ / "assets" / "BoxTextured.glb");
  {
    // A truncated GLB: its header promises more bytes than the file holds.
    const std::string bytes = read_text(kBox);
    std::ofstream(dir_ / "assets" / "truncated.glb", std::ios::binary)
        << bytes.substr(0, bytes.size() / 3);
  }
  const fs::path out = dir_ / "out";
  const std::string cmd = "benchmark " + quoted(dir_ / "assets") + " -o " + quoted(out) +
                          " --variants texture-only" + kTiny;
  auto r = run_cli(cmd);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("truncated"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("1 failure(s)"), std::string::npos) << r.out;
  // The good asset completed and the tables were written and printed.
  EXPECT_NE(r.out.find("| BoxTextured | texture-only |"), std::string::npos) << r.out;
  ASSERT_TRUE(fs::exists(out / "benchmark.md"));
  const nlohmann::json j = nlohmann::json::parse(read_text(out / "benchmark.json"));
  ASSERT_EQ(j["failures"].size(), 1u);
  EXPECT_EQ(j["failures"][0]["asset"], "truncated");
  EXPECT_EQ(j["failures"][0]["stage"], "load");
  EXPECT_EQ(j["work"]["refined"].get<int>(), 1);
  EXPECT_EQ(j["work"]["evaluated"].get<int>(), 2);  // LQ and texture-only
  const fs::path refined = out / "assets" / "BoxTextured" / "texture-only" / "run" / "refined.glb";
  ASSERT_TRUE(fs::exists(refined));
  const auto mtime = fs::last_write_time(refined);

  // Each asset ran in a child process whose log is kept beside its outputs; the failure names
  // the file.
  EXPECT_NE(read_text(out / "assets" / "BoxTextured" / "log.txt").find("refining"),
            std::string::npos);
  EXPECT_NE(read_text(out / "assets" / "truncated" / "record.json").find("truncated.glb"),
            std::string::npos);

  // Rerun without the broken asset: everything is skipped, exit 0.
  fs::remove(dir_ / "assets" / "truncated.glb");
  r = run_cli(cmd);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("BoxTextured: done, skipped"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("running"), std::string::npos) << r.out;  // no child process started
  EXPECT_EQ(fs::last_write_time(refined), mtime);
  const nlohmann::json j2 = nlohmann::json::parse(read_text(out / "benchmark.json"));
  EXPECT_EQ(j2["work"]["evaluate_skipped"].get<int>(), 2);
  EXPECT_EQ(j2["work"]["objects_skipped"].get<int>(), 1);
  EXPECT_TRUE(fs::exists(out / "benchmark.csv"));
  EXPECT_TRUE(j2["failures"].empty());
  EXPECT_EQ(j2["rows"], j["rows"]);  // same numbers, read back
}

TEST_F(BenchmarkCli, BadInputGetsClearMessages) {
  const fs::path out = dir_ / "out";
  // Missing folder.
  auto r = run_cli("benchmark " + quoted(dir_ / "nope") + " -o " + quoted(out));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("does not exist"), std::string::npos) << r.out;
  // Empty folder (no model files).
  std::ofstream(dir_ / "assets" / "notes.txt") << "not a model";
  r = run_cli("benchmark " + quoted(dir_ / "assets") + " -o " + quoted(out));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("no model file"), std::string::npos) << r.out;
  // Unknown variant: the valid ones are listed; nothing is written.
  fs::copy(kFuze, dir_ / "assets" / "fuze");
  r = run_cli("benchmark " + quoted(dir_ / "assets") + " -o " + quoted(out) +
              " --variants full,fast");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("unknown variant 'fast'"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("nc-sdedit"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(out));
  // Bad settings: checked before any work.
  r = run_cli("benchmark " + quoted(dir_ / "assets") + " -o " + quoted(out) + " --views 0");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("--views"), std::string::npos) << r.out;
  r = run_cli("benchmark " + quoted(dir_ / "assets") + " -o " + quoted(out) + " --set views.tau=7");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("views.tau"), std::string::npos) << r.out;
  r = run_cli("benchmark " + quoted(dir_ / "assets") + " -o " + quoted(out) +
              " --set run.texture_only=true --variants geometry-only");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("geometry-only"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
