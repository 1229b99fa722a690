// The shard runner and the merge of `elevate3d batch` (pipeline/batch.hpp).
#include "pipeline/batch.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include <spdlog/spdlog.h>

#include "core/error.hpp"
#include "elevate3d/version.hpp"
#include "pipeline/batch_detail.hpp"
#include "pipeline/child_process.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using namespace batch_detail;
using Clock = std::chrono::steady_clock;
using nlohmann::json;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string short_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

std::string shard_file_name(const BatchShard& s) {
  return std::to_string(s.index) + "-of-" + std::to_string(s.count) + ".json";
}

// The run's main settings, for the tables and the report.
std::map<std::string, std::string> settings_map(const BatchOptions& o) {
  std::map<std::string, std::string> s = {
      {"run.resolution", config_value(o.config, "run.resolution")},
      {"run.max_views", config_value(o.config, "run.max_views")},
      {"run.seed", config_value(o.config, "run.seed")},
      {"run.backend", config_value(o.config, "run.backend")},
  };
  if (o.evaluate) {
    s["degrade.faces"] = short_number(o.degrade.face_fraction);
    s["degrade.blur_sigma"] = short_number(o.degrade.blur_sigma);
    s["eval.views"] = std::to_string(o.eval.views);
    s["eval.resolution"] = std::to_string(o.eval.resolution);
    s["eval.samples"] = std::to_string(o.eval.surface_samples);
  }
  return s;
}

// OUT/shards/<i>-of-<N>.json: what the shard was given and where it is.
struct ShardFile {
  const BatchManifest& manifest;
  const BatchOptions& options;
  const BatchShard& shard;
  std::vector<BenchmarkVariant> variants;
  fs::path path;
  json objects = json::array();  // this shard's: id, status, input_hash, settings_hash
  BenchmarkWork work;
  double seconds = 0.0;
  bool finished = false;

  void write() const {
    json j{{"written_by", "elevate3d batch"},
           {"version", kVersion},
           {"shard", shard.index},
           {"count", shard.count},
           {"source", shard.source},
           {"manifest", manifest.source.string()},
           {"manifest_objects", json::array()},
           {"evaluate", options.evaluate},
           {"variants", json::array()},
           {"settings", settings_map(options)},
           {"objects", objects},
           {"work", work_json(work)},
           {"seconds", seconds},
           {"finished", finished}};
    for (const BatchObject& o : manifest.objects) {
      j["manifest_objects"].push_back({{"id", o.id}, {"path", o.path.string()}});
    }
    for (const BenchmarkVariant& v : variants) {
      j["variants"].push_back(
          {{"name", v.name}, {"overrides", v.overrides}, {"against_lq", v.against_lq}});
    }
    write_text(path, j.dump(2) + "\n");
  }
};

// The record of an object whose child process ended without writing a current one.
ObjectRecord stopped_record(const ObjectPlan& plan, const std::string& input_hash,
                            const ChildOutcome& outcome, const ObjectPaths& paths,
                            const BatchOptions& options) {
  ObjectRecord r;
  r.id = plan.object.id;
  r.path = plan.object.path.string();
  r.status = "failed";
  r.version = kVersion;
  r.input_hash = input_hash;
  r.settings_hash = plan.settings_hash;
  r.seconds = outcome.seconds;
  const ObjectProgress p = read_progress(paths.progress).value_or(ObjectProgress{});
  BenchmarkFailure f;
  f.asset = r.id;
  f.model = p.variant;
  f.view = p.view;
  const std::string at = p.stage.empty() ? "" : " during " + p.stage;
  if (outcome.timed_out) {
    f.stage = "timeout";
    char buf[96];
    std::snprintf(buf, sizeof buf, "exceeded the time limit of %g s per object",
                  options.timeout_per_object_s);
    f.message = std::string(buf) + at +
                " and was stopped (--timeout-per-object; its log: " + paths.log.string() + ")";
  } else {
    f.stage = "process";
    f.message = "its process ended (" + describe(outcome) + ")" + at +
                " without finishing; see its log " + paths.log.string();
  }
  r.failures.push_back(f);
  return r;
}

