// One object of `elevate3d batch` in this process (pipeline/batch.hpp): with evaluation, degrade
// it, refine the degraded copy with each variant and evaluate against the object; without, refine
// the object itself. Every step is skipped when its output exists with the fingerprints of its
// inputs; failures are recorded, never thrown.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <limits>
#include <map>
#include <memory>

#include <spdlog/spdlog.h>

#include "core/error.hpp"
#include "elevate3d/version.hpp"
#include "io/mesh_io.hpp"
#include "pipeline/batch_detail.hpp"
#include "pipeline/benchmark_detail.hpp"
#include "pipeline/refine.hpp"
#include "pipeline/run_state.hpp"

namespace e3d::batch_detail {
namespace {

using Clock = std::chrono::steady_clock;
using benchmark_detail::metrics_json;
using nlohmann::json;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

double number_or_nan(const json& j) { return j.is_number() ? j.get<double>() : kNaN; }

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

// A metrics file (written last for a model, so that its existence means complete) holds what it
// was computed from: the evaluation settings and the fingerprints of the reference and the model.
struct StoredMetrics {
  std::map<std::string, double> metrics;
  double hq_brisque = kNaN;  // kept with the LQ's metrics, for the HQ reference row
};

struct MetricsKey {
  json eval;
  std::string reference, model;  // fingerprints
};

void write_metrics_file(const fs::path& path, const std::string& asset, const std::string& model,
                        const StoredMetrics& s, const MetricsKey& key) {
  fs::create_directories(path.parent_path());
  const json j{{"asset", asset},
               {"model", model},
               {"metrics", metrics_json(s.metrics)},
               {"hq_brisque", benchmark_detail::number_or_null(s.hq_brisque)},
               {"eval", key.eval},
               {"inputs", {{"reference", key.reference}, {"model", key.model}}}};
  write_text(path, j.dump(2) + "\n");
}

std::optional<StoredMetrics> read_metrics_file(const fs::path& path, const MetricsKey& key) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return std::nullopt;
  const std::optional<json> j = read_json_file(path);
  if (!j || !j->is_object() || !j->contains("metrics") || !(*j)["metrics"].is_object()) {
    spdlog::warn("batch: '{}' is not a metrics file of this tool; evaluating again", path.string());
    return std::nullopt;
  }
  const json inputs{{"reference", key.reference}, {"model", key.model}};
  if (!j->contains("eval") || (*j)["eval"] != key.eval || !j->contains("inputs") ||
      (*j)["inputs"] != inputs) {
    spdlog::info("batch: '{}' was evaluated with other settings or models; evaluating again",
                 path.string());
    return std::nullopt;
  }
  StoredMetrics s;
  for (const auto& [k, v] : (*j)["metrics"].items()) s.metrics[k] = number_or_nan(v);
  if (j->contains("hq_brisque")) s.hq_brisque = number_or_nan((*j)["hq_brisque"]);
  return s;
}

std::string view_text(int order, const ViewAngles& a) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "view %d (yaw %g, pitch %g)", order + 1, a.yaw_deg, a.pitch_deg);
  return buf;
}

class ObjectRun {
 public:
  ObjectRun(const ObjectPlan& plan, const fs::path& out, const BatchOptions& options,
            std::string input_hash, const BenchmarkCallbacks& callbacks, int index, int count)
      : plan_(plan),
        id_(plan.object.id),
        paths_(object_paths(out, plan.object.id)),
        options_(options),
        callbacks_(callbacks) {
    record_.id = id_;
    record_.path = plan.object.path.string();
    record_.version = kVersion;
    record_.input_hash = std::move(input_hash);
    record_.settings_hash = plan.settings_hash;
    progress_.asset = index;
    progress_.assets = count;
    progress_.asset_name = id_;
    progress_.variants = static_cast<int>(plan.variants.size());
  }

  ObjectRecord run() {
    const auto t0 = Clock::now();
    fs::create_directories(paths_.dir);
    report("degrade", 0);
    if (!plan_.error.empty()) {
      fail("", "settings", plan_.error);
    } else if (steps()) {
      report("done", units_total());
    }
    record_.seconds = seconds_since(t0);
    record_.status =
        !record_.failures.empty() ? "failed" : (record_.not_run.empty() ? "ok" : "incomplete");
    write_record(paths_.record, record_);
    return record_;
  }

