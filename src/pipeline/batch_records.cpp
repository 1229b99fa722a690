// The records of `elevate3d batch` (pipeline/batch.hpp): an object's resolved settings and their
// hash, its completion record, its progress file, and the JSON of rows, failures and work.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>

#include "core/atomic_write.hpp"
#include "core/error.hpp"
#include "elevate3d/version.hpp"
#include "pipeline/batch_detail.hpp"
#include "pipeline/benchmark_detail.hpp"
#include "pipeline/run_state.hpp"

namespace e3d::batch_detail {
namespace {

using benchmark_detail::metrics_json;
using nlohmann::json;

double number_or_nan(const json& j) {
  return j.is_number() ? j.get<double>() : std::numeric_limits<double>::quiet_NaN();
}

std::string text(const json& j, const char* key) {
  return j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : std::string();
}

int integer(const json& j, const char* key) {
  return j.contains(key) && j[key].is_number_integer() ? j[key].get<int>() : 0;
}

std::vector<std::string> strings(const json& j, const char* key) {
  std::vector<std::string> out;
  if (!j.contains(key) || !j[key].is_array()) return out;
  for (const json& e : j[key]) {
    if (e.is_string()) out.push_back(e.get<std::string>());
  }
  return out;
}

}  // namespace

ObjectPaths object_paths(const fs::path& out, const std::string& id) {
  ObjectPaths p;
  p.dir = out / "assets" / id;
  p.record = p.dir / "record.json";
  p.log = p.dir / "log.txt";
  p.progress = p.dir / "progress.json";
  p.lq = p.dir / "lq.glb";
  p.lq_info = p.dir / "lq.json";
  p.lq_metrics = p.dir / kLq / "metrics.json";
  return p;
}

std::vector<BenchmarkVariant> run_variants(const BatchOptions& options) {
  if (!options.variants.empty()) return options.variants;
  if (!options.evaluate) return {benchmark_variant("full")};
  std::vector<BenchmarkVariant> v;
  for (const std::string& n : default_variant_names()) v.push_back(benchmark_variant(n));
  return v;
}

ObjectPlan plan_object(const BatchObject& object, const BatchOptions& options) {
  ObjectPlan plan;
  plan.object = object;
  plan.variants = run_variants(options);
  json settings{{"evaluate", options.evaluate}, {"variants", json::array()}};
  try {
    RefineConfig base = options.config;
    for (const std::string& o : object.overrides) apply_override(base, o);
    if (!object.prompt.empty()) base.run.prompt = object.prompt;
    for (const BenchmarkVariant& v : plan.variants) {
      plan.configs.push_back(variant_config(base, v, object.path));
      settings["variants"].push_back(
          {{"name", v.name}, {"config", config_fingerprint(plan.configs.back())}});
    }
  } catch (const InputError& e) {
    plan.configs.clear();
    plan.error = object.where + ": " + e.what();
  }
  if (options.evaluate) {
    settings["degrade"] = degrade_settings_json(options.degrade);
    settings["eval"] = eval_settings_json(options.eval);
  }
  plan.settings_hash = hash_text(settings.dump());
  return plan;
}

void write_record(const fs::path& path, const ObjectRecord& r) {
  json j{{"written_by", "elevate3d batch"},
         {"id", r.id},
         {"path", r.path},
         {"status", r.status},
         {"version", r.version},
         {"input_hash", r.input_hash},
         {"settings_hash", r.settings_hash},
         {"rows", json::array()},
         {"failures", json::array()},
         {"not_run", r.not_run},
         {"warnings", r.warnings},
         {"work", work_json(r.work)},
         {"seconds", r.seconds}};
  for (const BenchmarkRow& row : r.rows) j["rows"].push_back(row_json(row));
  for (const BenchmarkFailure& f : r.failures) j["failures"].push_back(failure_json(f));
  write_text(path, j.dump(2) + "\n");
}

std::optional<ObjectRecord> read_record(const fs::path& path) {
  const std::optional<json> j = read_json_file(path);
  if (!j || !j->is_object() || text(*j, "written_by") != "elevate3d batch") return std::nullopt;
  ObjectRecord r;
  r.id = text(*j, "id");
  r.path = text(*j, "path");
  r.status = text(*j, "status");
  r.version = text(*j, "version");
  r.input_hash = text(*j, "input_hash");
  r.settings_hash = text(*j, "settings_hash");
  if (j->contains("rows") && (*j)["rows"].is_array()) {
    for (const json& row : (*j)["rows"]) r.rows.push_back(row_from_json(row));
  }
  if (j->contains("failures") && (*j)["failures"].is_array()) {
    for (const json& f : (*j)["failures"]) r.failures.push_back(failure_from_json(f));
  }
  r.not_run = strings(*j, "not_run");
  r.warnings = strings(*j, "warnings");
  if (j->contains("work")) r.work = work_from_json((*j)["work"]);
  if (j->contains("seconds")) r.seconds = number_or_nan((*j)["seconds"]);
  return r;
}

bool is_done(const ObjectRecord& r, const ObjectPlan& plan, const std::string& input_hash,
             const ObjectPaths& paths, bool evaluate) {
  if (r.status != "ok" || r.version != kVersion || r.input_hash != input_hash ||
      r.settings_hash != plan.settings_hash) {
    return false;
  }
  std::error_code ec;
  if (evaluate && !fs::exists(paths.lq_metrics, ec)) return false;
  for (const BenchmarkVariant& v : plan.variants) {
    if (!fs::exists(paths.refined(v.name), ec)) return false;
    if (evaluate && !fs::exists(paths.metrics(v.name), ec)) return false;
  }
  return true;
}

void write_progress(const fs::path& path, const ObjectProgress& p) {
  write_text(
      path,
      json{{"stage", p.stage}, {"variant", p.variant}, {"view", p.view}, {"fraction", p.fraction}}
              .dump() +
          "\n");
}

std::optional<ObjectProgress> read_progress(const fs::path& path) {
  const std::optional<json> j = read_json_file(path);
  if (!j || !j->is_object()) return std::nullopt;
  ObjectProgress p;
  p.stage = text(*j, "stage");
  p.variant = text(*j, "variant");
  p.view = text(*j, "view");
  if (j->contains("fraction")) p.fraction = number_or_nan((*j)["fraction"]);
  if (!std::isfinite(p.fraction)) p.fraction = 0.0;
  return p;
}

void write_text(const fs::path& path, const std::string& t) {
  write_atomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    out << t;
    out.flush();
    if (!out) throw IoError("cannot write '" + path.string() + "'");
  });
}

