// Hard stops of `elevate3d refine`, the reduced version of scripts/hard-stop-trials (its results:
// bench/RESULTS.md, "Hard stops"). A 64 px, two-view run is stopped at moments chosen by what it
// has written so far, not by the clock: SIGKILL inside the second view's fusion (and its resume
// killed again while it writes), inside the export (bake), while it renders and writes
// summary.png and while it writes the model; and a full disk (RLIMIT_FSIZE, set before the start
// or on the running process with prlimit, SIGXFSZ ignored so that the write fails with EFBIG) at
// each output stage: the run directory's set-up, a view folder, refined.glb, summary.png and the
// model (-o). Each stopped run, resumed with --resume, must give the uninterrupted run's model and
// run directory byte for byte (the JSON records' timings aside), with no temporary file left; a
// full disk must end the run with exit 1 and a message naming the file, and leave no partial file
// under a final name.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "../temp_dir.hpp"
#include "run_cli.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using testing_cli::q;
using testing_cli::run_cli;
using Clock = std::chrono::steady_clock;

const std::string kSpot = std::string(E3D_EXAMPLES_DIR) + "/spot/spot.obj";
const std::string kArgs =
    " --resolution 64 --max-views 2 --set fusion.points=20000 --set fusion.octree_depth=6"
    " --export-faces 1500 --set export.resolution=256 --set sampler.steps=4 --quiet";

std::string bytes_of(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// JSON without the keys that hold wall-clock timings.
nlohmann::json without_timings(nlohmann::json j) {
  if (j.is_object()) {
    nlohmann::json out = nlohmann::json::object();
    for (auto it = j.begin(); it != j.end(); ++it) {
      if (it.key() != "seconds" && it.key() != "elapsed") out[it.key()] = without_timings(*it);
    }
    return out;
  }
  if (j.is_array()) {
    for (auto& e : j) e = without_timings(e);
  }
  return j;
}

std::map<std::string, fs::path> files_below(const fs::path& dir) {
  std::map<std::string, fs::path> files;
  if (!fs::exists(dir)) return files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = e.path();
  }
  return files;
}

bool has_temporary(const fs::path& dir) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.path().filename().string().find(".tmp-") != std::string::npos) return true;
  }
  return false;
}

// The number of views views.json lists (0 while it does not exist).
std::size_t views_listed(const fs::path& run_dir) {
  const std::string text = bytes_of(run_dir / "views.json");
  if (text.empty()) return 0;
  const auto j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  return j.is_array() ? j.size() : 0;
}

// Expects `model` and `run_dir` to hold what the reference run wrote.
void expect_same_results(const fs::path& ref, const fs::path& model, const fs::path& run_dir) {
  EXPECT_TRUE(bytes_of(ref / "out.glb") == bytes_of(model)) << model << " differs";
  const auto a = files_below(ref / "out_run");
  const auto b = files_below(run_dir);
  for (const auto& [name, path] : b) {
    EXPECT_EQ(name.find(".tmp-"), std::string::npos) << "temporary file left: " << name;
    EXPECT_TRUE(a.count(name)) << "extra file " << name;
  }
  for (const auto& [name, path] : a) {
    if (!b.count(name)) {
      ADD_FAILURE() << "missing " << name;
    } else if (path.extension() == ".json") {
      EXPECT_EQ(without_timings(nlohmann::json::parse(bytes_of(path))),
                without_timings(nlohmann::json::parse(bytes_of(b.at(name)))))
          << name;
    } else {
      EXPECT_TRUE(bytes_of(path) == bytes_of(b.at(name))) << name << " differs";
    }
  }
  EXPECT_FALSE(has_temporary(model.parent_path())) << model.parent_path();
}

