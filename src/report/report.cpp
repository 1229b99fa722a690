#include "report/report.hpp"

#include <algorithm>
#include <cctype>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "core/atomic_write.hpp"
#include "core/error.hpp"
#include "pipeline/run_directory.hpp"
#include "pipeline/run_state.hpp"
#include "report/embed.hpp"
#include "report/page.hpp"
#include "report/tables.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using report::ModelScript;
using report::Page;
using report::ViewerSlot;

constexpr const char* kWrittenBy = "elevate3d report";

json read_json(const fs::path& file) {
  try {
    return json::parse(read_file(file));
  } catch (const json::exception& e) {
    throw InputError("report: '" + file.string() + "' is damaged (" + e.what() + ")");
  }
}

bool is_file(const fs::path& p) {
  std::error_code ec;
  return !p.empty() && fs::is_regular_file(p, ec);
}

// A model file as one of the other commands recorded it: absolute, or relative to the current
// folder, or to `base` (the folder that recorded it). Empty when none exists.
fs::path locate(const std::string& recorded, const fs::path& base) {
  if (recorded.empty()) return {};
  const fs::path p(recorded);
  if (is_file(p)) return fs::absolute(p);
  if (p.is_relative() && is_file(base / p)) return fs::absolute(base / p);
  return {};
}

// A model for a viewer: the file, or why there is none.
struct ModelRef {
  fs::path file;
  std::string missing;
};

ModelRef model_ref(const fs::path& given, const std::string& recorded, const fs::path& base,
                   const std::string& what_records, const std::string& option) {
  if (!given.empty()) {
    if (!is_file(given))
      throw InputError("report: " + option + " '" + given.string() + "' does not exist");
    return {fs::absolute(given), ""};
  }
  if (const fs::path p = locate(recorded, base); !p.empty()) return {p, ""};
  if (!recorded.empty()) {
    return {
        {},
        what_records + " names '" + recorded + "', which is not there; give " + option + " MODEL"};
  }
  return {{}, "not recorded in " + what_records + "; give " + option + " MODEL"};
}

// What a page is made of, before the files are written.
struct PageInputs {
  std::string title;
  std::string nav_html;
  ModelRef degraded, refined, original;
  std::string degraded_label = "degraded", original_label = "original";
  // Where the model scripts go (relative to the report root); shared ones are written once.
  fs::path degraded_script = "models/degraded.js", refined_script = "models/refined.js",
           original_script = "models/original.js";
  fs::path run_dir;             // empty: no strips
  std::optional<json> metrics;  // an eval metrics.json
  fs::path eval_dir;            // its folder (contact sheet)
  std::string metrics_html;     // used instead of metrics' table when set (benchmark rows)
  std::vector<std::string> missing;
};

class ReportWriter {
 public:
  ReportWriter(fs::path root, const ReportOptions& options, ReportSummary& summary)
      : root_(std::move(root)), options_(options), summary_(summary) {}