std::string failure_line(const BenchmarkFailure& f) {
  return f.asset + (f.model.empty() ? "" : " / " + f.model) + ": " + f.stage + " FAILED" +
         (f.view.empty() ? "" : " at " + f.view) + ": " + f.message;
}

}  // namespace

BatchShardResult run_batch_shard(const BatchManifest& manifest, const fs::path& out,
                                 const BatchOptions& options, const BatchShard& shard,
                                 const BenchmarkCallbacks& callbacks) {
  const auto t0 = Clock::now();
  const std::vector<BenchmarkVariant> variants = run_variants(options);
  // Every check that does not need the objects comes before any work.
  for (const BenchmarkVariant& v : variants) (void)variant_config(options.config, v);
  if (options.evaluate) check_eval_options(options.eval);
  if (options.timeout_per_object_s < 0.0 || !std::isfinite(options.timeout_per_object_s)) {
    throw InputError("batch: --timeout-per-object must be ≥ 0 seconds (0: no limit)");
  }
  if (options.timeout_per_object_s > 0.0 && options.child_command.empty()) {
    throw InputError(
        "batch: a time limit per object needs each object in a child process (child_command)");
  }
  try {
    fs::create_directories(out / "assets");
    fs::create_directories(out / "shards");
  } catch (const fs::filesystem_error& e) {
    throw IoError("batch: cannot create the output folder '" + out.string() +
                  "': " + e.code().message());
  }
  BatchShardResult result;
  result.shard = shard;
  ShardFile file{manifest,      options, shard, variants, out / "shards" / shard_file_name(shard),
                 json::array(), {},      0.0,   false};
  std::vector<const BatchObject*> mine;
  for (const BatchObject& o : manifest.objects) {
    if (shard_of(o.id, shard.count) == shard.index) {
      mine.push_back(&o);
      result.objects.push_back(o.id);
    }
  }
  std::vector<ObjectPlan> plans;
  std::vector<std::string> hashes;
  for (const BatchObject* o : mine) {
    plans.push_back(plan_object(*o, options));
    std::string h;
    try {
      h = input_fingerprint(o->path);
    } catch (const IoError& e) {
      plans.back().error = e.what();  // recorded as the object's failure below
    }
    hashes.push_back(h);
    file.objects.push_back({{"id", o->id},
                            {"status", "pending"},
                            {"input_hash", h},
                            {"settings_hash", plans.back().settings_hash}});
  }
  file.write();
  auto log = [&](const std::string& line) {
    spdlog::debug("batch: {}", line);
    if (callbacks.log) callbacks.log(line);
  };
  log("shard " + std::to_string(shard.index) + "/" + std::to_string(shard.count) + " (" +
      shard.source + "): " + std::to_string(mine.size()) + " of " +
      std::to_string(manifest.objects.size()) + " object(s)");

  const int n = static_cast<int>(mine.size());
  for (int k = 0; k < n; ++k) {
    const ObjectPlan& plan = plans[k];
    const std::string& id = plan.object.id;
    const ObjectPaths paths = object_paths(out, id);
    json& entry = file.objects[k];
    ObjectRecord record;
    const std::optional<ObjectRecord> old = read_record(paths.record);
    if (old && plan.error.empty() && is_done(*old, plan, hashes[k], paths, options.evaluate)) {
      ++result.skipped;
      ++result.work.objects_skipped;
      if (options.evaluate) {
        ++result.work.degrade_skipped;
        result.work.evaluate_skipped += 1 + static_cast<int>(plan.variants.size());
      }
      entry["status"] = "skipped";
      log(id + ": done, skipped (record.json matches its input and settings)");
      if (callbacks.progress) {
        BenchmarkProgress p;
        p.asset = k;
        p.assets = n;
        p.asset_name = id;
        p.variants = static_cast<int>(plan.variants.size());
        p.stage = "done";
        p.fraction = static_cast<double>(k + 1) / n;
        callbacks.progress(p);
      }
      file.write();
      continue;
    }
    fs::create_directories(paths.dir);
    if (!options.child_command.empty() && plan.error.empty()) {
      // A stale record must not pass for the child's.
      std::error_code ec;
      fs::remove(paths.record, ec);
      fs::remove(paths.progress, ec);
      std::vector<std::string> argv = options.child_command;
      argv.push_back("--object");
      argv.push_back(id);
      entry["status"] = "running";
      file.write();
      log(id + ": running (log: " + paths.log.string() + ")");
      const ChildOutcome outcome = run_child(argv, paths.log, options.timeout_per_object_s, [&] {
        if (!callbacks.progress) return;
        const std::optional<ObjectProgress> p = read_progress(paths.progress);
        if (!p) return;
        BenchmarkProgress bp;
        bp.asset = k;
        bp.assets = n;
        bp.asset_name = id;
        bp.variants = static_cast<int>(plan.variants.size());
        bp.variant_name = p->variant;
        for (std::size_t i = 0; i < plan.variants.size(); ++i) {
          if (plan.variants[i].name == p->variant) bp.variant = static_cast<int>(i);
        }
        bp.stage = p->stage;
        bp.fraction = (k + std::clamp(p->fraction, 0.0, 1.0)) / n;
        callbacks.progress(bp);
      });
      const std::optional<ObjectRecord> r = read_record(paths.record);
      if (r && !outcome.timed_out && r->input_hash == hashes[k] &&
          r->settings_hash == plan.settings_hash) {
        record = *r;
      } else {
        record = stopped_record(plan, hashes[k], outcome, paths, options);
        write_record(paths.record, record);
      }
      fs::remove(paths.progress, ec);
    } else {
      record = run_object(plan, out, options, hashes[k], callbacks, k, n);
    }
    entry["status"] = record.status;
    add_work(result.work, record.work);
    for (const BenchmarkFailure& f : record.failures) {
      result.failures.push_back(f);
      if (!options.child_command.empty()) log(failure_line(f));
    }
    if (record.status == "ok") {
      ++result.done;
      char buf[64];
      std::snprintf(buf, sizeof buf, ": done in %.1f s", record.seconds);
      log(id + buf);
    } else if (record.status == "incomplete") {
      ++result.incomplete;
    } else {
      ++result.failed;
    }
    file.work = result.work;
    file.seconds = seconds_since(t0);
    file.write();
  }
  result.seconds = seconds_since(t0);
  file.seconds = result.seconds;
  file.finished = true;
  file.write();
  return result;
}

