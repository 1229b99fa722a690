// `elevate3d refine --backend remote` and `elevate3d doctor` against the GPU worker's
// FLUX/Marigold-shaped contract stand-in (deploy/flux-worker/server.py --stand-in), end to end
// (issue 14): the full loop runs and every texture call carries the depth control of its view's
// render; a worker killed mid-run or answering wrongly stops the run with a message that says what
// failed and how to continue, and --resume then gives the uninterrupted run's bytes; doctor passes
// on the stand-in and names a flipped axis.

#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "../apps/run_cli.hpp"
#include "../temp_dir.hpp"
#include "core/image.hpp"
#include "core/image_io.hpp"
#include "io/mesh_io.hpp"
#include "models/remote/contract.hpp"
#include "worker_process.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using testing_cli::CliRun;
using testing_cli::q;
using testing_cli::read_text;
using testing_worker::WorkerProcess;

// Small and fast: 128 px views, four sampler steps, a small Poisson fusion and export.
const std::string kArgs =
    " --resolution 128 --set sampler.steps=4 --set fusion.points=20000"
    " --set fusion.octree_depth=6 --export-faces 1500 --set export.resolution=256 --quiet"
    " --backend remote";

fs::path spot() { return fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj"; }

// Disparity control computed here from the render's depth, independently of the library's
// render/depth_control.cpp: 1/z normalized over the finite depths, background 0.
Image control_rgb(const Image& depth) {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const float z : depth.data()) {
    if (std::isfinite(z) && z > 0) {
      lo = std::min(lo, 1.0 / z);
      hi = std::max(hi, 1.0 / z);
    }
  }
  Image out(depth.height(), depth.width(), 3, 0.0f);
  for (int y = 0; y < depth.height(); ++y) {
    for (int x = 0; x < depth.width(); ++x) {
      const float z = depth.at(y, x);
      if (!(std::isfinite(z) && z > 0)) continue;
      const float v = hi > lo ? static_cast<float>((1.0 / z - lo) / (hi - lo)) : 1.0f;
      for (int c = 0; c < 3; ++c) out.at(y, x, c) = v;
    }
  }
  return out;
}

Image side_by_side(const Image& a, const Image& b) {
  Image out(a.height(), a.width() + b.width(), a.channels());
  for (int y = 0; y < a.height(); ++y) {
    for (int x = 0; x < a.width() + b.width(); ++x) {
      for (int c = 0; c < a.channels(); ++c) {
        out.at(y, x, c) = x < a.width() ? a.at(y, x, c) : b.at(y, x - a.width(), c);
      }
    }
  }
  return out;
}

std::vector<float> read_f32(const fs::path& p) {
  const std::string bytes = read_text(p);
  std::vector<float> v(bytes.size() / 4);
  std::memcpy(v.data(), bytes.data(), v.size() * 4);
  return v;
}

// A child `elevate3d ARGS` with stdout+stderr into `log`; returns its pid.
pid_t spawn_cli(const std::string& args, const fs::path& log) {
  const std::string cmd = std::string("exec ") + E3D_CLI + " " + args + " >" + q(log) + " 2>&1";
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  return pid;
}

// Waits until the run directory's checkpoint lists `views` finished views (or the run ends).
bool wait_for_views(const fs::path& run, int views, pid_t pid) {
  const std::string want = "\"next_order\": " + std::to_string(views);
  for (int i = 0; i < 60000; ++i) {
    int status = 0;
    if (::waitpid(pid, &status, WNOHANG) == pid) return false;
    if (read_text(run / "checkpoint.json").find(want) != std::string::npos) return true;
    ::usleep(5000);
  }
  return false;
}

