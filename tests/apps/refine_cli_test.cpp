// `elevate3d refine` end to end at 128 px and one view, its refusals, and its run directory: a
// real SIGKILL after view 2 then --resume gives the uninterrupted run's model byte for byte, a
// file size limit (disk full) fails with the path and the reason and keeps the views, an
// unwritable output fails before the run.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <thread>

#include "../temp_dir.hpp"
#include "io/mesh_io.hpp"
#include "run_cli.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using testing_cli::run_cli;

using testing_cli::q;

const std::string kSpot = std::string(E3D_EXAMPLES_DIR) + "/spot/spot.obj";
const std::string kSmall =
    " --resolution 128 --max-views 1 --set fusion.points=40000 --set fusion.octree_depth=6"
    " --export-faces 2000 --set export.resolution=256 --set sampler.steps=6";

fs::path fresh_dir(const std::string& name) {
  return testing_fixture::fresh_dir("e3d_refine_cli", name);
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

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// Four views, as in the resume test.
const std::string kFour =
    " --resolution 128 --max-views 4 --set fusion.points=20000 --set fusion.octree_depth=6"
    " --export-faces 1500 --set export.resolution=256 --set sampler.steps=4"
    " --set views.candidates=20 --set views.scoring_resolution=64";

// Starts `elevate3d ARGS` in the background (output discarded); returns its pid.
pid_t start_cli(const std::string& args) {
  const std::string cmd = "exec " + std::string(E3D_CLI) + " " + args + " >/dev/null 2>&1";
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  return pid;
}

TEST(RefineCli, KilledAfterTwoViewsResumesToTheSameModel) {
  const fs::path d = fresh_dir("kill");
  auto r = run_cli("refine " + q(kSpot) + " -o " + q(d / "full.glb") + kFour + " --quiet");
  ASSERT_EQ(r.code, 0) << r.out;

  // SIGKILL once the checkpoint (written atomically) lists two finished views.
  const pid_t pid = start_cli("refine " + q(kSpot) + " -o " + q(d / "killed.glb") + kFour);
  ASSERT_GT(pid, 0);
  const fs::path cp = d / "killed_run" / "checkpoint.json";
  bool two = false;
  int status = 0;
  for (int i = 0; i < 30000 && !two; ++i) {
    if (::waitpid(pid, &status, WNOHANG) == pid) break;  // ended on its own: fails below
    two = file_bytes(cp).find("\"next_order\": 2") != std::string::npos;
    if (!two) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(two) << "the run never checkpointed its 2nd view";
  ::kill(pid, SIGKILL);
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
  EXPECT_FALSE(fs::exists(d / "killed.glb"));

  // No config options: the run's own config.yaml is reused.
  r = run_cli("refine " + q(kSpot) + " -o " + q(d / "killed.glb") + " --resume");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("resuming after view 2"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("view 1 "), std::string::npos) << "view 1 was redone:\n" << r.out;
  const std::string full = file_bytes(d / "full.glb");
  EXPECT_GT(full.size(), 1000u);
  EXPECT_TRUE(full == file_bytes(d / "killed.glb")) << "the resumed model differs";

  // Another input, or other config options, are refused with what differs.
  const std::string fuze = std::string(E3D_TEST_DATA_DIR) + "/fuze/fuze.obj";
  r = run_cli("refine " + q(fuze) + " -o " + q(d / "killed.glb") + " --run-dir " +
              q(d / "killed_run") + " --resume");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("was made from '" + kSpot + "'"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("not '" + fuze + "'"), std::string::npos) << r.out;
  r = run_cli("refine " + q(kSpot) + " -o " + q(d / "killed.glb") + kFour +
              " --set views.tau=0.4 --resume");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("views.tau (0.5 then, 0.4 now)"), std::string::npos) << r.out;

  // The finished run resumed again: says so, same model.
  r = run_cli("refine " + q(kSpot) + " -o " + q(d / "again.glb") + " --run-dir " +
              q(d / "killed_run") + " --resume");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("already finished"), std::string::npos) << r.out;
  EXPECT_TRUE(full == file_bytes(d / "again.glb"));
  fs::remove_all(d);
}

bool has_temporary_files(const fs::path& dir) {
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.path().filename().string().find(".tmp-") != std::string::npos) return true;
  }
  return false;
}

// RLIMIT_FSIZE stands in for a full disk (tests run as root, so permissions cannot): writes past
// the limit fail with EFBIG. Texture-only views write files of at most 144 KiB (the raw 96²
// RGBA refined image) and the export (spot's own UVs and texture, re-baked) about 320 KiB, so a
// 225 KiB limit (dash's ulimit counts 512-byte blocks) lets every view through and stops the
// export.
TEST(RefineCli, FileSizeLimitFailsCleanlyAndResumeFinishes) {
  const fs::path d = fresh_dir("efbig");
  const std::string args =
      " --resolution 96 --max-views 3 --set sampler.steps=4"
      " --set export.resolution=1024 --texture-only --quiet";
  const std::string cmd = "sh -c \"trap '' XFSZ; ulimit -f 450; exec " + std::string(E3D_CLI) +
                          " refine " + q(kSpot) + " -o " + q(d / "out.glb") + args + "\" 2>&1";
  std::string out;
  FILE* pipe = ::popen(cmd.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  char buf[4096];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) out.append(buf, n);
  const int status = ::pclose(pipe);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 1) << out;
  EXPECT_NE(out.find((d / "out_run" / "refined.glb").string()), std::string::npos) << out;
  EXPECT_NE(out.find("File too large"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(d / "out.glb"));
  EXPECT_FALSE(fs::exists(d / "out_run" / "refined.glb"));
  EXPECT_FALSE(has_temporary_files(d)) << "a half-written file was left";
  EXPECT_NE(file_bytes(d / "out_run" / "checkpoint.json").find("\"next_order\": 3"),
            std::string::npos);

  const auto r = run_cli("refine " + q(kSpot) + " -o " + q(d / "out.glb") + " --resume");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("resuming after view 3"), std::string::npos) << r.out;
  const Mesh m = read_mesh(d / "out.glb");
  EXPECT_EQ(m.faces.size(), read_mesh(kSpot).faces.size());  // texture-only keeps the topology
  fs::remove_all(d);
}

TEST(RefineCli, UnwritableOutputFailsBeforeTheRun) {
  const fs::path d = fresh_dir("unwritable");
  auto r = run_cli("refine " + q(kSpot) + " -o /proc/e3d_x.glb --run-dir " + q(d / "run") + kFour);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("'/proc'"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d / "run"));
  std::ofstream(d / "file") << "x";
  r = run_cli("refine " + q(kSpot) + " -o " + q(d / "file" / "o.glb") + kFour);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("does not exist"), std::string::npos) << r.out;
  r = run_cli("refine " + q(kSpot) + " -o " + q(d / "o.glb") + " --run-dir " +
              q(d / "file" / "run") + kFour);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("cannot create the run directory"), std::string::npos) << r.out;
  fs::remove_all(d);
}

}  // namespace
}  // namespace e3d
