#include "pipeline/benchmark.hpp"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <fstream>
#include <limits>
#include <memory>
#include <optional>
#include <set>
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

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return {};
  const auto e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

std::string valid_variants_text() {
  std::string s;
  for (const std::string& n : default_variant_names()) s += (s.empty() ? "" : ", ") + n;
  return s + " (sdedit-S takes any strength S in (0, 1])";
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

std::string folder_safe(std::string s) {
  for (char& c : s) {
    const bool ok =
        std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '-' || c == '_' || c == '.';
    if (!ok) c = '_';
  }
  return s;
}

bool is_model_file(const fs::path& p) {
  const std::string ext = lower(p.extension().string());
  return ext == ".obj" || ext == ".gltf" || ext == ".glb" || ext == ".ply";
}

bool is_under(const fs::path& p, const fs::path& root) {
  if (root.empty()) return false;
  std::error_code ec;
  const fs::path a = fs::weakly_canonical(p, ec);
  if (ec) return false;
  const fs::path b = fs::weakly_canonical(root, ec);
  if (ec) return false;
  auto ia = a.begin();
  for (auto ib = b.begin(); ib != b.end(); ++ib, ++ia) {
    if (ib->empty()) continue;  // a trailing separator
    if (ia == a.end() || *ia != *ib) return false;
  }
  return true;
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

  void run() {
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
    evaluate(stored, to_evaluate);
  }

 private:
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
      const RefineConfig config = variant_config(options_.config, v);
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
      if (text.str() == config_to_yaml(variant_config(options_.config, v))) return;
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
        result_.rows.push_back({asset_.name, v.name, it->second.metrics});
        if (!std::isfinite(hq_brisque)) hq_brisque = it->second.hq_brisque;
      }
    }
    if (std::isfinite(hq_brisque)) {
      result_.rows.push_back({asset_.name, kHq, {{"brisque", hq_brisque}}});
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
};

std::string short_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace

const std::vector<std::string>& default_variant_names() {
  static const std::vector<std::string> names{"full",       "texture-only", "geometry-only",
                                              "sdedit-0.4", "sdedit-0.8",   "nc-sdedit"};
  return names;
}

BenchmarkVariant benchmark_variant(const std::string& name) {
  if (name == "full") return {name, {}};
  if (name == "texture-only") return {name, {"run.texture_only=true"}};
  if (name == "geometry-only") return {name, {"run.geometry_only=true"}};
  if (name == "nc-sdedit") return {name, {"run.method=nc-sdedit"}};
  const std::string prefix = "sdedit-";
  if (name.rfind(prefix, 0) == 0) {
    const std::string s = name.substr(prefix.size());
    double strength = kNaN;
    std::size_t used = 0;
    try {
      strength = std::stod(s, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == s.size() && !s.empty() && std::isfinite(strength) && strength > 0.0 &&
        strength <= 1.0) {
      return {name, {"run.method=sdedit", "sampler.strength=" + s}};
    }
    throw InputError("benchmark: variant '" + name + "': the SDEdit strength '" + s +
                     "' must be a number in (0, 1], e.g. sdedit-0.4");
  }
  throw InputError("benchmark: unknown variant '" + name +
                   "'; valid variants: " + valid_variants_text());
}

std::vector<BenchmarkVariant> parse_variants(const std::string& list) {
  std::vector<BenchmarkVariant> out;
  std::set<std::string> seen;
  std::stringstream ss(list);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const std::string name = trim(item);
    if (name.empty()) continue;
    if (!seen.insert(name).second) {
      throw InputError("benchmark: variant '" + name + "' is listed twice in --variants");
    }
    out.push_back(benchmark_variant(name));
  }
  if (out.empty()) {
    throw InputError("benchmark: --variants names no variant; valid variants: " +
                     valid_variants_text());
  }
  return out;
}

RefineConfig variant_config(const RefineConfig& base, const BenchmarkVariant& variant) {
  RefineConfig c = base;
  for (const std::string& o : variant.overrides) apply_override(c, o);
  try {
    validate_config(c);
  } catch (const InputError& e) {
    throw InputError("benchmark: variant '" + variant.name +
                     "' with the given settings: " + e.what());
  }
  return c;
}

std::vector<BenchmarkAsset> find_benchmark_assets(const fs::path& dir, const fs::path& exclude) {
  if (!fs::exists(dir)) {
    throw InputError("benchmark: the assets folder '" + dir.string() + "' does not exist");
  }
  if (!fs::is_directory(dir)) {
    throw InputError("benchmark: '" + dir.string() +
                     "' is not a folder; give a folder of model files (" +
                     supported_mesh_extensions() + ")");
  }
  std::vector<fs::path> files;
  auto scan = [&](const fs::path& d, bool descend) {
    std::vector<fs::path> entries;
    try {
      for (const fs::directory_entry& e : fs::directory_iterator(d)) entries.push_back(e.path());
    } catch (const fs::filesystem_error& e) {
      throw InputError("benchmark: cannot list the folder '" + d.string() +
                       "': " + e.code().message());
    }
    std::sort(entries.begin(), entries.end());
    std::vector<fs::path> subdirs;
    for (const fs::path& p : entries) {
      if (is_under(p, exclude)) continue;
      std::error_code ec;
      if (fs::is_regular_file(p, ec) && is_model_file(p)) {
        files.push_back(p);
      } else if (descend && fs::is_directory(p, ec)) {
        subdirs.push_back(p);
      }
    }
    return subdirs;
  };
  for (const fs::path& sub : scan(dir, true)) scan(sub, false);
  if (files.empty()) {
    throw InputError("benchmark: no model file (" + std::string(supported_mesh_extensions()) +
                     ") in '" + dir.string() + "' or its subfolders");
  }
  std::sort(files.begin(), files.end());

  // Names: the stem; where stems collide, the subfolder and then the extension are added.
  auto stem_of = [](const fs::path& p) { return folder_safe(p.stem().string()); };
  auto with_folder = [&](const fs::path& p) {
    const fs::path rel = p.lexically_relative(dir);
    return rel.has_parent_path() && rel.parent_path() != "."
               ? folder_safe(rel.parent_path().string()) + "-" + stem_of(p)
               : stem_of(p);
  };
  std::map<std::string, int> stems, folders;
  for (const fs::path& p : files) {
    ++stems[stem_of(p)];
    ++folders[with_folder(p)];
  }
  std::vector<BenchmarkAsset> assets;
  for (const fs::path& p : files) {
    std::string name = stem_of(p);
    if (stems[name] > 1) {
      name = with_folder(p);
      if (folders[name] > 1) name += "-" + folder_safe(lower(p.extension().string().substr(1)));
    }
    if (name == "." || name == "..") name = "asset";
    assets.push_back({name, p});
  }
  return assets;
}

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

  for (const BenchmarkAsset& asset : result.assets) {
    AssetRun(asset, out_dir, options, result.variants, callbacks, result).run();
  }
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
