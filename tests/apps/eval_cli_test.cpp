// `elevate3d eval` end to end on spot against its degraded copy at low resolution, and its
// refusals (issue 7).
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "core/primitives.hpp"
#include "io/mesh_io.hpp"
#include "run_cli.hpp"
#include "../temp_dir.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using testing_cli::run_cli;

using testing_cli::q;

const std::string kSpot = std::string(E3D_EXAMPLES_DIR) + "/spot/spot.obj";
const std::string kSmall = " --views 4 --resolution 128 --samples 20000";

fs::path fresh_dir(const std::string& name) {
  return testing_fixture::fresh_dir("e3d_eval_cli", name);
}

TEST(EvalCli, SpotAgainstItsDegradedCopyWritesTheReport) {
  const fs::path d = fresh_dir("ok");
  const auto deg = run_cli("degrade " + q(kSpot) + " -o " + q(d / "lq.glb"));
  ASSERT_EQ(deg.code, 0) << deg.out;
  // The HQ itself stands in for a perfect refinement: it must score perfectly, the LQ worse.
  const auto r = run_cli("eval --hq " + q(kSpot) + " --lq " + q(d / "lq.glb") + " --refined " +
                         q(kSpot) + " --refined-seconds 42 -o " + q(d / "report") + kSmall);
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f : {"metrics.json", "metrics.md", "contact_sheet.png", "rapsd.png"}) {
    EXPECT_TRUE(fs::exists(d / "report" / f)) << f;
  }
  // The table is printed.
  EXPECT_NE(r.out.find("| LQ |"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("| refined | 100.00 |"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("42.0 s"), std::string::npos) << r.out;

  std::ifstream in(d / "report" / "metrics.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["models"].size(), 2u);
  const nlohmann::json& lq = j["models"][0];
  const nlohmann::json& refined = j["models"][1];
  EXPECT_EQ(lq["name"], "LQ");
  EXPECT_EQ(j["views"].size(), 4u);
  EXPECT_EQ(j["protocol"]["resolution"], 128);
  EXPECT_EQ(j["protocol"]["surface_samples"], 20000);
  EXPECT_EQ(refined["psnr"], 100.0);
  EXPECT_EQ(refined["chamfer_l2"], 0.0);
  EXPECT_EQ(refined["fscore"], 1.0);
  EXPECT_LT(lq["psnr"].get<double>(), 40.0);
  EXPECT_GT(lq["psnr"].get<double>(), 15.0);
  EXPECT_LT(lq["ssim"].get<double>(), 1.0);
  EXPECT_GT(lq["rapsd_gap"].get<double>(), 0.1);
  EXPECT_GT(lq["chamfer_l2"].get<double>(), 1e-7);
  EXPECT_LT(lq["normal_consistency"].get<double>(), 1.0);
  // 20% of spot's faces stay within 1% of the diagonal almost everywhere: the F-score at that
  // threshold is near 1 (at 200k samples exactly 1), so only a loose bound is a fact here.
  EXPECT_GT(lq["fscore"].get<double>(), 0.95);
  EXPECT_LE(lq["fscore"].get<double>(), 1.0);
  EXPECT_GT(lq["normal_angle_deg"].get<double>(), 0.5);
  EXPECT_TRUE(lq["seconds"].is_null());
  EXPECT_EQ(refined["seconds"], 42.0);
  fs::remove_all(d);
}

TEST(EvalCli, RefusesBadInputWithExitOne) {
  const fs::path d = fresh_dir("bad");
  const std::string out = " -o " + q(d / "report") + kSmall;

  // A missing model file, named in the message.
  auto r = run_cli("eval --hq " + q(kSpot) + " --lq " + q(d / "missing.glb") + out);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("missing.glb' does not exist"), std::string::npos) << r.out;

  // A model that fails to load.
  {
    std::ofstream bad(d / "bad.glb", std::ios::binary);
    bad << "this is not a glTF file";
  }
  r = run_cli("eval --hq " + q(kSpot) + " --lq " + q(d / "bad.glb") + out);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("cannot load --lq"), std::string::npos) << r.out;

  // A model far from the HQ (not in its frame).
  Mesh far = make_cube(1.0f);
  for (Eigen::Vector3f& p : far.positions) p.x() += 50.0f;
  write_mesh(d / "far.obj", far);
  r = run_cli("eval --hq " + q(kSpot) + " --refined " + q(d / "far.obj") + out);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("does not overlap"), std::string::npos) << r.out;

  // Nothing to compare, an output that is a file, bad options.
  r = run_cli("eval --hq " + q(kSpot) + out);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("--lq and/or --refined"), std::string::npos) << r.out;
  r = run_cli("eval --hq " + q(kSpot) + " --lq " + q(kSpot) + " -o " + q(kSpot));
  EXPECT_EQ(r.code, 1) << r.out;
  r = run_cli("eval --hq " + q(kSpot) + " --lq " + q(kSpot) + " -o " + q(d / "r") + " --views 0");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("views"), std::string::npos) << r.out;
  r = run_cli("eval --lq " + q(kSpot) + out);  // --hq is required
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_FALSE(fs::exists(d / "report"));  // nothing written by any refusal
  fs::remove_all(d);
}

}  // namespace
}  // namespace e3d