class RefineStandIn : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing_fixture::fresh_dir(
        "e3d_standin", ::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(RefineStandIn, FullLoopSendsEachViewsDepthControl) {
  const fs::path rec = dir_ / "record";
  const WorkerProcess worker({"--record", rec.string()});
  const fs::path out = dir_ / "out.glb";
  const fs::path run = dir_ / "run";
  const CliRun r =
      testing_cli::run_cli("refine " + q(spot()) + " -o " + q(out) + " --run-dir " + q(run) +
                           kArgs + " --max-views 3 --endpoint " + worker.endpoint());
  ASSERT_EQ(r.code, 0) << r.out;
  const Mesh m = read_mesh(out);
  EXPECT_GT(m.faces.size(), 100u);
  EXPECT_TRUE(m.has_uvs());

  // The calls the stand-in received, grouped by their control tensor.
  std::vector<std::pair<std::string, int>> groups;  // control hash, calls
  {
    std::istringstream log(read_text(rec / "velocity.jsonl"));
    std::string line;
    while (std::getline(log, line)) {
      const nlohmann::json j = nlohmann::json::parse(line);
      ASSERT_TRUE(j["control"].is_string()) << "a velocity call without depth control: " << line;
      EXPECT_TRUE(j["prompt_id"].get<bool>()) << "the prompt should travel by id: " << line;
      const std::string h = j["control"];
      if (groups.empty() || groups.back().first != h) groups.emplace_back(h, 0);
      ++groups.back().second;
    }
  }
  // The refined views, in order; the first one's depth is the reference half of the later grids.
  const nlohmann::json views = nlohmann::json::parse(read_text(run / "views.json"));
  std::vector<fs::path> refined;
  for (const auto& v : views) {
    if (v["type"] != "skip") refined.push_back(run / v["folder"].get<std::string>());
  }
  ASSERT_EQ(refined.size(), 3u);
  ASSERT_EQ(groups.size(), refined.size()) << "one control tensor per refined view";
  const Image reference = control_rgb(read_image(refined[0] / "depth_prior.exr"));
  for (std::size_t k = 0; k < refined.size(); ++k) {
    const Image own = control_rgb(read_image(refined[k] / "depth_prior.exr"));
    const Image image = k == 0 ? own : side_by_side(reference, own);
    const std::vector<float> want = pack_latent(testing_worker::expected_latent(image));
    const std::vector<float> got =
        read_f32(rec / ("control_" + groups[k].first.substr(0, 16) + ".f32"));
    ASSERT_EQ(got.size(), want.size()) << "view " << k;
    double worst = 0.0;
    for (std::size_t i = 0; i < got.size(); ++i) {
      worst = std::max(worst, static_cast<double>(std::abs(got[i] - want[i])));
    }
    EXPECT_LE(worst, 2e-6) << "view " << k << " (" << refined[k].filename() << ")";
    EXPECT_EQ(groups[k].second, 4) << "one call per sampler step";
  }
}

// Killed after the first finished view: exit 1 naming the endpoint, the model, the view and
// --resume; a restarted worker and --resume give the uninterrupted run's bytes.
TEST_F(RefineStandIn, KilledWorkerThenResumeIsByteIdentical) {
  const std::string args = kArgs + " --max-views 3 --set remote.retries=1";
  const fs::path out_a = dir_ / "a.glb";
  {
    const WorkerProcess worker;
    const CliRun r =
        testing_cli::run_cli("refine " + q(spot()) + " -o " + q(out_a) + " --run-dir " +
                             q(dir_ / "run_a") + args + " --endpoint " + worker.endpoint());
    ASSERT_EQ(r.code, 0) << r.out;
  }
  const fs::path out_b = dir_ / "b.glb";
  const fs::path run_b = dir_ / "run_b";
  const fs::path log = dir_ / "b.log";
  WorkerProcess doomed;
  const std::string endpoint = doomed.endpoint();
  const pid_t pid = spawn_cli("refine " + q(spot()) + " -o " + q(out_b) + " --run-dir " + q(run_b) +
                                  args + " --endpoint " + endpoint,
                              log);
  ASSERT_GT(pid, 0);
  ASSERT_TRUE(wait_for_views(run_b, 1, pid)) << read_text(log);
  doomed.kill_hard();
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 1) << read_text(log);
  const std::string text = read_text(log);
  EXPECT_NE(text.find(endpoint), std::string::npos) << text;
  EXPECT_NE(text.find("model '"), std::string::npos) << text;
  EXPECT_NE(text.find("view "), std::string::npos) << text;
  EXPECT_NE(text.find("--resume"), std::string::npos) << text;
  EXPECT_FALSE(fs::exists(out_b));

  const WorkerProcess restarted;
  const CliRun r =
      testing_cli::run_cli("refine " + q(spot()) + " -o " + q(out_b) + " --run-dir " + q(run_b) +
                           args + " --endpoint " + restarted.endpoint() + " --resume");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(read_text(out_a), read_text(out_b)) << "the resumed run differs";
  EXPECT_EQ(read_text(dir_ / "run_a" / "refined.glb"), read_text(run_b / "refined.glb"));
}

