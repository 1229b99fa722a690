// The one camera format (core/camera_json.hpp) end to end (issue 17): a refine run directory's
// cameras re-render its views with `render --cameras` and integrate with `integrate --camera`,
// whichever of cameras.json, views.json or the directory is given.

#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/camera.hpp"
#include "core/camera_json.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "run_cli.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using testing_cli::CliRun;
using testing_cli::q;

const std::string kSpot = std::string(E3D_EXAMPLES_DIR) + "/spot/spot.obj";

CliRun run(const std::string& args) { return testing_cli::run_cli(args); }

// One identity run of spot at 96 px, three views (identity: the mesh never changes, so every
// view's render.png is a render of the input at the view's camera).
class CamerasCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("e3d_cameras_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    refine_ = run("-q refine " + q(kSpot) + " -o " + q(dir_ / "out.glb") + " --run-dir " +
                  q(dir_ / "run") +
                  " --backend identity --resolution 96 --max-views 3 --set sampler.steps=2"
                  " --set views.candidates=8 --set views.scoring_resolution=48"
                  " --set export.resolution=128");
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  void SetUp() override { ASSERT_EQ(refine_.code, 0) << refine_.out; }

  static inline fs::path dir_;
  static inline CliRun refine_;
};

nlohmann::json read_json(const fs::path& p) { return nlohmann::json::parse(std::ifstream(p)); }

// The run directory's cameras.json, its views.json and the directory itself name the same
// cameras, which are the checkpoint's.
TEST_F(CamerasCli, TheRunWritesItsCamerasInTheOneFormat) {
  const fs::path run_dir = dir_ / "run";
  const std::vector<NamedCamera> from_file = read_cameras(run_dir / "cameras.json");
  const std::vector<NamedCamera> from_views = read_cameras(run_dir / "views.json");
  const std::vector<NamedCamera> from_dir = read_cameras(run_dir);
  ASSERT_GE(from_file.size(), 2u);
  ASSERT_EQ(from_views.size(), from_file.size());
  ASSERT_EQ(from_dir.size(), from_file.size());
  const nlohmann::json checkpoint = read_json(run_dir / "checkpoint.json");
  std::size_t refined = 0;
  for (const nlohmann::json& v : checkpoint["views"]) {
    if (v["type"] == "skip") continue;
    ASSERT_LT(refined, from_file.size());
    const NamedCamera& c = from_file[refined];
    EXPECT_EQ(c.view, v["folder"].get<std::string>());
    EXPECT_EQ(c.camera.yaw_deg, v["camera"]["yaw_deg"].get<double>());
    EXPECT_EQ(c.camera.pitch_deg, v["camera"]["pitch_deg"].get<double>());
    EXPECT_EQ(c.camera.half_extent, v["camera"]["half_extent"].get<double>());
    EXPECT_EQ(c.camera.width, 96);
    EXPECT_EQ(from_views[refined].camera.half_extent, c.camera.half_extent);
    EXPECT_EQ(from_views[refined].view, c.view);
    EXPECT_EQ(from_dir[refined].camera.yaw_deg, c.camera.yaw_deg);
    ++refined;
  }
  EXPECT_EQ(refined, from_file.size());
}

// `render --cameras RUN` re-renders exactly the run's views: the same cameras come back in its
// cameras.json, and its colour render of each view is the run's render.png (identity: the mesh
// the run rendered is the input).
TEST_F(CamerasCli, RenderWithTheRunsCamerasGivesBackTheRunsRenders) {
  const fs::path out = dir_ / "rerender";
  const CliRun r = run("-q render " + q(kSpot) + " -o " + q(out) + " --cameras " + q(dir_ / "run"));
  ASSERT_EQ(r.code, 0) << r.out;
  const std::vector<NamedCamera> run_cams = read_cameras(dir_ / "run");
  const std::vector<NamedCamera> rendered = read_cameras(out / "cameras.json");
  ASSERT_EQ(rendered.size(), run_cams.size());
  // Mean absolute difference over RGB in 8-bit levels.
  auto mean_levels = [](const Image& a, const Image& b) {
    double sum = 0.0;
    for (int y = 0; y < a.height(); ++y) {
      for (int x = 0; x < a.width(); ++x) {
        for (int k = 0; k < 3; ++k) sum += std::abs(a.at(y, x, k) - b.at(y, x, k));
      }
    }
    return 255.0 * sum / (3.0 * a.width() * a.height());
  };
  for (std::size_t i = 0; i < run_cams.size(); ++i) {
    EXPECT_EQ(rendered[i].view, run_cams[i].view);
    EXPECT_EQ(rendered[i].camera.yaw_deg, run_cams[i].camera.yaw_deg);
    EXPECT_EQ(rendered[i].camera.half_extent, run_cams[i].camera.half_extent);
    const Image mine = read_image(out / (run_cams[i].view + "_color.png"));
    const Image theirs = read_image(dir_ / "run" / run_cams[i].view / "render.png");
    ASSERT_EQ(mine.width(), theirs.width());
    ASSERT_EQ(mine.height(), theirs.height());
    // The run renders its UV mesh with the projection of the views (the main schedule's coarse
    // renders at weight 1e-8 from the start) over the texture, `render` the texture alone: a
    // level or two apart (measured 1.3–2.0). The same render against the next view's
    // render.png, the wrong camera, differs by tens of levels.
    const std::size_t other = (i + 1) % run_cams.size();
    const double own = mean_levels(mine, theirs);
    const double wrong =
        mean_levels(mine, read_image(dir_ / "run" / run_cams[other].view / "render.png"));
    std::printf("%s: mean |render --cameras - run render.png| %.3f levels (another view's: %.3f)\n",
                run_cams[i].view.c_str(), own, wrong);
    EXPECT_LT(own, 4.0) << run_cams[i].view;
    EXPECT_LT(own, 0.25 * wrong) << run_cams[i].view;
  }
  // A framing option beside --cameras is refused.
  const CliRun both = run("-q render " + q(kSpot) + " -o " + q(dir_ / "both") + " --cameras " +
                          q(dir_ / "run") + " -r 64");
  EXPECT_EQ(both.code, 1) << both.out;
  EXPECT_NE(both.out.find("--cameras"), std::string::npos) << both.out;
  EXPECT_FALSE(fs::exists(dir_ / "both"));
}