std::optional<json> read_json_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  try {
    return json::parse(in);
  } catch (const json::exception&) {
    return std::nullopt;
  }
}

std::string hash_text(const std::string& t) {
  std::uint64_t h = 1469598103934665603ull;
  for (const char c : t) h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ull;
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

json eval_settings_json(const EvalOptions& e) {
  return {{"views", e.views},
          {"resolution", e.resolution},
          {"surface_samples", e.surface_samples},
          {"fscore_fraction", e.fscore_fraction},
          {"seed", e.seed},
          {"psnr_cap", e.psnr_cap}};
}

json degrade_settings_json(const DegradeOptions& d) {
  return {{"face_fraction", d.face_fraction}, {"blur_sigma", d.blur_sigma}};
}

json failure_json(const BenchmarkFailure& f) {
  return {{"asset", f.asset},
          {"model", f.model},
          {"stage", f.stage},
          {"message", f.message},
          {"view", f.view}};
}

BenchmarkFailure failure_from_json(const json& j) {
  return {text(j, "asset"), text(j, "model"), text(j, "stage"), text(j, "message"),
          text(j, "view")};
}

json row_json(const BenchmarkRow& row) {
  return {{"asset", row.asset},
          {"model", row.model},
          {"against", row.against},
          {"metrics", metrics_json(row.metrics)}};
}

BenchmarkRow row_from_json(const json& j) {
  BenchmarkRow row;
  row.asset = text(j, "asset");
  row.model = text(j, "model");
  row.against = text(j, "against");
  if (row.against.empty()) row.against = kHq;
  if (j.contains("metrics") && j["metrics"].is_object()) {
    for (const auto& [k, v] : j["metrics"].items()) row.metrics[k] = number_or_nan(v);
  }
  return row;
}

json work_json(const BenchmarkWork& w) {
  return {{"objects_skipped", w.objects_skipped},  {"degraded", w.degraded},
          {"degrade_skipped", w.degrade_skipped},  {"refined", w.refined},
          {"refine_skipped", w.refine_skipped},    {"evaluated", w.evaluated},
          {"evaluate_skipped", w.evaluate_skipped}};
}

BenchmarkWork work_from_json(const json& j) {
  BenchmarkWork w;
  if (!j.is_object()) return w;
  w.objects_skipped = integer(j, "objects_skipped");
  w.degraded = integer(j, "degraded");
  w.degrade_skipped = integer(j, "degrade_skipped");
  w.refined = integer(j, "refined");
  w.refine_skipped = integer(j, "refine_skipped");
  w.evaluated = integer(j, "evaluated");
  w.evaluate_skipped = integer(j, "evaluate_skipped");
  return w;
}

void add_work(BenchmarkWork& t, const BenchmarkWork& w) {
  t.objects_skipped += w.objects_skipped;
  t.degraded += w.degraded;
  t.degrade_skipped += w.degrade_skipped;
  t.refined += w.refined;
  t.refine_skipped += w.refine_skipped;
  t.evaluated += w.evaluated;
  t.evaluate_skipped += w.evaluate_skipped;
}

void check_eval_options(const EvalOptions& e) {
  if (e.views < 1) {
    throw InputError("benchmark: --views must be at least 1 (got " + std::to_string(e.views) + ")");
  }
  if (e.resolution < 16) {
    throw InputError("benchmark: --eval-resolution must be at least 16 (got " +
                     std::to_string(e.resolution) + "; BRISQUE and SSIM need 16 pixels)");
  }
  if (e.surface_samples < 100) {
    throw InputError("benchmark: --samples must be at least 100 (got " +
                     std::to_string(e.surface_samples) + ")");
  }
  (void)evaluation_views(e.views);  // throws InputError above its maximum
}

}  // namespace e3d::batch_detail
