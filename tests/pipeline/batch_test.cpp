// `elevate3d batch` as a library (pipeline/batch.hpp): manifests (folder, text, CSV), shard
// assignment and its sources, the input fingerprint, and in-process shards on tiny objects with
// the identity backend: the shards' union is the manifest, a rerun skips everything, a changed
// file or setting redoes only its object, and the merge tabulates it all. (The child processes,
// concurrent shards and killed shards are end-to-end tests: tests/apps/batch_cli_test.cpp.)
#include "pipeline/batch.hpp"

#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "../temp_dir.hpp"
#include "core/error.hpp"
#include "core/transform.hpp"
#include "io/mesh_io.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

const fs::path kBox = fs::path(E3D_TEST_DATA_DIR) / "BoxTextured" / "BoxTextured.glb";
const fs::path kFuze = fs::path(E3D_TEST_DATA_DIR) / "fuze";

fs::path fresh(const std::string& name) { return testing_fixture::fresh_dir("e3d_batch", name); }

void write_text(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {(std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>()};
}

Mesh scaled(Mesh m, float s) {
  apply_similarity(m, Similarity{s, Eigen::Vector3f::Zero()});
  return m;
}

std::optional<std::string> no_env(const std::string&) { return std::nullopt; }

auto env_of(std::map<std::string, std::string> vars) {
  return [vars](const std::string& name) -> std::optional<std::string> {
    const auto it = vars.find(name);
    return it == vars.end() ? std::nullopt : std::optional<std::string>(it->second);
  };
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "no error";
}

TEST(BatchManifest, TextLinesWithIdsPromptsAndSettings) {
  const fs::path d = fresh("text_manifest");
  fs::copy_file(kBox, d / "box.glb");
  fs::create_directories(d / "more");
  fs::copy_file(kBox, d / "more" / "box.glb");
  write_text(d / "list.txt",
             "# objects\n"
             "box.glb prompt=\"a wooden crate, weathered\" run.resolution=96\n"
             "\n"
             "  more/box.glb id=box2 views.tau=0.4 \n");
  const BatchManifest m = read_batch_manifest(d / "list.txt");
  ASSERT_EQ(m.objects.size(), 2u);
  EXPECT_EQ(m.objects[0].id, "box");
  EXPECT_EQ(m.objects[0].path, d / "box.glb");
  EXPECT_EQ(m.objects[0].prompt, "a wooden crate, weathered");
  EXPECT_EQ(m.objects[0].overrides, std::vector<std::string>{"run.resolution=96"});
  EXPECT_EQ(m.objects[0].where, "list.txt line 2");
  EXPECT_EQ(m.objects[1].id, "box2");
  EXPECT_EQ(m.objects[1].path, d / "more" / "box.glb");
  EXPECT_EQ(m.objects[1].overrides, std::vector<std::string>{"views.tau=0.4"});

  // The same stem twice without an id: both lines named.
  write_text(d / "dup.txt", "box.glb\nmore/box.glb\n");
  std::string e = error_of([&] { (void)read_batch_manifest(d / "dup.txt"); });
  EXPECT_NE(e.find("id 'box' is used by dup.txt line 1 and dup.txt line 2"), std::string::npos)
      << e;
  // A bad setting names its line and the key.
  write_text(d / "bad.txt", "box.glb\nbox.glb id=b run.resolutoin=5\n");
  e = error_of([&] { (void)read_batch_manifest(d / "bad.txt"); });
  EXPECT_NE(e.find("bad.txt line 2"), std::string::npos) << e;
  EXPECT_NE(e.find("run.resolution"), std::string::npos) << e;  // the closest key
  write_text(d / "missing.txt", "nope.glb\n");
  e = error_of([&] { (void)read_batch_manifest(d / "missing.txt"); });
  EXPECT_NE(e.find("missing.txt line 1: the model file"), std::string::npos) << e;
  write_text(d / "empty.txt", "# nothing\n\n");
  e = error_of([&] { (void)read_batch_manifest(d / "empty.txt"); });
  EXPECT_NE(e.find("lists no object"), std::string::npos) << e;
  e = error_of([&] { (void)read_batch_manifest(d / "absent.txt"); });
  EXPECT_NE(e.find("does not exist"), std::string::npos) << e;
  fs::remove_all(d);
}

TEST(BatchManifest, CsvWithQuotedFieldsAndConfigColumns) {
  const fs::path d = fresh("csv_manifest");
  fs::copy_file(kBox, d / "box.glb");
  fs::copy(kFuze, d / "fuze");
  write_text(d / "list.csv",
             "path,id,prompt,run.max_views,settings\n"
             "box.glb,crate,\"a crate, \"\"old\"\"\",2,views.tau=0.4;run.seed=7\n"
             "fuze/fuze.obj,,,,\n");
  const BatchManifest m = read_batch_manifest(d / "list.csv");
  ASSERT_EQ(m.objects.size(), 2u);
  EXPECT_EQ(m.objects[0].id, "crate");
  EXPECT_EQ(m.objects[0].prompt, "a crate, \"old\"");
  EXPECT_EQ(m.objects[0].overrides,
            (std::vector<std::string>{"run.max_views=2", "views.tau=0.4", "run.seed=7"}));
  EXPECT_EQ(m.objects[1].id, "fuze");
  EXPECT_TRUE(m.objects[1].overrides.empty());
  write_text(d / "nopath.csv", "id,prompt\na,b\n");
  const std::string e = error_of([&] { (void)read_batch_manifest(d / "nopath.csv"); });
  EXPECT_NE(e.find("no 'path' column"), std::string::npos) << e;
  // A folder is a manifest too: its models, named as benchmark names its assets.
  const BatchManifest f = read_batch_manifest(d);
  ASSERT_EQ(f.objects.size(), 2u);
  EXPECT_EQ(f.objects[0].id, "box");
  EXPECT_EQ(f.objects[1].id, "fuze");
  fs::remove_all(d);
}

TEST(BatchShards, AssignmentIsStableAndCoversEveryObjectOnce) {
  std::vector<std::string> ids;
  for (int i = 0; i < 200; ++i) ids.push_back("object_" + std::to_string(i));
  std::map<int, int> per_shard;
  for (const std::string& id : ids) {
    const int s = shard_of(id, 4);
    ASSERT_GE(s, 0);
    ASSERT_LT(s, 4);
    ++per_shard[s];
    EXPECT_EQ(shard_of(id, 4), s);  // a function of the id alone
    EXPECT_EQ(shard_of(id, 1), 0);
  }
  for (int s = 0; s < 4; ++s) {
    EXPECT_GT(per_shard[s], 25) << s;  // 50 expected: no shard is starved
    EXPECT_LT(per_shard[s], 75) << s;
  }
  // Known values pin the hash (FNV-1a 64): a change would move objects between shards of runs
  // already under way.
  EXPECT_EQ(shard_of("spot", 7), static_cast<int>(0xae34bc2c4f1915cbull % 7));
}

TEST(BatchShards, FromTheFlagSlurmOrKubernetes) {
  BatchShard s = resolve_shard("2/5", no_env);
  EXPECT_EQ(s.index, 2);
  EXPECT_EQ(s.count, 5);
  EXPECT_EQ(s.source, "--shard 2/5");
  s = resolve_shard("", env_of({{"SLURM_ARRAY_TASK_ID", "3"}, {"SLURM_ARRAY_TASK_COUNT", "4"}}));
  EXPECT_EQ(s.index, 3);
  EXPECT_EQ(s.count, 4);
  EXPECT_EQ(s.source, "SLURM_ARRAY_TASK_ID=3, SLURM_ARRAY_TASK_COUNT=4");
  // --array=1-4 and --array=0-12:4 give the indices 0..3 too.
  s = resolve_shard("", env_of({{"SLURM_ARRAY_TASK_ID", "4"},
                                {"SLURM_ARRAY_TASK_COUNT", "4"},
                                {"SLURM_ARRAY_TASK_MIN", "1"}}));
  EXPECT_EQ(s.index, 3);
  s = resolve_shard("", env_of({{"SLURM_ARRAY_TASK_ID", "8"},
                                {"SLURM_ARRAY_TASK_COUNT", "4"},
                                {"SLURM_ARRAY_TASK_MIN", "0"},
                                {"SLURM_ARRAY_TASK_STEP", "4"}}));
  EXPECT_EQ(s.index, 2);
  s = resolve_shard("", env_of({{"JOB_COMPLETION_INDEX", "1"}, {kShardCountEnv, "3"}}));
  EXPECT_EQ(s.index, 1);
  EXPECT_EQ(s.count, 3);
  EXPECT_EQ(s.source, "JOB_COMPLETION_INDEX=1, ELEVATE3D_SHARD_COUNT=3");
  // The flag wins over the environment; nothing at all is one shard.
  EXPECT_EQ(resolve_shard("0/2", env_of({{"JOB_COMPLETION_INDEX", "1"}})).source, "--shard 0/2");
  s = resolve_shard("", no_env);
  EXPECT_EQ(s.count, 1);
  EXPECT_NE(s.source.find("every object"), std::string::npos);
  // Refusals name what to set.
  std::string e = error_of([] {
    (void)resolve_shard("", env_of({{"JOB_COMPLETION_INDEX", "1"}}));
  });
  EXPECT_NE(e.find("ELEVATE3D_SHARD_COUNT is not"), std::string::npos) << e;
  e = error_of([] { (void)resolve_shard("", env_of({{"SLURM_ARRAY_TASK_ID", "1"}})); });
  EXPECT_NE(e.find("SLURM_ARRAY_TASK_COUNT is not"), std::string::npos) << e;
  e = error_of([] { (void)resolve_shard("3/3", no_env); });
  EXPECT_NE(e.find("outside 0 … 2"), std::string::npos) << e;
  e = error_of([] { (void)resolve_shard("1-3", no_env); });
  EXPECT_NE(e.find("INDEX/COUNT"), std::string::npos) << e;
}

TEST(BatchInputs, TheFingerprintCoversReferencedTexturesOnly) {
  const fs::path d = fresh("fingerprint");
  fs::copy(kFuze, d);
  const fs::path obj = d / "fuze.obj";
  const std::string h0 = input_fingerprint(obj);
  EXPECT_EQ(h0.size(), 16u);
  EXPECT_EQ(input_fingerprint(obj), h0);
  write_text(d / "unrelated.png", "x");  // not referenced: no change
  EXPECT_EQ(input_fingerprint(obj), h0);
  {
    std::ofstream(d / "fuze_uv.jpg", std::ios::binary | std::ios::app) << "x";  // the texture
  }
  const std::string h1 = input_fingerprint(obj);
  EXPECT_NE(h1, h0);
  { std::ofstream(d / "fuze.obj.mtl", std::ios::binary | std::ios::app) << "\n# note\n"; }
  EXPECT_NE(input_fingerprint(obj), h1);
  EXPECT_THROW((void)input_fingerprint(d / "none.obj"), IoError);
  fs::remove_all(d);
}

// The smallest settings that run every stage with the identity backend.
BatchOptions tiny_options() {
  BatchOptions o;
  RefineConfig& c = o.config;
  c.run.backend = "identity";
  c.run.resolution = 64;
  c.run.max_views = 1;
  c.views.planner.pool_size = 20;
  c.views.planner.scoring_resolution = 64;
  c.sampler.steps = 4;
  c.output.options.export_faces = 1500;
  c.output.options.atlas.resolution = c.output.options.bake.resolution = 256;
  return o;
}

std::map<std::string, fs::file_time_type> mtimes(const fs::path& dir) {
  std::map<std::string, fs::file_time_type> m;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) m[e.path().string()] = e.last_write_time();
  }
  return m;
}