 private:
  // The steps; false when the object failed before its end.
  bool steps() {
    if (options_.evaluate) {
      if (!ensure_lq()) return false;
      refine_input_ = paths_.lq;
      refine_input_hash_ = input_fingerprint(paths_.lq);
    } else {
      refine_input_ = plan_.object.path;
      refine_input_hash_ = record_.input_hash;
      // A file that does not load is the object's failure at "load" (as with evaluation), not
      // one refine failure per variant.
      bool all_current = true;
      for (std::size_t i = 0; i < plan_.variants.size(); ++i) all_current &= refine_is_current(i);
      if (!all_current) {
        try {
          (void)hq();
        } catch (const std::exception& e) {
          fail("", "load", e.what());
          return false;
        }
      }
    }
    std::map<std::string, StoredMetrics> stored;
    if (options_.evaluate) {
      if (auto s = read_metrics_file(paths_.lq_metrics, lq_key())) stored[kLq] = *s;
    }
    std::vector<std::string> to_evaluate;
    for (std::size_t i = 0; i < plan_.variants.size(); ++i) {
      const BenchmarkVariant& v = plan_.variants[i];
      if (options_.evaluate) {
        if (auto s = read_metrics_file(paths_.metrics(v.name), variant_key(i))) {
          stored[v.name] = *s;  // evaluated already: its refine is not needed either
          continue;
        }
      }
      if (!ensure_refined(i)) continue;
      if (options_.evaluate) {
        to_evaluate.push_back(v.name);
      } else {
        record_.rows.push_back({id_, v.name, {{"seconds", refine_seconds(v.name)}}, kHq});
      }
    }
    if (options_.evaluate) {
      report("evaluate", 1 + 4 * progress_.variants);
      evaluate(stored, to_evaluate);
    }
    return true;
  }

  int units_total() const { return 2 + 4 * progress_.variants; }

  // `units` of this object's 2 + 4 × variants done (see BenchmarkProgress::fraction).
  void report(const std::string& stage, int units) {
    const double f = static_cast<double>(units) / units_total();
    if (!options_.progress_file.empty()) {
      try {
        write_progress(options_.progress_file, {stage, progress_.variant_name, view_, f});
      } catch (const std::exception&) {
        // Progress is for display and for a stopped child's record; the run goes on without.
      }
    }
    if (!callbacks_.progress) return;
    progress_.stage = stage;
    progress_.fraction = (progress_.asset + f) / std::max(1, progress_.assets);
    callbacks_.progress(progress_);
  }

  void log(const std::string& model, const std::string& message) const {
    const std::string line = id_ + (model.empty() ? "" : " / " + model) + ": " + message;
    spdlog::debug("batch: {}", line);
    if (callbacks_.log) callbacks_.log(line);
  }

  void fail(const std::string& model, const std::string& stage, const std::string& message,
            const std::string& view = {}) {
    record_.failures.push_back({id_, model, stage, message, view});
    log(model, stage + " FAILED" + (view.empty() ? "" : " at " + view) + ": " + message);
  }

  const Mesh& hq() {
    if (!hq_) {
      log("", "loading " + plan_.object.path.string());
      hq_ = std::make_unique<Mesh>(read_mesh(plan_.object.path, nullptr, options_.read));
    }
    return *hq_;
  }

  // The mesh the variants refine: the degraded copy, or the object itself.
  const Mesh& refine_input() {
    if (!options_.evaluate) return hq();
    if (!lq_) lq_ = std::make_unique<Mesh>(read_mesh(paths_.lq, nullptr, options_.read));
    return *lq_;
  }
  const Mesh& lq() { return refine_input(); }

