// Runs the elevate3d binary as a user would and checks exit codes, messages and outputs.

#include <gtest/gtest.h>

#include <unistd.h>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "core/image_io.hpp"
#include "io/mesh_io.hpp"
#include "run_cli.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

const fs::path kSpot = fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj";
const fs::path kBox = fs::path(E3D_TEST_DATA_DIR) / "BoxTextured" / "BoxTextured.glb";

using testing_cli::CliRun;

CliRun run(const std::string& args, bool stdout_only = false) {
  return testing_cli::run_cli(args, stdout_only);
}

using testing_cli::q;

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("e3d_cli_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  // No temporary files may be left next to outputs.
  void expect_no_temporaries() const {
    for (const auto& e : fs::recursive_directory_iterator(dir_)) {
      EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
    }
  }
  fs::path dir_;
};

TEST_F(Cli, VersionAndHelpSucceed) {
  const CliRun v = run("--version");
  EXPECT_EQ(v.code, 0);
  EXPECT_NE(v.out.find("elevate3d"), std::string::npos);
  for (const char* sub : {"info", "render", "degrade"}) {
    const CliRun h = run(std::string(sub) + " --help");
    EXPECT_EQ(h.code, 0) << sub;
    EXPECT_NE(h.out.find("--"), std::string::npos) << sub;
  }
}

// Every key that --print-config writes ("  name: value  # type: doc" under its "section:") is
// in refine --help with the same default, type and description.
TEST_F(Cli, RefineHelpDescribesEveryConfigKey) {
  const CliRun help = run("refine --help");
  ASSERT_EQ(help.code, 0);
  const CliRun yaml = run("refine --print-config");
  ASSERT_EQ(yaml.code, 0);
  std::istringstream lines(yaml.out);
  std::string line, section;
  int keys = 0;
  while (std::getline(lines, line)) {
    if (!line.empty() && line.back() == ':' && line[0] != ' ')
      section = line.substr(0, line.size() - 1);
    if (line.rfind("  ", 0) != 0) continue;
    const auto colon = line.find(": ");
    const auto hash = line.find("  # ");
    ASSERT_NE(colon, std::string::npos) << line;
    ASSERT_NE(hash, std::string::npos) << line;
    const std::string name = line.substr(2, colon - 2);
    std::string value = line.substr(colon + 2, hash - colon - 2);
    if (value.size() >= 2 && value.front() == '"') value = value.substr(1, value.size() - 2);
    const std::string rest = line.substr(hash + 4);  // "type: doc"
    const auto sep = rest.find(": ");
    const std::string expected = "  " + section + "." + name + " = " + value + "  (" +
                                 rest.substr(0, sep) + ") " + rest.substr(sep + 2);
    EXPECT_NE(help.out.find(expected), std::string::npos) << expected;
    ++keys;
  }
  EXPECT_GT(keys, 80);
}

TEST_F(Cli, UsageErrorsExitWithOne) {
  EXPECT_EQ(run("").code, 1);
  EXPECT_EQ(run("frobnicate").code, 1);
  EXPECT_EQ(run("render " + q(kSpot)).code, 1);  // -o missing
  EXPECT_EQ(run("render " + q(kSpot) + " -o " + q(dir_ / "r") + " --views '0,abc'").code, 1);
  EXPECT_EQ(run("render " + q(kSpot) + " -o " + q(dir_ / "r") + " -r 100000").code, 1);
  EXPECT_FALSE(fs::exists(dir_ / "r"));
}

TEST_F(Cli, InfoReportsCountsAsJson) {
  const CliRun r = run("info --json " + q(kSpot), true);
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["faces"].get<int>(), 5856);
  EXPECT_EQ(j["materials"].size(), 1u);
  EXPECT_EQ(j["materials"][0]["texture"]["width"].get<int>(), 1024);
  const CliRun box = run("info " + q(kBox));
  ASSERT_EQ(box.code, 0) << box.out;
  EXPECT_NE(box.out.find("UVs outside [0, 1]"), std::string::npos) << box.out;
}