TEST(Batch, ShardsInProcessSkipWhatIsDoneAndRedoOnlyWhatChanged) {
  const fs::path d = fresh("shards");
  const Mesh box = read_mesh(kBox);
  fs::create_directories(d / "in");
  write_mesh(d / "in" / "a.glb", box);
  write_mesh(d / "in" / "b.glb", scaled(box, 0.5f));
  write_mesh(d / "in" / "c.glb", scaled(box, 2.0f));
  write_text(d / "in" / "list.txt", "a.glb\nb.glb prompt=\"a small box\"\nc.glb\n");
  const BatchManifest m = read_batch_manifest(d / "in" / "list.txt");
  const fs::path out = d / "out";
  const BatchOptions o = tiny_options();

  std::set<std::string> seen;
  int total = 0;
  for (int i = 0; i < 2; ++i) {
    const BatchShardResult r = run_batch_shard(m, out, o, {i, 2, "test"});
    EXPECT_TRUE(r.failures.empty());
    EXPECT_EQ(r.done, static_cast<int>(r.objects.size()));
    for (const std::string& id : r.objects) {
      EXPECT_TRUE(seen.insert(id).second) << id << " is in two shards";
      EXPECT_EQ(shard_of(id, 2), i);
    }
    total += static_cast<int>(r.objects.size());
    EXPECT_TRUE(fs::exists(out / "shards" / (std::to_string(i) + "-of-2.json")));
  }
  EXPECT_EQ(total, 3);
  EXPECT_EQ(seen, (std::set<std::string>{"a", "b", "c"}));
  for (const std::string id : {"a", "b", "c"}) {
    EXPECT_TRUE(fs::exists(out / "assets" / id / "full" / "run" / "refined.glb")) << id;
    const nlohmann::json rec =
        nlohmann::json::parse(read_text(out / "assets" / id / "record.json"));
    EXPECT_EQ(rec["status"], "ok") << id;
    EXPECT_EQ(rec["input_hash"], input_fingerprint(d / "in" / (id + ".glb")));
  }
  // The per-object prompt reached that object's run config alone.
  EXPECT_NE(read_text(out / "assets" / "b" / "full" / "run" / "config.yaml").find("a small box"),
            std::string::npos);
  EXPECT_EQ(read_text(out / "assets" / "a" / "full" / "run" / "config.yaml").find("a small box"),
            std::string::npos);

  const BenchmarkResult merged = merge_batch(out);
  ASSERT_EQ(merged.rows.size(), 3u);
  EXPECT_FALSE(merged.evaluate);
  EXPECT_EQ(merged.models, std::vector<std::string>{"full"});
  EXPECT_TRUE(merged.not_run.empty());
  for (const BenchmarkRow& row : merged.rows) EXPECT_GT(row.metrics.at("seconds"), 0.0);
  write_result_tables(merged, out, "batch");
  const std::string csv = read_text(out / "batch.csv");
  EXPECT_EQ(csv.rfind("asset,model,against,psnr,", 0), 0u) << csv;
  EXPECT_NE(csv.find("\r\nb,full,HQ,"), std::string::npos) << csv;

  // Rerun as one shard: everything is skipped, no object file is rewritten.
  const auto before = mtimes(out / "assets");
  BatchShardResult r = run_batch_shard(m, out, o, {0, 1, "test"});
  EXPECT_EQ(r.skipped, 3);
  EXPECT_EQ(r.done, 0);
  EXPECT_EQ(mtimes(out / "assets"), before);

  // A changed file redoes its object alone; a changed per-object setting too.
  write_mesh(d / "in" / "c.glb", scaled(box, 1.5f));
  write_text(d / "in" / "list.txt", "a.glb\nb.glb prompt=\"a tiny box\"\nc.glb\n");
  r = run_batch_shard(read_batch_manifest(d / "in" / "list.txt"), out, o, {0, 1, "test"});
  EXPECT_EQ(r.skipped, 1);
  EXPECT_EQ(r.done, 2);
  const auto after = mtimes(out / "assets");
  const std::string a_glb = (out / "assets" / "a" / "full" / "run" / "refined.glb").string();
  const std::string c_glb = (out / "assets" / "c" / "full" / "run" / "refined.glb").string();
  EXPECT_EQ(after.at(a_glb), before.at(a_glb));
  EXPECT_NE(after.at(c_glb), before.at(c_glb));
  EXPECT_EQ(read_mesh(c_glb).positions.size(), read_mesh(a_glb).positions.size());

  // Merging a folder where no batch ran is refused.
  const std::string e = error_of([&] { (void)merge_batch(d / "in"); });
  EXPECT_NE(e.find("no shard file"), std::string::npos) << e;
  fs::remove_all(d);
}