bool run_batch_object(const BatchManifest& manifest, const std::string& id, const fs::path& out,
                      const BatchOptions& options, const BenchmarkCallbacks& callbacks) {
  const auto it = std::find_if(manifest.objects.begin(), manifest.objects.end(),
                               [&](const BatchObject& o) { return o.id == id; });
  if (it == manifest.objects.end()) {
    throw InputError("batch: --object '" + id + "' is not in the manifest '" +
                     manifest.source.string() + "'");
  }
  BatchOptions o = options;
  const ObjectPaths paths = object_paths(out, id);
  o.progress_file = paths.progress;
  ObjectPlan plan = plan_object(*it, o);
  std::string hash;
  try {
    hash = input_fingerprint(it->path);
  } catch (const IoError& e) {
    plan.error = e.what();
  }
  if (const auto old = read_record(paths.record);
      old && plan.error.empty() && is_done(*old, plan, hash, paths, o.evaluate)) {
    if (callbacks.log) callbacks.log(id + ": done, skipped (record.json matches)");
    return true;
  }
  fs::create_directories(paths.dir);
  return run_object(plan, out, o, hash, callbacks, 0, 1).status == "ok";
}

BenchmarkResult merge_batch(const fs::path& out) {
  struct Shard {
    json j;
    fs::file_time_type time;
  };
  std::vector<Shard> shards;
  std::error_code ec;
  if (fs::is_directory(out / "shards", ec)) {
    for (const fs::directory_entry& e : fs::directory_iterator(out / "shards", ec)) {
      if (e.path().extension() != ".json") continue;
      const std::optional<json> j = read_json_file(e.path());
      if (!j || !j->is_object() || j->value("written_by", "") != "elevate3d batch") continue;
      shards.push_back({*j, e.last_write_time(ec)});
    }
  }
  if (shards.empty()) {
    throw InputError("batch --merge: '" + out.string() +
                     "' holds no shard file (shards/*.json); is it the -o folder of a batch run?");
  }
  std::sort(shards.begin(), shards.end(),
            [](const Shard& a, const Shard& b) { return a.time > b.time; });
  const json& newest = shards.front().j;
  const int count = newest.value("count", 1);
  BenchmarkResult r;
  std::map<int, const json*> by_index;
  const auto field = [](const json& j, const char* key) {
    return j.contains(key) && j[key].is_array() ? j[key] : json::array();
  };
  for (const Shard& s : shards) {
    if (s.j.value("count", 0) != count ||
        field(s.j, "manifest_objects") != field(newest, "manifest_objects")) {
      r.warnings.push_back("ignored an older shard file of another run (shard " +
                           std::to_string(s.j.value("shard", 0)) + " of " +
                           std::to_string(s.j.value("count", 0)) + ")");
      continue;
    }
    by_index.emplace(s.j.value("shard", 0), &s.j);
  }
  const bool evaluate = newest.value("evaluate", false);
  r.evaluate = evaluate;
  for (const json& v : field(newest, "variants")) {
    r.variants.push_back({v.value("name", ""), v.value("overrides", std::vector<std::string>{}),
                          v.value("against_lq", false)});
  }
  if (evaluate) r.models.push_back(kLq);
  for (const BenchmarkVariant& v : r.variants) r.models.push_back(v.name);
  if (evaluate) r.models.push_back(kHq);
  r.settings = newest.value("settings", std::map<std::string, std::string>{});
  for (const auto& [index, j] : by_index) {
    add_work(r.work, work_from_json(j->value("work", json::object())));
    r.seconds_total += j->value("seconds", 0.0);
  }
  for (const json& o : field(newest, "manifest_objects")) {
    const std::string id = o.value("id", "");
    r.assets.push_back({id, o.value("path", "")});
    const int s = shard_of(id, count);
    const auto shard = by_index.find(s);
    const std::string which = "shard " + std::to_string(s) + " of " + std::to_string(count);
    if (shard == by_index.end()) {
      r.not_run.push_back(id + ": not started (" + which + " has not run)");
      continue;
    }
    const json listed = field(*shard->second, "objects");  // `expected` points into it
    const json* expected = nullptr;
    for (const json& e : listed) {
      if (e.value("id", "") == id) expected = &e;
    }
    const std::optional<ObjectRecord> rec = read_record(object_paths(out, id).record);
    if (!rec || expected == nullptr || rec->input_hash != expected->value("input_hash", "") ||
        rec->settings_hash != expected->value("settings_hash", "")) {
      r.not_run.push_back(id + ": not finished (" + which + ")");
      continue;
    }
    r.rows.insert(r.rows.end(), rec->rows.begin(), rec->rows.end());
    r.failures.insert(r.failures.end(), rec->failures.begin(), rec->failures.end());
    r.not_run.insert(r.not_run.end(), rec->not_run.begin(), rec->not_run.end());
    r.warnings.insert(r.warnings.end(), rec->warnings.begin(), rec->warnings.end());
  }
  add_gap_closed(r.rows);
  r.summary = aggregate_rows(r.rows, r.models);
  for (const BenchmarkRow& row : r.rows) {
    const auto it = row.metrics.find("seconds");
    if (row.model != kLq && it != row.metrics.end() && std::isfinite(it->second)) {
      r.seconds_refine += it->second;
    }
  }
  return r;
}

void write_result_tables(const BenchmarkResult& result, const fs::path& out,
                         const std::string& stem) {
  write_text(out / (stem + ".md"), benchmark_markdown(result));
  write_text(out / (stem + ".json"), benchmark_json(result));
  write_text(out / (stem + ".csv"), benchmark_csv(result));
}

}  // namespace e3d