TEST_F(Cli, MissingAndBrokenInputsExitWithOneAndNameTheFile) {
  const CliRun missing = run("info " + q(dir_ / "nope.glb"));
  EXPECT_EQ(missing.code, 1);
  EXPECT_NE(missing.out.find("nope.glb"), std::string::npos) << missing.out;
  const fs::path junk = dir_ / "junk.glb";
  { std::ofstream(junk) << "glTF but not really"; }
  const CliRun bad = run("render " + q(junk) + " -o " + q(dir_ / "r"));
  EXPECT_EQ(bad.code, 1) << bad.out;
  EXPECT_NE(bad.out.find("junk.glb"), std::string::npos) << bad.out;
  EXPECT_FALSE(fs::exists(dir_ / "r"));
  const CliRun ext = run("info " + q(dir_ / "model.xyz"));
  EXPECT_EQ(ext.code, 1);
}

TEST_F(Cli, RenderWritesEveryLayerAndAContactSheet) {
  const fs::path out = dir_ / "render";
  const CliRun r = run("-q render " + q(kSpot) + " -o " + q(out) + " --views '0,0;90,30' -r 64");
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* layer :
       {"color.png", "normal.png", "depth.png", "depth.exr", "foreground.png", "cosine.png"}) {
    EXPECT_TRUE(fs::exists(out / (std::string("view_01_") + layer))) << layer;
  }
  const Image sheet = read_image(out / "contact_sheet.png");
  EXPECT_GT(sheet.width(), 2 * 64);
  const Image color = read_image(out / "view_00_color.png");
  EXPECT_EQ(color.width(), 64);
  EXPECT_EQ(color.channels(), 4);
  std::ifstream cams(out / "cameras.json");
  const auto j = nlohmann::json::parse(cams);
  EXPECT_EQ(j["cameras"].size(), 2u);
  EXPECT_DOUBLE_EQ(j["cameras"][1]["yaw_deg"].get<double>(), 90.0);
  // Rendering again replaces the directory as a whole.
  ASSERT_EQ(run("-q render " + q(kSpot) + " -o " + q(out) + " --preset front -r 32").code, 0);
  EXPECT_FALSE(fs::exists(out / "view_01_color.png"));
  expect_no_temporaries();
}

TEST_F(Cli, DegradeKeepsAFifthOfTheFacesAndNeverOverwritesItsInput) {
  const fs::path copy = dir_ / "box.glb";
  fs::copy_file(kBox, copy);
  const auto size_before = fs::file_size(copy);
  const CliRun same = run("degrade " + q(copy) + " -o " + q(copy));
  EXPECT_EQ(same.code, 1);
  EXPECT_NE(same.out.find("input"), std::string::npos) << same.out;
  EXPECT_EQ(fs::file_size(copy), size_before);

  const fs::path out = dir_ / "spot_lq.glb";
  const CliRun r = run("degrade " + q(kSpot) + " -o " + q(out) + " --faces 0.2 --blur 8");
  ASSERT_EQ(r.code, 0) << r.out;
  const Mesh lq = read_mesh(out);
  EXPECT_NEAR(static_cast<double>(lq.faces.size()), 0.2 * 5856, 0.05 * 0.2 * 5856);
  EXPECT_NE(r.out.find("5856"), std::string::npos) << r.out;  // faces before are reported

  EXPECT_EQ(run("degrade " + q(kSpot) + " -o " + q(dir_ / "x.glb") + " --faces 0").code, 1);
  EXPECT_EQ(run("degrade " + q(kSpot) + " -o " + q(dir_ / "x.glb") + " --blur nan").code, 1);
  EXPECT_EQ(run("degrade " + q(kSpot) + " -o " + q(dir_ / "x.stl")).code, 1);
  EXPECT_FALSE(fs::exists(dir_ / "x.glb"));
  EXPECT_FALSE(fs::exists(dir_ / "x.stl"));
  expect_no_temporaries();
}

TEST_F(Cli, OutputIntoAMissingDirectoryFailsCleanly) {
  const CliRun r = run("degrade " + q(kBox) + " -o " + q(dir_ / "no" / "such" / "out.glb"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_FALSE(fs::exists(dir_ / "no"));
}

}  // namespace
}  // namespace e3d