// `elevate3d ARGS` as a child process, output to `log`, SIGXFSZ ignored (so that a write past
// RLIMIT_FSIZE fails with EFBIG, as on a full disk, instead of killing it), with an optional file
// size limit from the start.
class Child {
 public:
  Child(const std::string& args, const fs::path& log, rlim_t fsize = RLIM_INFINITY) : log_(log) {
    const std::string cmd = "exec " + std::string(E3D_CLI) + " " + args + " >" + q(log) + " 2>&1";
    pid_ = ::fork();
    if (pid_ == 0) {
      ::signal(SIGXFSZ, SIG_IGN);
      if (fsize != RLIM_INFINITY) {
        const rlimit r{fsize, fsize};
        ::setrlimit(RLIMIT_FSIZE, &r);
      }
      ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;
  ~Child() {
    if (!ended_) {
      ::kill(pid_, SIGKILL);
      wait();
    }
  }

  // Polls every millisecond until `ready()`; false when the process ended first.
  bool wait_for(const std::function<bool()>& ready) {
    while (!ready()) {
      if (poll_ended()) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    return !poll_ended();
  }
  // Like wait_for, then `delay` more; false when the process ended first.
  bool wait_for(const std::function<bool()>& ready, Clock::duration delay) {
    if (!wait_for(ready)) return false;
    const auto end = Clock::now() + delay;
    while (Clock::now() < end) {
      if (poll_ended()) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    return true;
  }
  // SIGKILL; true when it was still running.
  bool kill() {
    if (poll_ended()) return false;
    ::kill(pid_, SIGKILL);
    wait();
    return true;
  }
  // Lowers the running process's file size limit (a disk that fills up now).
  void limit_file_size(rlim_t bytes) {
    const rlimit r{bytes, bytes};
    ASSERT_EQ(::prlimit(pid_, RLIMIT_FSIZE, &r, nullptr), 0);
  }
  // Waits for the end; the exit code, −1 when killed by a signal.
  int wait() {
    if (!ended_) {
      ::waitpid(pid_, &status_, 0);
      ended_ = true;
    }
    return WIFEXITED(status_) ? WEXITSTATUS(status_) : -1;
  }
  std::string output() const { return bytes_of(log_); }

 private:
  bool poll_ended() {
    if (!ended_ && ::waitpid(pid_, &status_, WNOHANG) == pid_) ended_ = true;
    return ended_;
  }
  fs::path log_;
  pid_t pid_ = -1;
  int status_ = 0;
  bool ended_ = false;
};

class HardStops : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    ref_ = new fs::path(testing_fixture::fresh_dir("e3d_hard_stops", "reference"));
    const auto r = run_cli("refine " + q(kSpot) + " -o " + q(*ref_ / "out.glb") + kArgs);
    ASSERT_EQ(r.code, 0) << r.out;
  }
  static void TearDownTestSuite() {
    fs::remove_all(*ref_);
    delete ref_;
  }
  void SetUp() override {
    ASSERT_TRUE(fs::exists(*ref_ / "out.glb"));
    dir_ = testing_fixture::fresh_dir("e3d_hard_stops",
                                      ::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }
  // A fresh trial folder below this test's.
  fs::path trial(const std::string& name) const {
    fs::remove_all(dir_ / name);
    fs::create_directories(dir_ / name);
    return dir_ / name;
  }
  static std::string run(const fs::path& d) {
    return "refine " + q(kSpot) + " -o " + q(d / "out.glb");
  }
  static void resume_and_compare(const fs::path& d) {
    // The same command with --resume, as a user would rerun it (a run stopped before its
    // config.yaml was written has only the command line's settings to start again from).
    const auto r = run_cli(run(d) + kArgs + " --resume");
    ASSERT_EQ(r.code, 0) << r.out;
    expect_same_results(*ref_, d / "out.glb", d / "out_run");
  }
  static std::uintmax_t ref_size(const std::string& name) { return fs::file_size(*ref_ / name); }

  static fs::path* ref_;
  fs::path dir_;
};
fs::path* HardStops::ref_ = nullptr;

TEST_F(HardStops, KilledInsideFusionAndAgainWhileResumingGivesTheSameResults) {
  // The reference's own timings of its second view: the kill is aimed at the middle of that
  // view's fusion, counted from the moment its first view's checkpoint appeared. The reference ran
  // beside other tests and this run may not (a CI machine finished the view inside the aim), so a
  // kill that came after the view is tried again at half the delay, down to none (a kill at the
  // start of the second view); every try that stops the run inside the second view is a trial.
  const auto views = nlohmann::json::parse(bytes_of(*ref_ / "out_run" / "views.json"));
  ASSERT_EQ(views.size(), 2u);
  const auto& s = views[1]["seconds"];
  const double before = s.value("plan", 0.0) + s.value("render", 0.0) + s.value("sampler", 0.0) +
                        s.value("normals", 0.0) + s.value("bini", 0.0);
  double aim = before + 0.5 * s.value("fusion", 0.0);
  const fs::path d = trial("fusion");
  bool inside = false;
  for (int attempt = 0; attempt < 6 && !inside; ++attempt, aim = attempt < 5 ? aim / 2 : 0.0) {
    fs::remove_all(d / "out_run");
    fs::remove(d / "out.glb");
    Child c(run(d) + kArgs, d / "log");
    const bool running = c.wait_for([&] { return fs::exists(d / "out_run" / "checkpoint.json"); },
                                    std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(aim)));
    inside = running && c.kill() && !fs::exists(d / "out_run" / "01_+090_+00");
  }
  ASSERT_TRUE(inside) << "every kill came after the second view";
  {
    // The resume redoes the second view; killed the moment it starts writing a file.
    Child c(run(d) + kArgs + " --resume", d / "log2");
    ASSERT_TRUE(c.wait_for([&] { return has_temporary(d / "out_run"); }));
    ASSERT_TRUE(c.kill());
  }
  resume_and_compare(d);
}

TEST_F(HardStops, KilledInTheBakeAndWhileWritingOutputsGivesTheSameResults) {
  const fs::path out_run = "out_run";
  struct Moment {
    const char* name;
    std::function<bool(const fs::path&)> when;
  };
  const Moment moments[] = {
      // Every view done: the process is in the export (decimation, atlas, bake).
      {"bake", [&](const fs::path& d) { return views_listed(d / out_run) == 2; }},
      // refined.glb written: it renders and writes summary.png.
      {"summary", [&](const fs::path& d) { return fs::exists(d / out_run / "refined.glb"); }},
      // summary.png written: it writes the model (tens of milliseconds; may be missed).
      {"model", [&](const fs::path& d) { return fs::exists(d / out_run / "summary.png"); }},
  };
  int killed = 0;
  for (const Moment& m : moments) {
    SCOPED_TRACE(m.name);
    const fs::path d = trial(m.name);
    {
      Child c(run(d) + kArgs, d / "log");
      if (c.wait_for([&] { return m.when(d); }) && c.kill()) ++killed;
    }
    resume_and_compare(d);
  }
  EXPECT_GE(killed, 2) << "the runs ended before the moments were seen";
}

// Each output stage with the disk "full" (RLIMIT_FSIZE just below the size of the file that
// stage writes, applied from the start or once the stage before it is done).
TEST_F(HardStops, FullDiskAtEachOutputStageFailsCleanlyAndResumes) {
  const std::uintmax_t glb = ref_size("out.glb");
  const std::uintmax_t summary = ref_size("out_run/summary.png");
  struct Stage {
    const char* name;
    std::string file;             // the path the message must name, below the trial folder
    rlim_t from_start;            // limit from the start (RLIM_INFINITY: none)
    std::function<bool(const fs::path&)> when;  // when the limit below is applied
    rlim_t later;
  };
  const Stage stages[] = {
      {"setup", "out_run/config.yaml", static_cast<rlim_t>(ref_size("out_run/config.yaml") - 1),
       nullptr, 0},
      // config.yaml and run.json fit, the first view's larger files do not (the message names
      // the file in the view's temporary folder).
      {"view", "out_run/.00_+000_+00.tmp-", static_cast<rlim_t>(ref_size("out_run/config.yaml")),
       nullptr, 0},
      {"refined", "out_run/refined.glb", RLIM_INFINITY,
       [](const fs::path& d) { return views_listed(d / "out_run") == 2; },
       static_cast<rlim_t>(glb - 1)},
      // Once refined.glb is in place: summary.png's eight renders come before its write.
      {"summary", "out_run/summary.png", RLIM_INFINITY,
       [](const fs::path& d) { return fs::exists(d / "out_run" / "refined.glb"); },
       static_cast<rlim_t>(summary - 1)},
      {"model", "out.glb", RLIM_INFINITY,
       [](const fs::path& d) { return fs::exists(d / "out_run" / "summary.png"); },
       static_cast<rlim_t>(glb - 1)},
  };
  const auto refs = files_below(*ref_);
  for (const Stage& st : stages) {
    SCOPED_TRACE(st.name);
    const fs::path d = trial(st.name);
    std::string out;
    int code = 0;
    // The model stage's window (after summary.png, before the model) is tens of milliseconds: a
    // run that ends before the limit is set is tried again, twice.
    for (int attempt = 0; attempt < 3; ++attempt) {
      if (attempt > 0) {
        fs::remove_all(d / "out_run");
        fs::remove(d / "out.glb");
      }
      Child c(run(d) + kArgs, d / "log", st.from_start);
      if (st.when && c.wait_for([&] { return st.when(d); })) c.limit_file_size(st.later);
      code = c.wait();
      out = c.output();
      if (code != 0) break;
    }
    if (code == 0 && std::string(st.name) == "model") {
      GTEST_SKIP() << "three runs wrote their model before the limit could be set";
    }
    EXPECT_EQ(code, 1) << out;
    EXPECT_NE(out.find((d / st.file).string()), std::string::npos) << out;
    EXPECT_NE(out.find("File too large"), std::string::npos) << out;
    // No temporary file, and nothing under a final name that is not the reference's file.
    for (const auto& [name, path] : files_below(d)) {
      if (name == "log") continue;
      EXPECT_EQ(name.find(".tmp-"), std::string::npos) << "temporary file left: " << name;
      if (name.find(".json") != std::string::npos || name.find(".yaml") != std::string::npos) {
        continue;
      }
      ASSERT_TRUE(refs.count(name)) << "unexpected " << name;
      EXPECT_TRUE(bytes_of(path) == bytes_of(refs.at(name))) << "partial " << name;
    }
    fs::remove(d / "log");
    resume_and_compare(d);
  }
}

}  // namespace
}  // namespace e3d