  // Writes `page_dir`/index.html (page_dir relative to the report root) and its files.
  void write_page(const fs::path& page_dir, PageInputs in) {
    const fs::path dir = root_ / page_dir;
    fs::create_directories(dir);
    Page page;
    page.title = in.title;
    page.nav_html = in.nav_html;
    page.root = relative_url(root_, dir);
    std::optional<Bounds> frame;
    const auto slot = [&](const char* key, const std::string& label, const ModelRef& m,
                          const fs::path& script) {
      ViewerSlot v{key, label, "", m.file.string(), m.missing};
      if (m.file.empty()) {
        in.missing.push_back(label + " model: " + m.missing);
        return v;
      }
      const ModelScript& s = script_for(m.file, root_ / script, key);
      v.script = relative_url(root_ / script, dir);
      v.source = fmt::format("{} ({} faces)", m.file.string(), s.faces);
      if (!frame) frame = s.bounds;
      return v;
    };
    // The original frames the cameras when there is one, then the degraded model.
    ViewerSlot original = slot("original", in.original_label, in.original, in.original_script);
    ViewerSlot degraded = slot("degraded", in.degraded_label, in.degraded, in.degraded_script);
    ViewerSlot refined = slot("refined", "refined", in.refined, in.refined_script);
    page.viewers = {degraded, refined, original};
    if (frame) {
      page.center = frame->center();
      page.radius = std::max(1e-6f, 0.5f * frame->diagonal());
    }
    if (!in.run_dir.empty()) {
      page.has_run = true;
      page.strips = report::write_view_strips(in.run_dir, dir);
      for (const report::ViewStrip& s : page.strips) summary_.views += s.images.empty() ? 0 : 1;
    }
    if (in.metrics) {
      page.metrics_html = report::eval_metrics_table(*in.metrics);
      page.plot_html = report::rapsd_plot_svg(*in.metrics);
      for (const char* name : {"contact_sheet.png", "rapsd.png"}) {
        if (!is_file(in.eval_dir / name)) continue;
        fs::create_directories(dir / "eval");
        fs::copy_file(in.eval_dir / name, dir / "eval" / name,
                      fs::copy_options::overwrite_existing);
        page.eval_images.push_back({std::string("eval ") + name, std::string("eval/") + name});
      }
    }
    if (!in.metrics_html.empty()) page.metrics_html = in.metrics_html + page.metrics_html;
    if (!in.metrics && in.metrics_html.empty()) {
      in.missing.push_back("metrics: no evaluation; run `elevate3d eval` and give --eval DIR");
    }
    page.missing = in.missing;
    for (const std::string& m : in.missing) {
      summary_.missing.push_back((page_dir.empty() ? "" : page_dir.generic_string() + ": ") + m);
    }
    write(dir / "index.html", report::page_html(page));
    ++summary_.pages;
  }

  // A page of tables only (the benchmark's index).
  void write_index(const std::string& title, const std::string& body,
                   const std::vector<std::string>& missing) {
    Page page;
    page.title = title;
    page.metrics_html = body;
    page.missing = missing;
    for (const std::string& m : missing) summary_.missing.push_back(m);
    write(root_ / "index.html", report::page_html(page));
    ++summary_.pages;
  }

  void write(const fs::path& file, const std::string& text) {
    write_file_atomically(file, std::span<const char>(text.data(), text.size()));
  }

 private:
  static std::string relative_url(const fs::path& target, const fs::path& from_dir) {
    std::string s = target.lexically_relative(from_dir).generic_string();
    if (s == ".") return "";
    return target == from_dir ? "" : (fs::is_directory(target) ? s + "/" : s);
  }

  const ModelScript& script_for(const fs::path& model, const fs::path& script,
                                const std::string& key) {
    const auto it = scripts_.find(script);
    if (it != scripts_.end()) return it->second;
    spdlog::info("report: embedding {}", model.string());
    ++summary_.models;
    return scripts_
        .emplace(script,
                 report::write_model_script(model, script, key, options_.viewer_texture_size))
        .first->second;
  }

  fs::path root_;
  const ReportOptions& options_;
  ReportSummary& summary_;
  std::map<fs::path, ModelScript> scripts_;
};

// An eval folder's recorded inputs (inputs.json, written by `elevate3d eval`).
json eval_inputs(const fs::path& eval_dir) {
  return is_file(eval_dir / "inputs.json") ? read_json(eval_dir / "inputs.json") : json::object();
}

std::string recorded(const json& j, const char* key) {
  return j.is_object() && j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : "";
}

// The run directory of a refined model (RunDirectory::of_refined_model); empty when none.
fs::path run_dir_of(const fs::path& refined) {
  const std::optional<RunDirectory> run = RunDirectory::of_refined_model(refined);
  return run ? run->root() : fs::path();
}

void add_eval(PageInputs& in, const fs::path& eval_dir, const ReportOptions& options) {
  const json inputs = eval_inputs(eval_dir);
  in.metrics = read_json(eval_dir / "metrics.json");
  in.eval_dir = eval_dir;
  const std::string what = (eval_dir / "inputs.json").string();
  in.original = model_ref(options.original, recorded(inputs, "hq"), eval_dir, what, "--original");
}