  MetricsKey lq_key() const {
    return {eval_settings_json(options_.eval), record_.input_hash, refine_input_hash_};
  }
  // The refine a variant's metrics were computed from: its config and input.
  std::string refine_id(std::size_t i) const {
    return config_fingerprint(plan_.configs[i]) + "/" + refine_input_hash_;
  }
  MetricsKey variant_key(std::size_t i) const {
    const bool vs_lq = plan_.variants[i].against_lq;
    return {eval_settings_json(options_.eval), vs_lq ? refine_input_hash_ : record_.input_hash,
            refine_id(i)};
  }

  bool ensure_lq() {
    const json info{{"input", record_.input_hash},
                    {"degrade", degrade_settings_json(options_.degrade)}};
    std::error_code ec;
    const std::optional<json> stored = read_json_file(paths_.lq_info);
    if (fs::exists(paths_.lq, ec) && stored && *stored == info) {
      ++record_.work.degrade_skipped;
      log("", "degrade skipped (lq.glb exists)");
      return true;
    }
    try {
      (void)hq();
    } catch (const std::exception& e) {
      fail("", "load", e.what());
      return false;
    }
    try {
      DegradeReport report;
      const Mesh degraded = degrade(hq(), options_.degrade, &report);
      write_mesh(paths_.lq, degraded);
      write_text(paths_.lq_info, info.dump(2) + "\n");
      ++record_.work.degraded;
      log("", "degraded: faces " + std::to_string(report.faces_before) + " -> " +
                  std::to_string(report.faces_after) + ", " +
                  std::to_string(report.textures_blurred) + " texture(s) blurred");
      return true;
    } catch (const std::exception& e) {
      fail("", "degrade", e.what());
      return false;
    }
  }

  bool refine_is_current(std::size_t i) const {
    const std::string& name = plan_.variants[i].name;
    std::error_code ec;
    if (!fs::exists(paths_.refined(name), ec)) return false;
    const std::optional<json> j = read_json_file(paths_.refine_info(name));
    return j && j->is_object() && j->value("config", "") == config_fingerprint(plan_.configs[i]) &&
           j->value("input", "") == refine_input_hash_;
  }

  bool ensure_refined(std::size_t i) {
    const BenchmarkVariant& v = plan_.variants[i];
    progress_.variant = static_cast<int>(i);
    progress_.variant_name = v.name;
    const int units = 1 + 4 * progress_.variant;
    view_.clear();
    report("refine", units);
    if (refine_is_current(i)) {
      ++record_.work.refine_skipped;
      log(v.name, "refine skipped (run/refined.glb exists)");
      return true;
    }
    if (!options_.refine_missing) {
      record_.not_run.push_back(id_ + " / " + v.name);
      log(v.name, "not refined yet (refining is off): left out of the tables");
      return false;
    }
    try {
      const fs::path run_dir = paths_.run(v.name).root();
      fs::create_directories(paths_.variant_dir(v.name));
      RefineCallbacks cb;
      cb.view_started = [&](int order, const PlannedView& pv) {
        view_ = view_text(order, pv.angles);
        report("refine: " + view_, units);
      };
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
      ro.input_name = refine_input_.string();
      // A run directory without a current refined.glb is an interrupted refine (or one made
      // from another input or config): it resumes after its last finished view (the same result
      // as an uninterrupted run); a refused resume starts the refine over.
      std::error_code ec;
      ro.resume = fs::exists(run_dir, ec) && !fs::is_empty(run_dir, ec);
      RefineResult r;
      if (ro.resume) {
        log(v.name, "resuming the interrupted refine");
        try {
          r = refine_mesh(refine_input(), plan_.configs[i], run_dir, cb, ro);
        } catch (const InputError& e) {
          log(v.name, std::string("cannot resume (") + e.what() + "); refining from the start");
          fs::remove_all(run_dir);
          ro.resume = false;
        }
      }
      if (!ro.resume) {
        log(v.name, "refining");
        r = refine_mesh(refine_input(), plan_.configs[i], run_dir, cb, ro);
      }
      const json info{{"seconds", r.seconds_total},
                      {"views", r.views.size()},
                      {"overrides", v.overrides},
                      {"config", config_fingerprint(plan_.configs[i])},
                      {"input", refine_input_hash_}};
      write_text(paths_.refine_info(v.name), info.dump(2) + "\n");
      ++record_.work.refined;
      char buf[64];
      std::snprintf(buf, sizeof buf, "refined in %.1f s", r.seconds_total);
      log(v.name, buf);
      return true;
    } catch (const std::exception& e) {
      fail(v.name, "refine", e.what(), view_);
      return false;
    }
  }

