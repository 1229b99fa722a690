// `elevate3d batch` end to end (issue 19), with each object in its own child process: two shards
// run at the same time over one output folder (four good objects and a broken file: every good
// object done exactly once, the broken one recorded with its error, one merged table); a shard
// killed in the middle of an object and rerun (the finished objects skipped, every output the
// same bytes as an uninterrupted run); a changed file redoes that object alone; an object past
// --timeout-per-object is stopped and recorded. Tiny settings (64 px, one view, the built-in
// backend): seconds per object.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/transform.hpp"
#include "io/mesh_io.hpp"
#include "run_cli.hpp"

namespace {

namespace fs = std::filesystem;
using e3d::testing_cli::quoted;
using e3d::testing_cli::run_cli;
using nlohmann::json;

const fs::path kBox = fs::path(E3D_TEST_DATA_DIR) / "BoxTextured" / "BoxTextured.glb";

using e3d::testing_cli::read_text;
const std::string& kTiny = e3d::testing_cli::kTinyRefine;

void write_text(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
}

json read_json(const fs::path& p) { return json::parse(read_text(p)); }

e3d::Mesh scaled(e3d::Mesh m, float s) {
  e3d::apply_similarity(m, e3d::Similarity{s, Eigen::Vector3f::Zero()});
  return m;
}

class BatchCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("e3d_batch_cli_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "in");
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Good objects in/<name>.glb: the box at different scales (different bytes, same topology).
  void write_objects(const std::vector<std::string>& names) {
    const e3d::Mesh box = e3d::read_mesh(kBox);
    float s = 1.0f;
    for (const std::string& n : names) {
      e3d::write_mesh(dir_ / "in" / (n + ".glb"), scaled(box, s));
      s *= 1.25f;
    }
  }

  fs::path dir_;
};

// The objects a shard file lists, with their status.
std::map<std::string, std::string> shard_objects(const fs::path& file) {
  std::map<std::string, std::string> m;
  const json shard = read_json(file);
  for (const json& o : shard["objects"]) m[o["id"]] = o["status"];
  return m;
}

TEST_F(BatchCli, TwoConcurrentShardsCoverTheGoodObjectsOnceAndReportTheBrokenOne) {
  write_objects({"a", "b", "c", "d"});
  {
    const std::string bytes = read_text(kBox);
    write_text(dir_ / "in" / "broken.glb", bytes.substr(0, bytes.size() / 3));
  }
  write_text(dir_ / "in" / "list.txt", "a.glb\nb.glb\nbroken.glb\nc.glb\nd.glb\n");
  const fs::path out = dir_ / "out";
  // Both shards at once, into the same folder; each one's exit code and output kept.
  std::string script;
  for (int i = 0; i < 2; ++i) {
    const std::string n = std::to_string(i);
    script += "(" + std::string(E3D_CLI) + " batch " + quoted(dir_ / "in" / "list.txt") + " -o " +
              quoted(out) + " --shard " + n + "/2" + kTiny + " > " + quoted(dir_ / ("log" + n)) +
              " 2>&1; echo $? > " + quoted(dir_ / ("rc" + n)) + ") & ";
  }
  script += "wait";
  ASSERT_EQ(std::system(script.c_str()), 0);

  // Every object is in exactly one shard; the good ones are done, by that shard alone.
  std::map<std::string, int> listed;
  int broken_shard = -1;
  for (int i = 0; i < 2; ++i) {
    const std::string log = read_text(dir_ / ("log" + std::to_string(i)));
    EXPECT_NE(
        log.find("shard " + std::to_string(i) + " of 2 (--shard " + std::to_string(i) + "/2)"),
        std::string::npos)
        << log;
    const auto objects = shard_objects(out / "shards" / (std::to_string(i) + "-of-2.json"));
    for (const auto& [id, status] : objects) {
      ++listed[id];
      if (id == "broken") {
        broken_shard = i;
        EXPECT_EQ(status, "failed");
      } else {
        EXPECT_EQ(status, "ok") << id;
      }
    }
    const int rc = std::stoi(read_text(dir_ / ("rc" + std::to_string(i))));
    EXPECT_EQ(rc, objects.count("broken") != 0 ? 1 : 0) << log;
  }
  EXPECT_EQ(listed,
            (std::map<std::string, int>{{"a", 1}, {"b", 1}, {"broken", 1}, {"c", 1}, {"d", 1}}));
  ASSERT_GE(broken_shard, 0);
  const std::string broken_log = read_text(dir_ / ("log" + std::to_string(broken_shard)));
  EXPECT_NE(broken_log.find("broken.glb"), std::string::npos) << broken_log;
  for (const std::string id : {"a", "b", "c", "d"}) {
    EXPECT_TRUE(fs::exists(out / "assets" / id / "full" / "run" / "refined.glb")) << id;
    const json rec = read_json(out / "assets" / id / "record.json");
    EXPECT_EQ(rec["status"], "ok") << id;
    EXPECT_TRUE(rec["failures"].empty()) << id;
  }
  const json broken = read_json(out / "assets" / "broken" / "record.json");
  EXPECT_EQ(broken["status"], "failed");
  ASSERT_EQ(broken["failures"].size(), 1u);
  EXPECT_EQ(broken["failures"][0]["stage"], "load");
  EXPECT_NE(broken["failures"][0]["message"].get<std::string>().find("broken.glb"),
            std::string::npos);
  EXPECT_FALSE(fs::exists(out / "assets" / "broken" / "full" / "run" / "refined.glb"));

  // One table: a row per good object, the broken one among the failures (exit 1 says so).
  const auto merged = run_cli("batch --merge " + quoted(out));
  EXPECT_EQ(merged.code, 1) << merged.out;
  EXPECT_NE(merged.out.find("1 failure(s) and 0 object(s) not finished"), std::string::npos)
      << merged.out;
  const json table = read_json(out / "batch.json");
  std::multiset<std::string> rows;
  for (const json& r : table["rows"]) rows.insert(r["asset"].get<std::string>());
  EXPECT_EQ(rows, (std::multiset<std::string>{"a", "b", "c", "d"}));
  ASSERT_EQ(table["failures"].size(), 1u);
  EXPECT_EQ(table["failures"][0]["asset"], "broken");
  const std::string md = read_text(out / "batch.md");
  for (const std::string id : {"a", "b", "c", "d"}) {
    EXPECT_NE(md.find("| " + id + " | full |"), std::string::npos) << md;
  }
  EXPECT_TRUE(fs::exists(out / "batch.csv"));
}

TEST_F(BatchCli, AKilledShardResumesToTheSameOutputsAndAChangedFileRedoesItsObjectAlone) {
  write_objects({"a", "b", "c"});
  write_text(dir_ / "in" / "list.txt", "a.glb\nb.glb\nc.glb\n");
  const fs::path ref = dir_ / "ref";
  const fs::path out = dir_ / "out";
  const std::string args = " batch " + quoted(dir_ / "in" / "list.txt") + kTiny;
  const auto uninterrupted = run_cli(args + " -o " + quoted(ref));
  ASSERT_EQ(uninterrupted.code, 0) << uninterrupted.out;

  // The same shard, killed (SIGKILL: no chance to clean up) once the first object is done and
  // the second one's process has started.
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string cmd = "exec " + std::string(E3D_CLI) + args + " -o " + quoted(out) + " > " +
                            quoted(dir_ / "killed.log") + " 2>&1";
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  bool exited = false;
  int status = 0;
  while (!(fs::exists(out / "assets" / "a" / "record.json") &&
           fs::exists(out / "assets" / "b" / "log.txt"))) {
    if (::waitpid(pid, &status, WNOHANG) == pid) {
      exited = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_FALSE(exited) << "the shard ended before it could be killed: "
                       << read_text(dir_ / "killed.log");
  ::kill(pid, SIGKILL);
  ::waitpid(pid, &status, 0);
  // The object's own process gets SIGKILL as its shard dies (PR_SET_PDEATHSIG); a moment for
  // the kernel to deliver it before the rerun takes the folder over.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_FALSE(fs::exists(out / "assets" / "b" / "record.json"));  // killed mid-object
  EXPECT_FALSE(fs::exists(out / "assets" / "c"));

  const auto rerun = run_cli(args + " -o " + quoted(out));
  ASSERT_EQ(rerun.code, 0) << rerun.out;
  EXPECT_NE(rerun.out.find("a: done, skipped"), std::string::npos) << rerun.out;
  EXPECT_NE(rerun.out.find("3 object(s), 2 done, 1 already done, 0 failed"), std::string::npos)
      << rerun.out;
  for (const std::string id : {"a", "b", "c"}) {
    const fs::path glb = fs::path("assets") / id / "full" / "run" / "refined.glb";
    ASSERT_TRUE(fs::exists(out / glb)) << id;
    EXPECT_EQ(read_text(out / glb), read_text(ref / glb)) << id << ": not the same bytes";
  }

  // A changed file redoes its object alone.
  const auto mtime = [&](const std::string& id) {
    return fs::last_write_time(out / "assets" / id / "full" / "run" / "refined.glb");
  };
  const auto a0 = mtime("a"), b0 = mtime("b"), c0 = mtime("c");
  e3d::write_mesh(dir_ / "in" / "b.glb", scaled(e3d::read_mesh(kBox), 0.75f));
  const auto changed = run_cli(args + " -o " + quoted(out));
  ASSERT_EQ(changed.code, 0) << changed.out;
  EXPECT_NE(changed.out.find("3 object(s), 1 done, 2 already done, 0 failed"), std::string::npos)
      << changed.out;
  EXPECT_EQ(mtime("a"), a0);
  EXPECT_NE(mtime("b"), b0);
  EXPECT_EQ(mtime("c"), c0);
  EXPECT_EQ(read_json(out / "assets" / "b" / "record.json")["input_hash"],
            read_json(out / "shards" / "0-of-1.json")["objects"][1]["input_hash"]);
}

TEST_F(BatchCli, AnObjectPastItsTimeLimitIsStoppedAndRecordedAndTheOthersFinish) {
  // "slow" asks for eight 1024-px views with the built-in sampler's 30 steps through its manifest
  // line (minutes on the 2-core machine; with the 4 steps of kTiny it came within a few seconds
  // of the limit once the sampler skipped the grid's reference half); the small one takes a few
  // seconds (6-7 s on the loaded 2-core machine). The limit, 40 s, stops the first alone, with
  // room for a slow machine.
  write_objects({"small", "slow"});
  write_text(dir_ / "in" / "list.txt",
             "small.glb\nslow.glb run.resolution=1024 run.max_views=8 views.scoring_resolution=128"
             " sampler.steps=30\n");
  const fs::path out = dir_ / "out";
  const auto r = run_cli("batch " + quoted(dir_ / "in" / "list.txt") + " -o " + quoted(out) +
                         kTiny + " --timeout-per-object 40");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_EQ(read_json(out / "assets" / "small" / "record.json")["status"], "ok") << r.out;
  const json slow = read_json(out / "assets" / "slow" / "record.json");
  EXPECT_EQ(slow["status"], "failed");
  ASSERT_EQ(slow["failures"].size(), 1u) << slow.dump(2);
  const json& f = slow["failures"][0];
  EXPECT_EQ(f["stage"], "timeout");
  EXPECT_EQ(f["model"], "full");
  const std::string message = f["message"];
  EXPECT_NE(message.find("exceeded the time limit of 40 s per object during refine"),
            std::string::npos)
      << message;
  // Which view it was in depends on the machine's speed; that it names one does not.
  EXPECT_EQ(f["view"].get<std::string>().rfind("view ", 0), 0u) << f.dump();
  EXPECT_FALSE(fs::exists(out / "assets" / "slow" / "full" / "run" / "refined.glb"));
  EXPECT_NE(r.out.find("slow / full: timeout FAILED at view "), std::string::npos) << r.out;
}

}  // namespace
