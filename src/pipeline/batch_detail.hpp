#pragma once
// Shared by the batch runner (pipeline/batch.cpp), one object's steps (batch_object.cpp), the
// records (batch_records.cpp) and benchmark.cpp; not part of the library's interface. The
// layout and the rules are in pipeline/batch.hpp.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/batch.hpp"
#include "pipeline/run_directory.hpp"

namespace e3d::batch_detail {

namespace fs = std::filesystem;

inline constexpr const char* kLq = "LQ";
inline constexpr const char* kHq = "HQ";

// The files of one object (batch.hpp).
struct ObjectPaths {
  fs::path dir, record, log, progress, lq, lq_info, lq_metrics;
  [[nodiscard]] fs::path variant_dir(const std::string& v) const { return dir / v; }
  [[nodiscard]] RunDirectory run(const std::string& v) const {
    return RunDirectory(dir / v / "run");
  }
  [[nodiscard]] fs::path refined(const std::string& v) const { return run(v).refined_model(); }
  [[nodiscard]] fs::path refine_info(const std::string& v) const { return dir / v / "refine.json"; }
  [[nodiscard]] fs::path metrics(const std::string& v) const { return dir / v / "metrics.json"; }
  [[nodiscard]] fs::path eval_dir(const std::string& v) const { return dir / v / "eval"; }
};
[[nodiscard]] ObjectPaths object_paths(const fs::path& out, const std::string& id);

// The variants of a run: options.variants, or the default ({full} for a batch, the paper's six
// with evaluation).
[[nodiscard]] std::vector<BenchmarkVariant> run_variants(const BatchOptions& options);

// One object's resolved settings: per variant, base config + the object's settings and prompt +
// the variant's overrides; and the hash they are recorded under.
struct ObjectPlan {
  BatchObject object;
  std::vector<BenchmarkVariant> variants;
  std::vector<RefineConfig> configs;  // per variant; empty when `error` is set
  std::string error;                  // the settings are invalid for this object (InputError)
  std::string settings_hash;
};
[[nodiscard]] ObjectPlan plan_object(const BatchObject& object, const BatchOptions& options);

// An object's completion record (OUT/assets/<id>/record.json).
struct ObjectRecord {
  std::string id;
  std::string path;
  std::string status;  // "ok", "failed", "incomplete"
  std::string version, input_hash, settings_hash;
  std::vector<BenchmarkRow> rows;
  std::vector<BenchmarkFailure> failures;
  std::vector<std::string> not_run, warnings;
  BenchmarkWork work;
  double seconds = 0.0;
};
void write_record(const fs::path& path, const ObjectRecord& record);
// nullopt when missing or not a record of this tool.
[[nodiscard]] std::optional<ObjectRecord> read_record(const fs::path& path);

// The record says the object is done with this input and these settings, and its outputs exist.
[[nodiscard]] bool is_done(const ObjectRecord& record, const ObjectPlan& plan,
                           const std::string& input_hash, const ObjectPaths& paths, bool evaluate);

// Runs what is missing of one object in this process and writes its record. `index` of `count`
// objects, for the progress callbacks. Never throws for the object's own failures (they are in
// the record); throws IoError when the record cannot be written.
ObjectRecord run_object(const ObjectPlan& plan, const fs::path& out, const BatchOptions& options,
                        const std::string& input_hash, const BenchmarkCallbacks& callbacks,
                        int index, int count);

// Where an object run is (its progress file; what a stopped child had reached).
struct ObjectProgress {
  std::string stage, variant, view;
  double fraction = 0.0;  // of this object
};
void write_progress(const fs::path& path, const ObjectProgress& progress);
[[nodiscard]] std::optional<ObjectProgress> read_progress(const fs::path& path);

// Small helpers.
void write_text(const fs::path& path, const std::string& text);  // atomically; IoError
[[nodiscard]] std::optional<nlohmann::json> read_json_file(const fs::path& path);
[[nodiscard]] std::string hash_text(const std::string& text);  // FNV-1a, 16 hex digits
[[nodiscard]] nlohmann::json eval_settings_json(const EvalOptions& eval);
[[nodiscard]] nlohmann::json degrade_settings_json(const DegradeOptions& degrade);
[[nodiscard]] nlohmann::json failure_json(const BenchmarkFailure& f);
[[nodiscard]] BenchmarkFailure failure_from_json(const nlohmann::json& j);
[[nodiscard]] nlohmann::json row_json(const BenchmarkRow& row);
[[nodiscard]] BenchmarkRow row_from_json(const nlohmann::json& j);
[[nodiscard]] nlohmann::json work_json(const BenchmarkWork& w);
[[nodiscard]] BenchmarkWork work_from_json(const nlohmann::json& j);
void add_work(BenchmarkWork& total, const BenchmarkWork& w);
// Checks the evaluation settings (InputError naming the option).
void check_eval_options(const EvalOptions& eval);

}  // namespace e3d::batch_detail