PageInputs run_inputs(const fs::path& run_dir, const ReportOptions& options) {
  PageInputs in;
  in.title =
      options.title.empty() ? "elevate3d report: " + run_dir.filename().string() : options.title;
  in.run_dir = run_dir;
  const RunDirectory dir(run_dir);
  // Read leniently, as JSON: the page shows what it can of a run, and the strips
  // (report::write_view_strips) refuse a damaged checkpoint.
  const json run = read_json(dir.run_json());
  std::string input;
  if (run.contains("input") && run["input"].is_object()) input = recorded(run["input"], "name");
  in.degraded = model_ref(options.degraded, input, run_dir.parent_path(), dir.run_json().string(),
                          "--degraded");
  std::size_t views = 0;
  if (is_file(dir.checkpoint())) {
    const json c = read_json(dir.checkpoint());
    views = c.contains("views") && c["views"].is_array() ? c["views"].size() : 0;
  }
  const bool finished = is_file(dir.refined_model());
  if (!finished && views == 0 && options.refined.empty()) {
    throw InputError("report: the refine in '" + run_dir.string() +
                     "' has not finished any view yet (no checkpoint.json lists one, no "
                     "refined.glb): nothing to report; let it run, or resume it with `elevate3d "
                     "refine INPUT -o OUT --run-dir " +
                     run_dir.string() + " --resume`");
  }
  if (!options.refined.empty()) {
    in.refined = model_ref(options.refined, "", {}, "", "--refined");
  } else if (finished) {
    in.refined = {fs::absolute(dir.refined_model()), ""};
  } else {
    in.refined.missing = fmt::format(
        "the refine has not finished ({} view(s) done, no refined.glb); `elevate3d refine "
        "INPUT -o OUT --run-dir {} --resume` continues it",
        views, run_dir.string());
  }
  if (!options.eval_dir.empty()) {
    if (!is_file(options.eval_dir / "metrics.json")) {
      throw InputError("report: --eval '" + options.eval_dir.string() +
                       "' has no metrics.json (give the -o folder of `elevate3d eval`)");
    }
    add_eval(in, options.eval_dir, options);
  } else {
    in.original = model_ref(options.original, "", {}, "the run directory", "--original");
  }
  return in;
}

PageInputs eval_page_inputs(const fs::path& eval_dir, const ReportOptions& options) {
  PageInputs in;
  in.title =
      options.title.empty() ? "elevate3d report: " + eval_dir.filename().string() : options.title;
  add_eval(in, eval_dir, options);
  const json inputs = eval_inputs(eval_dir);
  const std::string what = (eval_dir / "inputs.json").string();
  in.degraded = model_ref(options.degraded, recorded(inputs, "lq"), eval_dir, what, "--degraded");
  in.refined = model_ref(options.refined, recorded(inputs, "refined"), eval_dir, what, "--refined");
  in.run_dir = options.run_dir.empty() ? run_dir_of(in.refined.file) : options.run_dir;
  if (in.run_dir.empty()) {
    in.missing.push_back("views: no run directory of the refined model found; give --run-dir DIR");
  }
  return in;
}

std::string folder_url(const std::string& name) {
  // Asset and variant names are folder-safe (pipeline/benchmark.hpp); only spaces and the like
  // need escaping in a URL.
  std::string out;
  for (const unsigned char c : name) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.') {
      out += static_cast<char>(c);
    } else {
      out += fmt::format("%{:02X}", c);
    }
  }
  return out;
}

// The tables of a benchmark folder, or of a merged batch (`elevate3d batch --merge`, the same
// format).
fs::path tables_file(const fs::path& dir) {
  return is_file(dir / "benchmark.json") ? dir / "benchmark.json" : dir / "batch.json";
}