TEST(Batch, ABrokenObjectIsRecordedAndTheOthersFinish) {
  const fs::path d = fresh("broken");
  fs::copy_file(kBox, d / "good.glb");
  {
    const std::string bytes = read_text(kBox);
    write_text(d / "broken.glb", bytes.substr(0, bytes.size() / 3));
  }
  const BatchManifest m = read_batch_manifest(d);
  const fs::path out = d / "out";
  const BatchShardResult r = run_batch_shard(m, out, tiny_options(), {0, 1, "test"});
  EXPECT_EQ(r.done, 1);
  EXPECT_EQ(r.failed, 1);
  ASSERT_EQ(r.failures.size(), 1u);
  EXPECT_EQ(r.failures[0].asset, "broken");
  EXPECT_EQ(r.failures[0].stage, "load");
  EXPECT_NE(r.failures[0].message.find("broken.glb"), std::string::npos) << r.failures[0].message;
  const BenchmarkResult merged = merge_batch(out);
  EXPECT_EQ(merged.rows.size(), 1u);
  ASSERT_EQ(merged.failures.size(), 1u);
  EXPECT_EQ(merged.failures[0].asset, "broken");
  // A failed object is not done: the next run tries it again.
  const BatchShardResult again = run_batch_shard(m, out, tiny_options(), {0, 1, "test"});
  EXPECT_EQ(again.skipped, 1);
  EXPECT_EQ(again.failed, 1);
  // A time limit needs child processes.
  BatchOptions timed = tiny_options();
  timed.timeout_per_object_s = 5;
  const std::string e = error_of([&] { (void)run_batch_shard(m, out, timed, {0, 1, "test"}); });
  EXPECT_NE(e.find("child process"), std::string::npos) << e;
  fs::remove_all(d);
}

}  // namespace
}  // namespace e3d
