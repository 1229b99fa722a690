// `elevate3d serve` and `elevate3d enhance --backend remote` end to end over loopback (issue 8):
// the served built-in models give the in-process result, bad use is refused, SIGTERM stops the
// server cleanly.

#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/image.hpp"
#include "core/image_io.hpp"
#include "core/mesh.hpp"
#include "io/mesh_io.hpp"
#include "run_cli.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

using testing_cli::CliRun;
using testing_cli::quoted;

Image texture(int h, int w, double phase) {
  Image im(h, w, 3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        const double v =
            0.5 + 0.3 * std::sin(0.5 * x + 0.35 * y + c + phase) + 0.1 * std::cos(0.05 * x * y + c);
        im.at(y, x, c) = static_cast<float>(std::clamp(v, 0.0, 1.0));
      }
    }
  }
  return im;
}

// A running `elevate3d serve --port 0 ARGS`; its stdout+stderr are read through a pipe.
class ServeProcess {
 public:
  explicit ServeProcess(const std::string& args) {
    int fds[2];
    if (::pipe(fds) != 0) return;
    pid_ = ::fork();
    if (pid_ == 0) {
      ::dup2(fds[1], 1);
      ::dup2(fds[1], 2);
      ::close(fds[0]);
      ::close(fds[1]);
      const std::string cmd = std::string("exec ") + E3D_CLI + " serve --port 0 " + args;
      ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
    ::close(fds[1]);
    out_ = ::fdopen(fds[0], "r");
    // The first line names the port (or the process fails and the pipe closes).
    char line[512];
    while (std::fgets(line, sizeof line, out_) != nullptr) {
      log_ += line;
      const std::string l(line);
      const std::string key = "listening on http://127.0.0.1:";
      if (l.rfind(key, 0) == 0) {
        port_ = std::stoi(l.substr(key.size()));
        break;
      }
    }
  }
  ~ServeProcess() {
    if (pid_ > 0 && !waited_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
    if (out_ != nullptr) std::fclose(out_);
  }
  [[nodiscard]] int port() const { return port_; }
  [[nodiscard]] std::string endpoint() const { return "http://127.0.0.1:" + std::to_string(port_); }
  // Sends `sig`, waits, returns the exit code (−1 when killed by a signal) and reads the rest.
  int stop(int sig) {
    ::kill(pid_, sig);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    waited_ = true;
    char buf[4096];
    std::size_t n = 0;
    while ((n = std::fread(buf, 1, sizeof buf, out_)) > 0) log_.append(buf, n);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  [[nodiscard]] const std::string& log() const { return log_; }

 private:
  pid_t pid_ = -1;
  FILE* out_ = nullptr;
  int port_ = 0;
  bool waited_ = false;
  std::string log_;
};

class ServeCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("e3d_serve_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    in_ = dir_ / "in.png";
    write_image(in_, texture(32, 32, 0.0));
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
  fs::path in_;
};

float max_abs_diff(const Image& a, const Image& b) {
  EXPECT_EQ(a.data().size(), b.data().size());
  float m = 0.0f;
  for (std::size_t i = 0; i < std::min(a.data().size(), b.data().size()); ++i) {
    m = std::max(m, std::abs(a.data()[i] - b.data()[i]));
  }
  return m;
}

TEST_F(ServeCli, EnhanceRemoteEqualsInProcessAndSigtermStops) {
  ServeProcess server("");
  ASSERT_GT(server.port(), 0) << server.log();
  const fs::path ex = dir_ / "ex";
  fs::create_directories(ex);
  write_image(ex / "a.png", texture(40, 40, 1.0));
  write_image(ex / "b.png", texture(40, 40, 2.5));
  const std::string common = quoted(in_) + " --steps 8 --seed 7 --exemplars " + quoted(ex);
  const fs::path local = dir_ / "local.exr";
  const fs::path remote = dir_ / "remote.exr";
  const CliRun a = testing_cli::run_cli("enhance " + common + " -o " + quoted(local));
  ASSERT_EQ(a.code, 0) << a.out;
  const CliRun b = testing_cli::run_cli("enhance " + common + " -o " + quoted(remote) +
                                        " --backend remote --endpoint " + server.endpoint());
  ASSERT_EQ(b.code, 0) << b.out;
  EXPECT_NE(b.out.find("remote backend at " + server.endpoint()), std::string::npos) << b.out;
  const Image la = read_image(local);
  const Image rb = read_image(remote);
  const float d = max_abs_diff(la, rb);
  std::printf("enhance 32x32, 8 steps: max |remote - in-process| = %g\n", d);
  EXPECT_LE(d, 1e-5f);
  // Not vacuous: the run changed the input.
  EXPECT_GT(max_abs_diff(la, read_image(in_)), 1e-2f);

  // A wrong downsample is named before any work.
  const CliRun c =
      testing_cli::run_cli("enhance " + quoted(in_) + " -o " + quoted(dir_ / "c.png") +
                           " --downsample 2 " + "--backend remote --endpoint " + server.endpoint());
  EXPECT_EQ(c.code, 1) << c.out;
  EXPECT_NE(c.out.find("works at downsample 1"), std::string::npos) << c.out;
  EXPECT_FALSE(fs::exists(dir_ / "c.png"));

  EXPECT_EQ(server.stop(SIGTERM), 0) << server.log();
  EXPECT_NE(server.log().find("stopped"), std::string::npos) << server.log();
}

TEST_F(ServeCli, SigintStopsToo) {
  ServeProcess server("--threads 2");
  ASSERT_GT(server.port(), 0) << server.log();
  EXPECT_EQ(server.stop(SIGINT), 0) << server.log();
}

TEST_F(ServeCli, RemoteWithoutAServerFailsClearly) {
  // A port nothing listens on: take one from a server, then stop it.
  int port = 0;
  {
    ServeProcess s("");
    port = s.port();
    ASSERT_EQ(s.stop(SIGTERM), 0);
  }
  const std::string url = "http://127.0.0.1:" + std::to_string(port);
  const CliRun r = testing_cli::run_cli("enhance " + quoted(in_) + " -o " + quoted(dir_ / "o.png") +
                                        " --backend remote --retries 0 --endpoint " + url);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("endpoint " + url), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("flux_vae_encode"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir_ / "o.png"));
  const CliRun none = testing_cli::run_cli("enhance " + quoted(in_) + " -o " +
                                           quoted(dir_ / "o.png") + " --backend remote");
  EXPECT_EQ(none.code, 1);
  EXPECT_NE(none.out.find("needs an endpoint"), std::string::npos) << none.out;
}

// Two refined views of spot at 96 px: the second has a reference half, a mask and a fusion.
const std::string kRefineSmall =
    " --resolution 96 --max-views 2 --set fusion.points=20000 --set fusion.octree_depth=6"
    " --export-faces 1500 --set export.resolution=256 --set sampler.steps=4 --quiet";

float max_texel_diff(const Mesh& a, const Mesh& b) {
  EXPECT_EQ(a.materials.size(), b.materials.size());
  float m = 0.0f;
  for (std::size_t i = 0; i < std::min(a.materials.size(), b.materials.size()); ++i) {
    const auto& ta = a.materials[i].base_color_texture;
    const auto& tb = b.materials[i].base_color_texture;
    EXPECT_EQ(ta == nullptr, tb == nullptr);
    if (ta && tb) m = std::max(m, max_abs_diff(*ta, *tb));
  }
  return m;
}

float max_position_diff(const Mesh& a, const Mesh& b) {
  EXPECT_EQ(a.positions.size(), b.positions.size());
  float m = 0.0f;
  for (std::size_t i = 0; i < std::min(a.positions.size(), b.positions.size()); ++i) {
    m = std::max(m, (a.positions[i] - b.positions[i]).cwiseAbs().maxCoeff());
  }
  return m;
}

// The goal test: `refine --backend remote` against `serve` gives the in-process model
// (its sampler and normals called over loopback), view by view and at the end.
TEST_F(ServeCli, RefineRemoteEqualsInProcess) {
  ServeProcess server("");
  ASSERT_GT(server.port(), 0) << server.log();
  const fs::path spot = fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj";
  const CliRun a = testing_cli::run_cli("refine " + quoted(spot) + " -o " +
                                        quoted(dir_ / "local.glb") + kRefineSmall);
  ASSERT_EQ(a.code, 0) << a.out;
  const CliRun b =
      testing_cli::run_cli("refine " + quoted(spot) + " -o " + quoted(dir_ / "remote.glb") +
                           kRefineSmall + " --backend remote --endpoint " + server.endpoint());
  ASSERT_EQ(b.code, 0) << b.out;
  // The same run directory layout, file for file.
  const auto listing = [](const fs::path& root) {
    std::vector<std::string> names;
    for (const auto& e : fs::recursive_directory_iterator(root)) {
      names.push_back(fs::relative(e.path(), root).string());
    }
    std::sort(names.begin(), names.end());
    return names;
  };
  EXPECT_EQ(listing(dir_ / "local_run"), listing(dir_ / "remote_run"));
  int views = 0;
  for (const auto& entry : fs::directory_iterator(dir_ / "local_run")) {
    if (!fs::exists(entry.path() / "refined.png")) continue;
    const fs::path other = dir_ / "remote_run" / entry.path().filename() / "refined.png";
    ASSERT_TRUE(fs::exists(other)) << other;
    EXPECT_LE(max_abs_diff(read_image(entry.path() / "refined.png"), read_image(other)), 1e-5f)
        << entry.path().filename();
    ++views;
  }
  EXPECT_EQ(views, 2);
  const Mesh la = read_mesh(dir_ / "local.glb");
  const Mesh rb = read_mesh(dir_ / "remote.glb");
  const float dp = max_position_diff(la, rb);
  const float dt = max_texel_diff(la, rb);
  std::printf("refine 96 px, 2 views: max |remote - in-process| positions %g, texels %g\n", dp, dt);
  EXPECT_LE(dp, 1e-5f);
  EXPECT_LE(dt, 1e-5f);
  EXPECT_EQ(server.stop(SIGTERM), 0) << server.log();
}

// A server that goes away during a run: a clear error naming it, the finished views stay, and
// `--resume` against a server at another port (the endpoint is not part of the run's identity)
// finishes the run.
TEST_F(ServeCli, RefineKeepsFinishedViewsWhenTheServerGoesAwayAndResumes) {
  const fs::path spot = fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj";
  const fs::path out = dir_ / "out.glb";
  const fs::path log = dir_ / "refine.log";
  const std::string args =
      " --resolution 96 --max-views 3 --set fusion.points=20000"
      " --set fusion.octree_depth=6 --export-faces 1500"
      " --set export.resolution=256 --set sampler.steps=4 --quiet"
      " --backend remote --set remote.retries=0";
  ServeProcess first("");
  ASSERT_GT(first.port(), 0) << first.log();
  const std::string cmd = std::string("exec ") + E3D_CLI + " refine " + quoted(spot) + " -o " +
                          quoted(out) + args + " --endpoint " + first.endpoint() + " >" +
                          quoted(log) + " 2>&1";
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ASSERT_GT(pid, 0);
  // Stop the server once the checkpoint lists the first finished view.
  const fs::path cp = dir_ / "out_run" / "checkpoint.json";
  bool one = false;
  int status = 0;
  for (int i = 0; i < 30000 && !one; ++i) {
    if (::waitpid(pid, &status, WNOHANG) == pid) break;  // ended on its own: fails below
    if (fs::exists(cp)) {
      std::FILE* f = std::fopen(cp.c_str(), "rb");
      std::string text;
      char buf[4096];
      std::size_t n = 0;
      while (f != nullptr && (n = std::fread(buf, 1, sizeof buf, f)) > 0) text.append(buf, n);
      if (f != nullptr) std::fclose(f);
      one = text.find("\"next_order\": 1") != std::string::npos;
    }
    if (!one) ::usleep(10000);
  }
  ASSERT_TRUE(one) << "the run never checkpointed its first view";
  first.stop(SIGKILL);
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 1);
  std::string text;
  {
    std::FILE* f = std::fopen(log.c_str(), "rb");
    char buf[4096];
    std::size_t n = 0;
    while (f != nullptr && (n = std::fread(buf, 1, sizeof buf, f)) > 0) text.append(buf, n);
    if (f != nullptr) std::fclose(f);
  }
  EXPECT_NE(text.find(first.endpoint()), std::string::npos) << text;
  EXPECT_FALSE(fs::exists(out));
  int folders = 0;
  for (const auto& e : fs::directory_iterator(dir_ / "out_run")) {
    if (fs::exists(e.path() / "refined.png")) ++folders;
  }
  EXPECT_GE(folders, 1);

  ServeProcess second("");
  ASSERT_GT(second.port(), 0) << second.log();
  const CliRun r = testing_cli::run_cli("refine " + quoted(spot) + " -o " + quoted(out) + args +
                                        " --endpoint " + second.endpoint() + " --resume");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(out));
  EXPECT_EQ(second.stop(SIGTERM), 0) << second.log();
}

// `doctor` against the served built-in models: every model meets the contract, every call
// answers, and the built-in relief normals carry no sphere shape (inconclusive, not a failure).
TEST_F(ServeCli, DoctorPassesAgainstServe) {
  ServeProcess server("");
  ASSERT_GT(server.port(), 0) << server.log();
  const CliRun r = testing_cli::run_cli("doctor --endpoint " + server.endpoint());
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("model flux_velocity"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("call normals"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("inconclusive"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("pass:"), std::string::npos) << r.out;
  EXPECT_EQ(server.stop(SIGTERM), 0) << server.log();
}

TEST_F(ServeCli, RefusesBadOptions) {
  const CliRun a = testing_cli::run_cli("serve --backend flux --port 0");
  EXPECT_EQ(a.code, 1);
  EXPECT_NE(a.out.find("only 'builtin'"), std::string::npos) << a.out;
  const CliRun b = testing_cli::run_cli("serve --port 0 --downsample 0");
  EXPECT_EQ(b.code, 1);
  EXPECT_NE(b.out.find("--downsample must be"), std::string::npos) << b.out;
}

}  // namespace
}  // namespace e3d