void write_benchmark(ReportWriter& writer, const fs::path& dir, const ReportOptions& options) {
  const fs::path tables = tables_file(dir);
  const json bench = read_json(tables);
  // A batch without evaluation refined the objects themselves: the object is the degraded
  // viewer's model, and there is no original.
  const bool evaluated = !bench.contains("evaluate") || bench["evaluate"] != false;
  std::vector<std::string> variants;
  if (bench.contains("variants") && bench["variants"].is_array()) {
    for (const json& v : bench["variants"]) variants.push_back(recorded(v, "name"));
  }
  const auto page_url = [&](const std::string& asset, const std::string& model) -> std::string {
    if (std::find(variants.begin(), variants.end(), model) == variants.end()) return "";
    return "assets/" + folder_url(asset) + "/" + folder_url(model) + "/index.html";
  };
  std::vector<std::string> missing;
  const fs::path assets = dir / "assets";
  if (bench.contains("assets") && bench["assets"].is_array()) {
    for (const json& a : bench["assets"]) {
      const std::string name = recorded(a, "name");
      if (name.empty()) continue;
      for (const std::string& v : variants) {
        const fs::path vdir = assets / name / v;
        std::error_code ec;
        if (!fs::is_directory(vdir, ec)) {
          missing.push_back(name + " / " + v + ": not run (no folder " + vdir.string() + ")");
          continue;
        }
        PageInputs in;
        in.title = name + " · " + v;
        in.nav_html = "<a href=\"../../../index.html\">← benchmark</a> " + name + ":";
        for (const std::string& other : variants) {
          in.nav_html += other == v ? " <strong>" + report::escape_html(other) + "</strong>"
                                    : " <a href=\"../" + folder_url(other) + "/index.html\">" +
                                          report::escape_html(other) + "</a>";
        }
        in.degraded_label = evaluated ? "LQ (degraded)" : "input";
        in.original_label = "HQ (original)";
        const fs::path models = fs::path("assets") / name / "models";
        in.degraded_script = models / "lq.js";
        in.original_script = models / "hq.js";
        in.refined_script = fs::path("assets") / name / v / "models" / "refined.js";
        if (!evaluated) {
          in.degraded = model_ref({}, recorded(a, "path"), dir.parent_path(), tables.string(),
                                  "the object's file");
          in.original.missing = "a batch without --evaluate has no original to compare with";
        } else if (is_file(assets / name / "lq.glb")) {
          in.degraded = {fs::absolute(assets / name / "lq.glb"), ""};
        } else {
          in.degraded.missing = "no lq.glb: the benchmark did not degrade this asset";
        }
        if (evaluated) {
          in.original = model_ref({}, recorded(a, "path"), dir.parent_path(), tables.string(),
                                  "the asset file");
        }
        const RunDirectory run(vdir / "run");
        in.run_dir = run.is_run() ? run.root() : fs::path();
        if (is_file(run.refined_model())) {
          in.refined = {fs::absolute(run.refined_model()), ""};
        } else {
          in.refined.missing = "this variant's refine has not finished (no run/refined.glb)";
        }
        in.metrics_html = report::benchmark_rows_table(bench, nullptr, name);
        if (is_file(vdir / "eval" / "metrics.json")) {
          const json m = read_json(vdir / "eval" / "metrics.json");
          in.metrics_html += report::rapsd_plot_svg(m);
        }
        writer.write_page(fs::path("assets") / name / v, std::move(in));
      }
    }
  }
  if (bench.contains("failures") && bench["failures"].is_array()) {
    for (const json& f : bench["failures"]) {
      missing.push_back("failed: " + recorded(f, "asset") + " " + recorded(f, "model") + " (" +
                        recorded(f, "stage") + "): " + recorded(f, "message"));
    }
  }
  const std::string title =
      options.title.empty() ? "elevate3d benchmark: " + dir.filename().string() : options.title;
  writer.write_index(title,
                     "<h2>Summary (mean ± std over assets)</h2>\n" +
                         report::benchmark_summary_table(bench) + "<h2>Per asset and model</h2>\n" +
                         report::benchmark_rows_table(bench, page_url),
                     missing);
}

