// `elevate3d refine` end to end at 128 px and one view, and its refusals.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "io/mesh_io.hpp"
#include "run_cli.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using testing_cli::run_cli;

std::string q(const fs::path& p) { return testing_cli::quoted(p); }

const std::string kSpot = std::string(E3D_EXAMPLES_DIR) + "/spot/spot.obj";
const std::string kSmall =
    " --resolution 128 --max-views 1 --set fusion.points=40000 --set fusion.octree_depth=6"
    " --export-faces 2000 --set export.resolution=256 --set sampler.steps=6";

fs::path fresh_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("e3d_refine_cli_" + name + "_" +
                                                  std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

TEST(RefineCli, OneViewRunWritesModelAndRunDirectory) {
  const fs::path d = fresh_dir("ok");
  const auto r = run_cli("refine " + q(kSpot) + " -o " + q(d / "out.glb") + kSmall);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(d / "out.glb"));
  EXPECT_TRUE(fs::exists(d / "out_run" / "views.json"));
  EXPECT_TRUE(fs::exists(d / "out_run" / "config.yaml"));
  EXPECT_TRUE(fs::exists(d / "out_run" / "summary.png"));
  const Mesh m = read_mesh(d / "out.glb");
  EXPECT_GT(m.faces.size(), 100u);
  EXPECT_LE(m.faces.size(), 2000u);
  EXPECT_NE(r.out.find("significant"), std::string::npos) << r.out;
  fs::remove_all(d);
}

TEST(RefineCli, RefusesBadInputWithExitOne) {
  const fs::path d = fresh_dir("bad");
  const std::string out = " -o " + q(d / "o.glb");
  auto r = run_cli("refine " + q(kSpot) + out + " --set views.tau=7");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("views.tau"), std::string::npos) << r.out;
  r = run_cli("refine " + q(kSpot) + out + " --set views.tua=0.4");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("did you mean 'views.tau'"), std::string::npos) << r.out;
  r = run_cli("refine " + q(kSpot) + " -o " + q(d / "o.png"));
  EXPECT_EQ(r.code, 1);
  r = run_cli("refine " + q((d / "missing.obj").string()) + out);
  EXPECT_EQ(r.code, 1);
  r = run_cli("refine " + q(kSpot) + " -o " + q(kSpot));
  EXPECT_EQ(r.code, 1);
  fs::create_directories(d / "busy");
  std::ofstream(d / "busy" / "x") << "x";
  r = run_cli("refine " + q(kSpot) + out + " --run-dir " + q(d / "busy") + kSmall);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("not empty"), std::string::npos) << r.out;
  r = run_cli("refine " + q(kSpot) + out + " --texture-only --geometry-only");
  EXPECT_EQ(r.code, 1);
  EXPECT_FALSE(fs::exists(d / "o.glb"));
  fs::remove_all(d);
}

TEST(RefineCli, PrintConfigShowsOverrides) {
  const auto r = run_cli("refine --print-config --seed 7 --set views.tau=0.25", true);
  ASSERT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("seed: 7"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("tau: 0.25"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace e3d