// Each fault, injected on the third velocity call: retried where a retry can help (a 503), else
// exit 1 with a message naming the endpoint, the model, the view and --resume.
TEST_F(RefineStandIn, FaultsStopTheRunWithAMessageToActOn) {
  const std::string args = kArgs +
                           " --texture-only --max-views 1 --set remote.retries=1"
                           " --set remote.timeout=2";
  {
    const WorkerProcess busy({"--fault", "flux_velocity:2:503:1"});
    const CliRun r = testing_cli::run_cli("refine " + q(spot()) + " -o " + q(dir_ / "ok.glb") +
                                          args + " --endpoint " + busy.endpoint());
    EXPECT_EQ(r.code, 0) << "a 503 is retried: " << r.out;
  }
  for (const char* mode : {"500", "hang", "shape", "dtype", "nan"}) {
    const WorkerProcess faulty({"--fault", std::string("flux_velocity:2:") + mode});
    const fs::path out = dir_ / (std::string(mode) + ".glb");
    const CliRun r = testing_cli::run_cli("refine " + q(spot()) + " -o " + q(out) + args +
                                          " --endpoint " + faulty.endpoint());
    EXPECT_EQ(r.code, 1) << mode << ": " << r.out;
    EXPECT_NE(r.out.find(faulty.endpoint()), std::string::npos) << mode << ": " << r.out;
    EXPECT_NE(r.out.find("flux_velocity"), std::string::npos) << mode << ": " << r.out;
    EXPECT_NE(r.out.find("view 1"), std::string::npos) << mode << ": " << r.out;
    EXPECT_NE(r.out.find("--resume"), std::string::npos) << mode << ": " << r.out;
    EXPECT_FALSE(fs::exists(out)) << mode;
  }
}

TEST_F(RefineStandIn, DoctorPassesAndNamesAFlippedAxis) {
  {
    const WorkerProcess luminance;
    const CliRun r = testing_cli::run_cli("doctor --endpoint " + luminance.endpoint());
    EXPECT_EQ(r.code, 0) << r.out;
    for (const char* model :
         {"flux_vae_encode", "flux_vae_decode", "flux_text_encode", "flux_velocity", "normals"}) {
      EXPECT_NE(r.out.find(std::string("model ") + model), std::string::npos) << r.out;
    }
    EXPECT_NE(r.out.find("depth control"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find(" ms"), std::string::npos) << r.out;
  }
  {
    const WorkerProcess sphere({"--stand-in-normals", "sphere"});
    const CliRun r = testing_cli::run_cli("doctor --endpoint " + sphere.endpoint());
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("(ok), y: r = "), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find("inconclusive"), std::string::npos) << r.out;
  }
  for (const char* axis : {"x", "y"}) {
    const WorkerProcess flipped({"--stand-in-normals", std::string("sphere-flip-") + axis});
    const CliRun r = testing_cli::run_cli("doctor --endpoint " + flipped.endpoint());
    EXPECT_EQ(r.code, 1) << r.out;
    EXPECT_NE(r.out.find(std::string(axis) + " axis looks flipped"), std::string::npos) << r.out;
  }
  // A server that is not there: every model check fails, exit 1.
  const CliRun down = testing_cli::run_cli(
      "doctor --endpoint http://127.0.0.1:9 --set "
      "remote.retries=0 --set remote.connect_timeout=1");
  EXPECT_EQ(down.code, 1) << down.out;
  EXPECT_NE(down.out.find("FAIL"), std::string::npos) << down.out;
}

}  // namespace
}  // namespace e3d