// `integrate --camera` takes the run's views.json, its cameras.json or the directory and gives the
// same depth; that depth is the rendered one up to a constant (world units of the run's frame).
TEST_F(CamerasCli, IntegrateTakesTheRunsCameras) {
  const fs::path out = dir_ / "rerender2";
  ASSERT_EQ(run("-q render " + q(kSpot) + " -o " + q(out) + " --cameras " +
                q(dir_ / "run" / "views.json"))
                .code,
            0);
  const std::string view = read_cameras(dir_ / "run")[0].view;
  const std::string normals = q(out / (view + "_normal.png")) + " --mask " +
                              q(out / (view + "_foreground.png")) + " --view 0 --quiet";
  std::vector<Image> depths;
  for (const fs::path& cams :
       {dir_ / "run" / "views.json", dir_ / "run" / "cameras.json", dir_ / "run"}) {
    const fs::path d = dir_ / ("d" + std::to_string(depths.size()) + ".exr");
    const CliRun r = run("integrate " + normals + " --camera " + q(cams) + " -o " + q(d));
    ASSERT_EQ(r.code, 0) << cams << "\n" << r.out;
    depths.push_back(read_image(d));
  }
  EXPECT_TRUE(depths[0] == depths[1]);
  EXPECT_TRUE(depths[0] == depths[2]);
  // render --cameras wrote the same cameras into its own cameras.json: the same depth again.
  const fs::path again = dir_ / "again.exr";
  ASSERT_EQ(
      run("integrate " + normals + " --camera " + q(out / "cameras.json") + " -o " + q(again)).code,
      0);
  EXPECT_TRUE(read_image(again) == depths[0]);
  // The camera's units cross-checked: --pixel-size S with S the camera's pixel size gives the same
  // depth up to a constant, and twice S a depth whose relief is twice as deep.
  const Camera cam = read_cameras(dir_ / "run")[0].camera;
  auto relief = [&](double s, const fs::path& file) {
    const std::string args = q(out / (view + "_normal.png")) + " --mask " +
                             q(out / (view + "_foreground.png")) + " --quiet --pixel-size " +
                             std::to_string(s) + " -o " + q(file);
    EXPECT_EQ(run("integrate " + args).code, 0) << args;
    return read_image(file);
  };
  const Image same = relief(pixel_size(cam), dir_ / "same.exr");
  const Image twice = relief(2.0 * pixel_size(cam), dir_ / "twice.exr");
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  double lo2 = lo, hi2 = hi, worst = 0.0, offset = std::numeric_limits<double>::quiet_NaN();
  for (int y = 0; y < same.height(); ++y) {
    for (int x = 0; x < same.width(); ++x) {
      const double a = depths[0].at(y, x), b = same.at(y, x), c = twice.at(y, x);
      if (!std::isfinite(a) || !std::isfinite(b)) continue;
      if (std::isnan(offset)) offset = a - b;
      worst = std::max(worst, std::abs(a - b - offset));
      lo = std::min(lo, b);
      hi = std::max(hi, b);
      lo2 = std::min(lo2, c);
      hi2 = std::max(hi2, c);
    }
  }
  std::printf(
      "camera vs --pixel-size: worst difference %.3g of the range %.4f; relief at twice "
      "the pixel size %.4f\n",
      worst / (hi - lo), hi - lo, hi2 - lo2);
  EXPECT_LT(worst, 1e-3 * (hi - lo));
  EXPECT_NEAR((hi2 - lo2) / (hi - lo), 2.0, 0.1);
}

// A file that is not a camera file is refused with its name.
TEST_F(CamerasCli, NotACameraFileIsRefused) {
  const fs::path bad = dir_ / "bad.json";
  std::ofstream(bad) << R"({"cameras": [{"yaw": 0, "pitch": 0}]})";
  const CliRun r =
      run("-q render " + q(kSpot) + " -o " + q(dir_ / "bad_out") + " --cameras " + q(bad));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("bad.json"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("yaw_deg"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir_ / "bad_out"));
  EXPECT_THROW((void)read_cameras(dir_ / "missing.json"), IoError);
}

}  // namespace
}  // namespace e3d
