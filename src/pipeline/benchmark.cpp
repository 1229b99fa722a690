#include "pipeline/benchmark.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <fstream>
#include <limits>
#include <memory>
#include <optional>
#include <sstream>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "core/atomic_write.hpp"
#include "core/error.hpp"
#include "io/mesh_io.hpp"
#include "pipeline/benchmark_detail.hpp"
#include "pipeline/refine.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using benchmark_detail::lookup;
using benchmark_detail::metrics_json;
using benchmark_detail::number_or_null;
using nlohmann::json;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr const char* kLq = "LQ";
constexpr const char* kHq = "HQ";

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// The inverse of benchmark_detail::number_or_null: null (or any non-number) reads as NaN.
double number_or_nan(const json& j) { return j.is_number() ? j.get<double>() : kNaN; }

void write_text(const fs::path& path, const std::string& text) {
  write_atomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    out << text;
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

std::map<std::string, double> metrics_map(const ModelMetrics& m) {
  return {{"psnr", m.psnr},
          {"texture_mse", m.texture_mse},
          {"ssim", m.ssim},
          {"brisque", m.brisque},
          {"rapsd_gap", m.rapsd_gap},
          {"chamfer_l2", m.chamfer_l2},
          {"chamfer_l1", m.chamfer_l1},
          {"normal_consistency", m.normal_consistency},
          {"fscore", m.fscore},
          {"precision", m.precision},
          {"recall", m.recall},
          {"normal_angle_deg", m.normal_angle_deg},
          {"box_iou", m.box_iou},
          {"seconds", m.seconds}};
}

std::map<std::string, double> metrics_from_json(const json& j) {
  std::map<std::string, double> m;
  for (const auto& [k, v] : j.items()) m[k] = number_or_nan(v);
  return m;
}

// Per-model metrics file: written last for a model (after its eval report), so that its
// existence means the evaluation of that model is complete.
struct StoredMetrics {
  std::map<std::string, double> metrics;
  double hq_brisque = kNaN;  // kept with the LQ's metrics, for the HQ reference row
};

// The evaluation settings that change the numbers; metrics made with others are redone.
json eval_settings_json(const EvalOptions& e) {
  return {{"views", e.views},
          {"resolution", e.resolution},
          {"surface_samples", e.surface_samples},
          {"fscore_fraction", e.fscore_fraction},
          {"seed", e.seed},
          {"psnr_cap", e.psnr_cap}};
}

void write_metrics_file(const fs::path& path, const std::string& asset, const std::string& model,
                        const StoredMetrics& s, const EvalOptions& eval) {
  json j{{"asset", asset},
         {"model", model},
         {"metrics", metrics_json(s.metrics)},
         {"hq_brisque", number_or_null(s.hq_brisque)},
         {"eval", eval_settings_json(eval)}};
  write_text(path, j.dump(2) + "\n");
}

std::optional<StoredMetrics> read_metrics_file(const fs::path& path, const EvalOptions& eval) {
  if (!fs::exists(path)) return std::nullopt;
  const std::optional<json> j = read_json_file(path);
  if (!j || !j->is_object() || !j->contains("metrics") || !(*j)["metrics"].is_object()) {
    spdlog::warn("benchmark: '{}' is not a metrics file of this tool; evaluating again",
                 path.string());
    return std::nullopt;
  }
  if (!j->contains("eval") || (*j)["eval"] != eval_settings_json(eval)) {
    spdlog::info("benchmark: '{}' was evaluated with other settings; evaluating again",
                 path.string());
    return std::nullopt;
  }
  StoredMetrics s;
  s.metrics = metrics_from_json((*j)["metrics"]);
  if (j->contains("hq_brisque")) s.hq_brisque = number_or_nan((*j)["hq_brisque"]);
  return s;
}

// The paths of one asset's outputs (layout in benchmark.hpp).
struct AssetPaths {
  fs::path dir, lq, lq_metrics;
  fs::path variant_dir(const std::string& v) const { return dir / v; }
  fs::path run_dir(const std::string& v) const { return dir / v / "run"; }
  fs::path refined(const std::string& v) const { return dir / v / "run" / "refined.glb"; }
  fs::path refine_info(const std::string& v) const { return dir / v / "refine.json"; }
  fs::path metrics(const std::string& v) const { return dir / v / "metrics.json"; }
  fs::path eval_dir(const std::string& v) const { return dir / v / "eval"; }
};

AssetPaths asset_paths(const fs::path& out_dir, const BenchmarkAsset& a) {
  AssetPaths p;
  p.dir = out_dir / "assets" / a.name;
  p.lq = p.dir / "lq.glb";
  p.lq_metrics = p.dir / kLq / "metrics.json";
  return p;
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

// One asset's run: loads lazily (HQ only when degrading or evaluating), records failures.
class AssetRun {
 public:
  AssetRun(const BenchmarkAsset& asset, const fs::path& out_dir, const BenchmarkOptions& options,
           const std::vector<BenchmarkVariant>& variants, const BenchmarkCallbacks& callbacks,
           BenchmarkResult& result)
      : asset_(asset),
        paths_(asset_paths(out_dir, asset)),
        options_(options),
        variants_(variants),
        callbacks_(callbacks),
        result_(result) {}

  void run(int index, int count) {
    progress_.asset = index;
    progress_.assets = count;
    progress_.asset_name = asset_.name;
    progress_.variants = static_cast<int>(variants_.size());
    report("degrade", 0);
    if (!ensure_lq()) return;
    std::map<std::string, StoredMetrics> stored;
    if (auto s = read_metrics_file(paths_.lq_metrics, options_.eval)) stored[kLq] = *s;
    std::vector<std::string> to_evaluate;
    for (const BenchmarkVariant& v : variants_) {
      if (auto s = read_metrics_file(paths_.metrics(v.name), options_.eval)) {
        stored[v.name] = *s;  // evaluated already: its refine is not needed either
      } else if (ensure_refined(v)) {
        to_evaluate.push_back(v.name);
      }
    }
    report("evaluate", 1 + 4 * progress_.variants);
    evaluate(stored, to_evaluate);
    report("done", 2 + 4 * progress_.variants);
  }

 private:
  // `units` of this asset's 2 + 4 × variants done (see BenchmarkProgress::fraction).
  void report(const std::string& stage, int units) {
    if (!callbacks_.progress) return;
    progress_.stage = stage;
    const double per_asset = 2.0 + 4.0 * progress_.variants;
    progress_.fraction = (progress_.asset + units / per_asset) / std::max(1, progress_.assets);
    callbacks_.progress(progress_);
  }

  void log(const std::string& model, const std::string& message) const {
    const std::string line = asset_.name + (model.empty() ? "" : " / " + model) + ": " + message;
    spdlog::debug("benchmark: {}", line);
    if (callbacks_.log) callbacks_.log(line);
  }

  void fail(const std::string& model, const std::string& stage, const std::string& message) {
    result_.failures.push_back({asset_.name, model, stage, message});
    log(model, stage + " FAILED: " + message);
  }

  const Mesh& hq() {
    if (!hq_) {
      log("", "loading " + asset_.path.string());
      hq_ = std::make_unique<Mesh>(read_mesh(asset_.path, nullptr, options_.read));
    }
    return *hq_;
  }

  const Mesh& lq() {
    if (!lq_) lq_ = std::make_unique<Mesh>(read_mesh(paths_.lq, nullptr, options_.read));
    return *lq_;
  }

  bool ensure_lq() {
    if (fs::exists(paths_.lq)) {
      ++result_.work.degrade_skipped;
      log("", "degrade skipped (" + paths_.lq.filename().string() + " exists)");
      return true;
    }
    try {
      (void)hq();
    } catch (const std::exception& e) {
      fail("", "load", e.what());
      return false;
    }
    try {
      fs::create_directories(paths_.dir);
      DegradeReport report;
      const Mesh degraded = degrade(hq(), options_.degrade, &report);
      write_mesh(paths_.lq, degraded);
      ++result_.work.degraded;
      log("", "degraded: faces " + std::to_string(report.faces_before) + " -> " +
                  std::to_string(report.faces_after) + ", " +
                  std::to_string(report.textures_blurred) + " texture(s) blurred");
      return true;
    } catch (const std::exception& e) {
      fail("", "degrade", e.what());
      return false;
    }
  }

  bool ensure_refined(const BenchmarkVariant& v) {
    progress_.variant = static_cast<int>(&v - variants_.data());  // v is an element of variants_
    progress_.variant_name = v.name;
    const int units = 1 + 4 * progress_.variant;
    report("refine", units);
    if (fs::exists(paths_.refined(v.name))) {
      ++result_.work.refine_skipped;
      log(v.name, "refine skipped (run/refined.glb exists)");
      warn_if_config_changed(v);
      return true;
    }
    if (!options_.refine_missing) {
      result_.not_run.push_back(asset_.name + " / " + v.name);
      log(v.name, "not refined yet (refining is off): left out of the tables");
      return false;
    }
    try {
      const RefineConfig config = variant_config(options_.config, v, asset_.path);
      const fs::path run_dir = paths_.run_dir(v.name);
      fs::create_directories(paths_.variant_dir(v.name));
      RefineCallbacks cb;
      cb.view_finished = [&](const RefineViewRecord& r) {
        double s = 0.0;
        for (const auto& [stage, t] : r.seconds) s += t;
        char buf[128];
        std::snprintf(buf, sizeof buf, "view %d %s (score %.3f, %.1f s)", r.order + 1,
                      to_string(r.type), r.score, s);
        log(v.name, buf);
        report("refine: view " + std::to_string(r.order + 1) + " done", units);
      };
      RefineOptions ro;
      ro.input_name = paths_.lq.string();
      // A run directory without refined.glb is an interrupted refine: it resumes after its last
      // finished view (same result as an uninterrupted run). A refused resume (the settings
      // changed since) starts that refine over.
      ro.resume = fs::exists(run_dir) && !fs::is_empty(run_dir);
      RefineResult r;
      if (ro.resume) {
        log(v.name, "resuming the interrupted refine");
        try {
          r = refine_mesh(lq(), config, run_dir, cb, ro);
        } catch (const InputError& e) {
          log(v.name, std::string("cannot resume (") + e.what() + "); refining from the start");
          fs::remove_all(run_dir);
          ro.resume = false;
        }
      }
      if (!ro.resume) {
        log(v.name, "refining");
        r = refine_mesh(lq(), config, run_dir, cb, ro);
      }
      const json info{
          {"seconds", r.seconds_total}, {"views", r.views.size()}, {"overrides", v.overrides}};
      write_text(paths_.refine_info(v.name), info.dump(2) + "\n");
      ++result_.work.refined;
      char buf[64];
      std::snprintf(buf, sizeof buf, "refined in %.1f s", r.seconds_total);
      log(v.name, buf);
      return true;
    } catch (const std::exception& e) {
      fail(v.name, "refine", e.what());
      return false;
    }
  }

  // A finished refine is kept even when the settings changed since (it may have cost hours);
  // the difference is reported so that the table is not read as made with the new settings.
  void warn_if_config_changed(const BenchmarkVariant& v) {
    std::ifstream in(paths_.run_dir(v.name) / "config.yaml", std::ios::binary);
    if (!in) return;
    std::ostringstream text;
    text << in.rdbuf();
    try {
      if (text.str() == config_to_yaml(variant_config(options_.config, v, asset_.path))) return;
    } catch (const std::exception&) {
      return;  // an invalid combination fails the variant elsewhere
    }
    const std::string msg = asset_.name + " / " + v.name +
                            ": refined.glb was made with other settings than this run's (see " +
                            (paths_.run_dir(v.name) / "config.yaml").string() +
                            "); delete that variant's folder to refine it again";
    result_.warnings.push_back(msg);
    spdlog::warn("benchmark: {}", msg);
    if (callbacks_.log) callbacks_.log(msg);
  }

  double refine_seconds(const std::string& variant) const {
    const std::optional<json> j = read_json_file(paths_.refine_info(variant));
    if (!j || !j->is_object() || !j->contains("seconds")) return kNaN;
    return number_or_nan((*j)["seconds"]);
  }

  // Evaluates `models` in one call (the HQ renders and samples are shared); when that fails,
  // one model at a time, so that one bad model does not take the others with it. Returns the
  // report per model name, absent for the models that failed.
  std::map<std::string, EvalReport> evaluate_batch(const std::vector<EvalModel>& models) {
    std::map<std::string, EvalReport> out;
    if (models.empty()) return out;
    try {
      const EvalReport report = evaluate_models(hq(), models, options_.eval);
      for (const ModelMetrics& m : report.models) {
        EvalReport one = report;
        one.models = {m};
        out.emplace(m.name, std::move(one));
      }
      return out;
    } catch (const std::exception& e) {
      if (models.size() == 1) {
        fail(models[0].name, "evaluate", e.what());
        return out;
      }
      log("", std::string("evaluating together failed (") + e.what() +
                  "); evaluating one model at a time");
    }
    for (const EvalModel& m : models) {
      try {
        EvalReport r = evaluate_models(hq(), {m}, options_.eval);
        out.emplace(m.name, std::move(r));
      } catch (const std::exception& e) {
        fail(m.name, "evaluate", e.what());
      }
    }
    return out;
  }

  // `stored`: the metrics read back (LQ and variants); `variants`: the refined variants without
  // metrics.
  void evaluate(std::map<std::string, StoredMetrics> stored,
                const std::vector<std::string>& variants) {
    std::vector<std::string> pending;
    if (stored.count(kLq) == 0) pending.push_back(kLq);
    for (const std::string& v : variants) pending.push_back(v);
    result_.work.evaluate_skipped += static_cast<int>(stored.size());
    for (const auto& [name, s] : stored) {
      (void)s;
      log(name, "evaluate skipped (metrics.json exists)");
    }

    if (!pending.empty()) {
      try {
        (void)hq();
        (void)lq();
      } catch (const std::exception& e) {
        for (const std::string& name : pending) fail(name, "evaluate", e.what());
        pending.clear();
      }
    }
    // Variants measured against their own input (identity) are evaluated with the LQ as the
    // reference, in a call of their own.
    std::vector<std::string> against_lq;
    for (const BenchmarkVariant& v : variants_) {
      const auto it = std::find(pending.begin(), pending.end(), v.name);
      if (v.against_lq && it != pending.end()) {
        against_lq.push_back(v.name);
        pending.erase(it);
      }
    }
    evaluate_against_lq(stored, against_lq);
    std::vector<EvalModel> models;
    // The eval reports show LQ beside each variant, so LQ joins the call whenever a report is
    // written (its metrics are the same however often it is evaluated: the views and surface
    // samples are seeded).
    const bool need_lq = std::find(pending.begin(), pending.end(), kLq) != pending.end() ||
                         (options_.write_eval_reports && !pending.empty());
    if (need_lq) models.push_back({kLq, lq(), kNaN});
    for (const std::string& name : pending) {
      if (name == kLq) continue;
      try {
        models.push_back(
            {name, read_mesh(paths_.refined(name), nullptr, options_.read), refine_seconds(name)});
      } catch (const std::exception& e) {
        fail(name, "evaluate", e.what());
      }
    }
    if (!models.empty()) {
      log("", "evaluating " + std::to_string(models.size()) + " model(s) against HQ");
    }
    const std::map<std::string, EvalReport> reports = evaluate_batch(models);
    for (const EvalModel& m : models) {
      const auto it = reports.find(m.name);
      if (it == reports.end()) continue;
      const bool is_lq = m.name == kLq;
      if (is_lq && stored.count(kLq) != 0) continue;  // evaluated for the reports only
      try {
        if (!is_lq && options_.write_eval_reports) write_report(m, it->second, reports);
        StoredMetrics s;
        s.metrics = metrics_map(it->second.models.front());
        s.hq_brisque = it->second.hq_brisque;
        fs::create_directories((is_lq ? paths_.lq_metrics : paths_.metrics(m.name)).parent_path());
        write_metrics_file(is_lq ? paths_.lq_metrics : paths_.metrics(m.name), asset_.name, m.name,
                           s, options_.eval);
        stored[m.name] = s;
        ++result_.work.evaluated;
        log(m.name, "evaluated");
      } catch (const std::exception& e) {
        fail(m.name, "evaluate", e.what());
      }
    }

    // Rows in table order: LQ, the variants, then the HQ reference (BRISQUE only).
    double hq_brisque = kNaN;
    if (const auto it = stored.find(kLq); it != stored.end()) {
      result_.rows.push_back({asset_.name, kLq, it->second.metrics});
      hq_brisque = it->second.hq_brisque;
    }
    for (const BenchmarkVariant& v : variants_) {
      if (const auto it = stored.find(v.name); it != stored.end()) {
        result_.rows.push_back({asset_.name, v.name, it->second.metrics, v.against_lq ? kLq : kHq});
        if (!std::isfinite(hq_brisque) && !v.against_lq) hq_brisque = it->second.hq_brisque;
      }
    }
    if (std::isfinite(hq_brisque)) {
      result_.rows.push_back({asset_.name, kHq, {{"brisque", hq_brisque}}});
    }
  }

  // The identity variant's evaluation: its model against the LQ it was given (a faithful loop
  // returns it: PSNR and Chamfer to the input), written like the others.
  void evaluate_against_lq(std::map<std::string, StoredMetrics>& stored,
                           const std::vector<std::string>& names) {
    for (const std::string& name : names) {
      try {
        const EvalModel model{name, read_mesh(paths_.refined(name)), refine_seconds(name)};
        log(name, "evaluating against LQ (the input it was given)");
        const EvalReport report = evaluate_models(lq(), {model}, options_.eval);
        if (options_.write_eval_reports) {
          write_eval_report(report, lq(), {model}, paths_.eval_dir(name));
        }
        StoredMetrics s;
        s.metrics = metrics_map(report.models.front());
        fs::create_directories(paths_.metrics(name).parent_path());
        write_metrics_file(paths_.metrics(name), asset_.name, name, s, options_.eval);
        stored[name] = s;
        ++result_.work.evaluated;
        log(name, "evaluated against LQ");
      } catch (const std::exception& e) {
        fail(name, "evaluate", e.what());
      }
    }
  }

  // <variant>/eval/: LQ and this variant against HQ, in eval's own report format.
  void write_report(const EvalModel& model, const EvalReport& own,
                    const std::map<std::string, EvalReport>& reports) {
    EvalReport r = own;
    std::vector<EvalModel> shown;
    if (const auto lq_it = reports.find(kLq); lq_it != reports.end()) {
      r.models = {lq_it->second.models.front(), own.models.front()};
      shown.push_back({kLq, lq(), kNaN});
    }
    shown.push_back(model);
    write_eval_report(r, hq(), shown, paths_.eval_dir(model.name));
  }

  const BenchmarkAsset& asset_;
  AssetPaths paths_;
  const BenchmarkOptions& options_;
  const std::vector<BenchmarkVariant>& variants_;
  const BenchmarkCallbacks& callbacks_;
  BenchmarkResult& result_;
  std::unique_ptr<Mesh> hq_;
  std::unique_ptr<Mesh> lq_;
  BenchmarkProgress progress_;
};

std::string short_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace

void write_benchmark_tables(const BenchmarkResult& result, const fs::path& out_dir) {
  write_text(out_dir / "benchmark.md", benchmark_markdown(result));
  write_text(out_dir / "benchmark.json", benchmark_json(result));
}

BenchmarkResult run_benchmark(const fs::path& assets_dir, const fs::path& out_dir,
                              const BenchmarkOptions& options,
                              const BenchmarkCallbacks& callbacks) {
  const auto t0 = Clock::now();
  BenchmarkResult result;
  result.variants = options.variants;
  if (result.variants.empty()) {
    for (const std::string& n : default_variant_names()) {
      result.variants.push_back(benchmark_variant(n));
    }
  }
  // Every check that does not need the assets comes before any work.
  for (const BenchmarkVariant& v : result.variants) (void)variant_config(options.config, v);
  check_eval_options(options.eval);
  result.assets = find_benchmark_assets(assets_dir, out_dir);
  try {
    fs::create_directories(out_dir / "assets");
  } catch (const fs::filesystem_error& e) {
    throw IoError("benchmark: cannot create the output folder '" + out_dir.string() +
                  "': " + e.code().message());
  }

  result.models.push_back(kLq);
  for (const BenchmarkVariant& v : result.variants) result.models.push_back(v.name);
  result.models.push_back(kHq);
  result.settings = {
      {"run.resolution", config_value(options.config, "run.resolution")},
      {"run.max_views", config_value(options.config, "run.max_views")},
      {"run.seed", config_value(options.config, "run.seed")},
      {"run.backend", config_value(options.config, "run.backend")},
      {"degrade.faces", short_number(options.degrade.face_fraction)},
      {"degrade.blur_sigma", short_number(options.degrade.blur_sigma)},
      {"eval.views", std::to_string(options.eval.views)},
      {"eval.resolution", std::to_string(options.eval.resolution)},
      {"eval.samples", std::to_string(options.eval.surface_samples)},
  };

  for (std::size_t i = 0; i < result.assets.size(); ++i) {
    AssetRun(result.assets[i], out_dir, options, result.variants, callbacks, result)
        .run(static_cast<int>(i), static_cast<int>(result.assets.size()));
  }
  add_gap_closed(result.rows);
  result.summary = aggregate_rows(result.rows, result.models);
  result.seconds_refine = 0.0;
  for (const BenchmarkRow& row : result.rows) {
    const double s = lookup(row.metrics, "seconds");
    if (row.model != kLq && std::isfinite(s)) result.seconds_refine += s;
  }
  result.seconds_total = seconds_since(t0);
  write_benchmark_tables(result, out_dir);
  return result;
}

}  // namespace e3d