  double refine_seconds(const std::string& variant) const {
    const std::optional<json> j = read_json_file(paths_.refine_info(variant));
    if (!j || !j->is_object() || !j->contains("seconds")) return kNaN;
    return number_or_nan((*j)["seconds"]);
  }

  std::size_t variant_index(const std::string& name) const {
    for (std::size_t i = 0; i < plan_.variants.size(); ++i) {
      if (plan_.variants[i].name == name) return i;
    }
    return 0;
  }

  // Evaluates `models` in one call (the HQ renders and samples are shared); when that fails,
  // one model at a time, so that one bad model does not take the others with it.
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
        out.emplace(m.name, evaluate_models(hq(), {m}, options_.eval));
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
    record_.work.evaluate_skipped += static_cast<int>(stored.size());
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
    for (const BenchmarkVariant& v : plan_.variants) {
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
        if (is_lq) {
          write_metrics_file(paths_.lq_metrics, id_, m.name, s, lq_key());
        } else {
          write_metrics_file(paths_.metrics(m.name), id_, m.name, s,
                             variant_key(variant_index(m.name)));
        }
        stored[m.name] = s;
        ++record_.work.evaluated;
        log(m.name, "evaluated");
      } catch (const std::exception& e) {
        fail(m.name, "evaluate", e.what());
      }
    }

    // Rows in table order: LQ, the variants, then the HQ reference (BRISQUE only).
    double hq_brisque = kNaN;
    if (const auto it = stored.find(kLq); it != stored.end()) {
      record_.rows.push_back({id_, kLq, it->second.metrics});
      hq_brisque = it->second.hq_brisque;
    }
    for (const BenchmarkVariant& v : plan_.variants) {
      if (const auto it = stored.find(v.name); it != stored.end()) {
        record_.rows.push_back({id_, v.name, it->second.metrics, v.against_lq ? kLq : kHq});
        if (!std::isfinite(hq_brisque) && !v.against_lq) hq_brisque = it->second.hq_brisque;
      }
    }
    if (std::isfinite(hq_brisque)) record_.rows.push_back({id_, kHq, {{"brisque", hq_brisque}}});
  }

  // The identity variant's evaluation: its model against the LQ it was given (a faithful loop
  // returns it: PSNR and Chamfer to the input), written like the others.
  void evaluate_against_lq(std::map<std::string, StoredMetrics>& stored,
                           const std::vector<std::string>& names) {
    for (const std::string& name : names) {
      try {
        const EvalModel model{name, read_mesh(paths_.refined(name), nullptr, options_.read),
                              refine_seconds(name)};
        log(name, "evaluating against LQ (the input it was given)");
        const EvalReport report = evaluate_models(lq(), {model}, options_.eval);
        if (options_.write_eval_reports) {
          write_eval_report(report, lq(), {model}, paths_.eval_dir(name));
        }
        StoredMetrics s;
        s.metrics = metrics_map(report.models.front());
        write_metrics_file(paths_.metrics(name), id_, name, s, variant_key(variant_index(name)));
        stored[name] = s;
        ++record_.work.evaluated;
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

  const ObjectPlan& plan_;
  std::string id_;
  ObjectPaths paths_;
  const BatchOptions& options_;
  const BenchmarkCallbacks& callbacks_;
  ObjectRecord record_;
  fs::path refine_input_;
  std::string refine_input_hash_;
  std::unique_ptr<Mesh> hq_;
  std::unique_ptr<Mesh> lq_;
  BenchmarkProgress progress_;
  std::string view_;  // the view the running refine has reached
};

}  // namespace

ObjectRecord run_object(const ObjectPlan& plan, const fs::path& out, const BatchOptions& options,
                        const std::string& input_hash, const BenchmarkCallbacks& callbacks,
                        int index, int count) {
  return ObjectRun(plan, out, options, input_hash, callbacks, index, count).run();
}

}  // namespace e3d::batch_detail