// `out` may be replaced only when it is new, empty, or an earlier report.
void check_output(const fs::path& dir, const fs::path& out) {
  const fs::path d = fs::weakly_canonical(fs::absolute(dir));
  const fs::path o = fs::weakly_canonical(fs::absolute(out));
  const auto [mismatch, rest] = std::mismatch(o.begin(), o.end(), d.begin(), d.end());
  if (mismatch == o.end()) {
    throw InputError("report: -o '" + out.string() +
                     "' is the folder to report on or contains "
                     "it; choose another output folder");
  }
  std::error_code ec;
  if (!fs::exists(out, ec)) return;
  if (!fs::is_directory(out, ec)) {
    throw InputError("report: -o '" + out.string() + "' is a file; the report is a folder");
  }
  if (fs::is_empty(out, ec)) return;
  if (is_file(out / "report.json")) {
    const json j = read_json(out / "report.json");
    if (recorded(j, "written_by") == kWrittenBy) return;
  }
  throw InputError("report: -o '" + out.string() +
                   "' exists and is not an earlier report (it "
                   "has no report.json of elevate3d report); choose a new folder");
}

}  // namespace

const char* to_string(ReportSource source) {
  switch (source) {
    case ReportSource::kRefineRun:
      return "refine run";
    case ReportSource::kEval:
      return "eval";
    case ReportSource::kBenchmark:
      return "benchmark";
  }
  return "?";
}

ReportSource detect_report_source(const fs::path& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) throw InputError("report: '" + dir.string() + "' does not exist");
  if (!fs::is_directory(dir, ec)) {
    throw InputError("report: '" + dir.string() +
                     "' is not a folder; give a refine run "
                     "directory, an eval folder or a benchmark folder");
  }
  if (is_file(dir / "benchmark.json") || is_file(dir / "batch.json")) {
    return ReportSource::kBenchmark;
  }
  if (RunDirectory(dir).is_run()) return ReportSource::kRefineRun;
  if (is_file(dir / "metrics.json")) {
    const json m = read_json(dir / "metrics.json");
    if (m.is_object() && m.contains("models") && m["models"].is_array()) return ReportSource::kEval;
  }
  throw InputError(
      "report: '" + dir.string() +
      "' is none of what report reads: a refine run "
      "directory (with run.json), an eval folder (metrics.json of `elevate3d eval`) "
      "or a benchmark folder (benchmark.json; batch.json of `elevate3d batch --merge`)");
}

ReportSummary write_report(const fs::path& dir, const fs::path& out, const ReportOptions& options) {
  if (options.viewer_texture_size < 16 || options.viewer_texture_size > 16384) {
    throw InputError("report: the viewers' texture size must be 16..16384 (got " +
                     std::to_string(options.viewer_texture_size) + ")");
  }
  if (report::viewer_script().empty()) {
    throw InputError(
        "report: this elevate3d was built without the viewers' script (the build "
        "found no node_modules with three.js and esbuild): run scripts/install-deps, "
        "then rebuild");
  }
  ReportSummary summary;
  summary.source = detect_report_source(dir);
  check_output(dir, out);
  write_directory_atomically(out, [&](const fs::path& tmp) {
    ReportWriter writer(tmp, options, summary);
    writer.write(tmp / "viewer.js", std::string(report::viewer_script()));
    writer.write(tmp / "THREE_LICENSE.txt", std::string(report::three_license()));
    switch (summary.source) {
      case ReportSource::kRefineRun:
        writer.write_page({}, run_inputs(dir, options));
        break;
      case ReportSource::kEval:
        writer.write_page({}, eval_page_inputs(dir, options));
        break;
      case ReportSource::kBenchmark:
        write_benchmark(writer, dir, options);
        break;
    }
    summary.complete = summary.missing.empty();
    const json record{{"written_by", kWrittenBy},          {"source", to_string(summary.source)},
                      {"dir", fs::absolute(dir).string()}, {"pages", summary.pages},
                      {"models", summary.models},          {"views", summary.views},
                      {"missing", summary.missing}};
    writer.write(tmp / "report.json", record.dump(2) + "\n");
  });
  return summary;
}

}  // namespace e3d
