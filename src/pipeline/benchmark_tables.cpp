// The benchmark's tables (pipeline/benchmark.hpp): metric columns, the mean ± std aggregation over
// assets, and the Markdown and JSON renderings of a BenchmarkResult. The runner that fills the
// result is pipeline/benchmark.cpp.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include <nlohmann/json.hpp>

#include "eval/gap_closed.hpp"
#include "pipeline/benchmark.hpp"
#include "pipeline/benchmark_detail.hpp"

namespace e3d {
namespace {

using benchmark_detail::lookup;
using benchmark_detail::metrics_json;
using benchmark_detail::number_or_null;
using nlohmann::json;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string format_number(double v, const BenchmarkColumn& c) {
  if (!std::isfinite(v)) return "–";
  char buf[64];
  if (c.scientific) {
    std::snprintf(buf, sizeof buf, "%.2e", v);
  } else {
    std::snprintf(buf, sizeof buf, "%.*f", c.decimals, v);
  }
  return buf;
}

std::string format_cell(double mean, double sd, const BenchmarkColumn& c) {
  if (!std::isfinite(mean)) return "–";
  std::string s = format_number(mean, c);
  if (std::isfinite(sd)) s += " ± " + format_number(sd, c);
  return s;
}

// `leading`: the label columns before the metrics, e.g. {"Asset", "Model"}.
std::string table_header(const std::vector<std::string>& leading) {
  std::string h = "|";
  std::string rule = "|";
  for (const std::string& l : leading) {
    h += " " + l + " |";
    rule += "---|";
  }
  for (const BenchmarkColumn& c : benchmark_metric_columns()) {
    h += " " + c.label + " |";
    rule += "---:|";
  }
  return h + "\n" + rule + "\n";
}

std::string group_line() {
  std::string s = "Column groups: ";
  std::string last;
  for (const BenchmarkColumn& c : benchmark_metric_columns()) {
    if (c.group == last) continue;
    if (!last.empty()) s += " | ";
    s += c.group + ": ";
    bool first = true;
    for (const BenchmarkColumn& d : benchmark_metric_columns()) {
      if (d.group != c.group) continue;
      s += (first ? "" : ", ") + d.label;
      first = false;
    }
    last = c.group;
  }
  return s + ".\n";
}

json result_json(const BenchmarkResult& r) {
  json j;
  j["assets"] = json::array();
  for (const BenchmarkAsset& a : r.assets) {
    j["assets"].push_back({{"name", a.name}, {"path", a.path.string()}});
  }
  j["variants"] = json::array();
  for (const BenchmarkVariant& v : r.variants) {
    j["variants"].push_back({{"name", v.name}, {"overrides", v.overrides}});
  }
  j["models"] = r.models;
  j["settings"] = r.settings;
  j["columns"] = json::array();
  for (const BenchmarkColumn& c : benchmark_metric_columns()) {
    j["columns"].push_back({{"key", c.key}, {"label", c.label}, {"group", c.group}});
  }
  j["summary"] = json::array();
  for (const BenchmarkAggregate& a : r.summary) {
    j["summary"].push_back({{"model", a.model},
                            {"count", a.count},
                            {"mean", metrics_json(a.mean)},
                            {"std", metrics_json(a.stddev)}});
  }
  j["rows"] = json::array();
  for (const BenchmarkRow& row : r.rows) {
    j["rows"].push_back({{"asset", row.asset},
                         {"model", row.model},
                         {"against", row.against},
                         {"metrics", metrics_json(row.metrics)}});
  }
  j["failures"] = json::array();
  for (const BenchmarkFailure& f : r.failures) {
    j["failures"].push_back({{"asset", f.asset},
                             {"model", f.model},
                             {"stage", f.stage},
                             {"message", f.message},
                             {"view", f.view}});
  }
  j["work"] = {{"objects_skipped", r.work.objects_skipped},  {"degraded", r.work.degraded},
               {"degrade_skipped", r.work.degrade_skipped},  {"refined", r.work.refined},
               {"refine_skipped", r.work.refine_skipped},    {"evaluated", r.work.evaluated},
               {"evaluate_skipped", r.work.evaluate_skipped}};
  j["evaluate"] = r.evaluate;
  j["warnings"] = r.warnings;
  j["not_run"] = r.not_run;
  j["seconds_total"] = r.seconds_total;
  j["seconds_refine"] = number_or_null(r.seconds_refine);
  return j;
}
}  // namespace

const std::vector<BenchmarkColumn>& benchmark_metric_columns() {
  static const std::vector<BenchmarkColumn> columns{
      {"psnr", "PSNR ↑", "Full-reference", 2, false},
      {"ssim", "SSIM ↑", "Full-reference", 4, false},
      {"texture_mse", "MSE ↓", "Full-reference", 0, true},
      {"brisque", "BRISQUE ↓", "No-reference", 2, false},
      {"rapsd_gap", "RAPSD gap ↓", "No-reference", 3, false},
      {"chamfer_l2", "Chamfer-L2 ↓", "Geometry", 0, true},
      {"normal_consistency", "NC ↑", "Geometry", 4, false},
      {"fscore", "F-score ↑", "Geometry", 4, false},
      {"normal_angle_deg", "Normal angle (°) ↓", "Geometry", 2, false},
      {"closed_texture_mse", "MSE closed ↑", "Gap closed", 3, false},
      {"closed_chamfer_l2", "Chamfer closed ↑", "Gap closed", 3, false},
      {"closed_normal_angle", "Angle closed ↑", "Gap closed", 3, false},
      {"seconds", "Refine (s)", "Time", 1, false},
  };
  return columns;
}

void add_gap_closed(std::vector<BenchmarkRow>& rows) {
  for (BenchmarkRow& row : rows) {
    if (row.model == "LQ" || row.model == "HQ" || row.against != "HQ") continue;
    const auto lq = std::find_if(rows.begin(), rows.end(), [&](const BenchmarkRow& r) {
      return r.asset == row.asset && r.model == "LQ";
    });
    if (lq == rows.end()) continue;
    row.metrics["closed_texture_mse"] =
        gap_closed(lookup(lq->metrics, "texture_mse"), lookup(row.metrics, "texture_mse"), 0.0);
    row.metrics["closed_chamfer_l2"] =
        gap_closed(lookup(lq->metrics, "chamfer_l2"), lookup(row.metrics, "chamfer_l2"), 0.0);
    row.metrics["closed_normal_angle"] = gap_closed(lookup(lq->metrics, "normal_angle_deg"),
                                                    lookup(row.metrics, "normal_angle_deg"), 0.0);
  }
}

std::vector<BenchmarkAggregate> aggregate_rows(const std::vector<BenchmarkRow>& rows,
                                               const std::vector<std::string>& models) {
  std::vector<BenchmarkAggregate> out;
  for (const std::string& model : models) {
    BenchmarkAggregate a;
    a.model = model;
    std::map<std::string, std::vector<double>> values;
    for (const BenchmarkRow& row : rows) {
      if (row.model != model) continue;
      ++a.count;
      for (const auto& [k, v] : row.metrics) {
        if (std::isfinite(v)) values[k].push_back(v);
      }
    }
    for (const auto& [k, vs] : values) {
      double sum = 0.0;
      for (const double v : vs) sum += v;
      const double mean = sum / static_cast<double>(vs.size());
      double ss = 0.0;
      for (const double v : vs) ss += (v - mean) * (v - mean);
      a.mean[k] = mean;
      a.stddev[k] = vs.size() < 2 ? kNaN : std::sqrt(ss / static_cast<double>(vs.size() - 1));
    }
    out.push_back(std::move(a));
  }
  return out;
}

std::string benchmark_markdown(const BenchmarkResult& r) {
  std::ostringstream md;
  md << (r.evaluate ? "# elevate3d benchmark\n\n" : "# elevate3d batch\n\n");
  md << r.assets.size() << " asset(s): ";
  for (std::size_t i = 0; i < r.assets.size(); ++i) md << (i ? ", " : "") << r.assets[i].name;
  md << ".\n\n";
  if (!r.settings.empty()) {
    md << "Settings:";
    for (const auto& [k, v] : r.settings) md << " " << k << " = " << v << ";";
    md << "\n\n";
  }
  md << "## Mean ± std over assets\n\n";
  md << "Sample standard deviation over the assets on which a model succeeded (n); a single asset "
        "gives the mean alone. HQ is the reference (its BRISQUE only). Gap closed = (LQ − model) "
        "/ (LQ − HQ): 1 reached HQ, 0 no better than LQ, negative worse; – where LQ equals HQ. "
        "The identity variant is measured against the LQ it was given (no gap closed).\n"
     << group_line() << "\n";
  md << table_header({"Model", "n"});
  for (const BenchmarkAggregate& a : r.summary) {
    const bool vs_lq = std::any_of(r.variants.begin(), r.variants.end(), [&](const auto& v) {
      return v.name == a.model && v.against_lq;
    });
    md << "| " << a.model << (vs_lq ? " (vs LQ)" : "") << " | " << a.count;
    for (const BenchmarkColumn& c : benchmark_metric_columns()) {
      md << " | " << format_cell(lookup(a.mean, c.key), lookup(a.stddev, c.key), c);
    }
    md << " |\n";
  }
  md << "\n## Per asset\n\n" << table_header({"Asset", "Model"});
  for (const BenchmarkRow& row : r.rows) {
    md << "| " << row.asset << " | " << row.model << (row.against == "HQ" ? "" : " (vs LQ)");
    for (const BenchmarkColumn& c : benchmark_metric_columns()) {
      md << " | " << format_number(lookup(row.metrics, c.key), c);
    }
    md << " |\n";
  }
  md << "\n## Work\n\n";
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "Objects already done %d; degraded %d (skipped %d), refined %d (skipped %d), "
                "evaluated %d (skipped %d): outputs that existed were reused.\n\n",
                r.work.objects_skipped, r.work.degraded, r.work.degrade_skipped, r.work.refined,
                r.work.refine_skipped, r.work.evaluated, r.work.evaluate_skipped);
  md << buf;
  std::snprintf(buf, sizeof buf,
                "Total time of this run: %.1f s; refine time summed over the rows: %.1f s.\n",
                r.seconds_total, r.seconds_refine);
  md << buf;
  if (!r.not_run.empty()) {
    md << "\nNot refined or not finished yet, left out of the tables:";
    for (const std::string& n : r.not_run) md << " " << n << ";";
    md << "\n";
  }
  if (!r.warnings.empty()) {
    md << "\n## Warnings\n\n";
    for (const std::string& w : r.warnings) md << "- " << w << "\n";
  }
  md << "\n## Failures\n\n";
  if (r.failures.empty()) md << "None.\n";
  for (const BenchmarkFailure& f : r.failures) {
    md << "- " << f.asset << (f.model.empty() ? "" : " / " + f.model) << " (" << f.stage
       << (f.view.empty() ? "" : ", " + f.view) << "): " << f.message << "\n";
  }
  return md.str();
}

std::string benchmark_json(const BenchmarkResult& result) {
  return result_json(result).dump(2) + "\n";
}

std::string benchmark_csv(const BenchmarkResult& r) {
  // RFC 4180: fields with a comma, quote or line break are quoted, quotes doubled.
  const auto field = [](const std::string& s) {
    if (s.find_first_of(",\"\r\n") == std::string::npos) return s;
    std::string q = "\"";
    for (const char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
  };
  std::ostringstream csv;
  csv << "asset,model,against";
  for (const BenchmarkColumn& c : benchmark_metric_columns()) csv << "," << c.key;
  csv << "\r\n";
  for (const BenchmarkRow& row : r.rows) {
    csv << field(row.asset) << "," << field(row.model) << "," << field(row.against);
    for (const BenchmarkColumn& c : benchmark_metric_columns()) {
      const double v = lookup(row.metrics, c.key);
      csv << ",";
      if (std::isfinite(v)) {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.9g", v);
        csv << buf;
      }
    }
    csv << "\r\n";
  }
  return csv.str();
}

}  // namespace e3d
