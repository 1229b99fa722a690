#include "report/tables.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "core/error.hpp"
#include "report/page.hpp"

namespace e3d::report {
namespace {

using nlohmann::json;

// eval/evaluate.hpp's metrics in the order of its format_table (the paper's Table 1), with the
// labels of that table.
const std::vector<std::pair<std::string, std::string>>& known_columns() {
  static const std::vector<std::pair<std::string, std::string>> columns{
      {"psnr", "PSNR ↑"},
      {"ssim", "SSIM ↑"},
      {"brisque", "BRISQUE ↓"},
      {"rapsd_gap", "RAPSD gap ↓"},
      {"chamfer_l2", "Chamfer-L2 ↓"},
      {"chamfer_l1", "Chamfer-L1 ↓"},
      {"normal_consistency", "NC ↑"},
      {"fscore", "F-score ↑"},
      {"precision", "precision ↑"},
      {"recall", "recall ↑"},
      {"normal_angle_deg", "normal angle ↓"},
      {"box_iou", "box IoU"},
      {"seconds", "time (s)"},
  };
  return columns;
}

std::string label_of(const std::string& key, const std::map<std::string, std::string>& labels) {
  if (const auto it = labels.find(key); it != labels.end()) return it->second;
  for (const auto& [k, label] : known_columns()) {
    if (k == key) return label;
  }
  return key;
}

double as_double(const json& v) {
  return v.is_number() ? v.get<double>() : std::numeric_limits<double>::quiet_NaN();
}

std::string header_html(const std::string& first, const std::vector<std::string>& columns,
                        const std::map<std::string, std::string>& labels,
                        const std::string& second = "") {
  std::string s = "<thead><tr><th>" + escape_html(first) + "</th>";
  if (!second.empty()) s += "<th>" + escape_html(second) + "</th>";
  for (const std::string& c : columns) {
    s += "<th title=\"" + escape_html(c) + "\">" + escape_html(label_of(c, labels)) + "</th>";
  }
  return s + "</tr></thead>";
}

std::string value_cell(const std::string& attributes, const json& v) {
  const bool number = v.is_number();
  return "<td " + attributes + " data-value=\"" + escape_html(number ? v.dump() : "null") + "\"" +
         (number ? "" : " class=\"null\"") + ">" +
         escape_html(number ? format_number(v.get<double>()) : "–") + "</td>";
}

std::string attrs(const std::string& model, const std::string& key, const std::string& asset = "") {
  std::string s;
  if (!asset.empty()) s += "data-asset=\"" + escape_html(asset) + "\" ";
  return s + "data-model=\"" + escape_html(model) + "\" data-key=\"" + escape_html(key) + "\"";
}

// A JSON value found by a numeric_fields key ("a" or "a.b"), or null.
json field(const json& object, const std::string& key) {
  if (!object.is_object()) return nullptr;
  if (const auto it = object.find(key); it != object.end()) return *it;
  const std::size_t dot = key.find('.');
  if (dot == std::string::npos) return nullptr;
  const auto outer = object.find(key.substr(0, dot));
  if (outer == object.end() || !outer->is_object()) return nullptr;
  const auto inner = outer->find(key.substr(dot + 1));
  return inner == outer->end() ? json(nullptr) : *inner;
}

std::vector<std::string> keys_of(const std::vector<const json*>& objects) {
  std::set<std::string> keys;
  for (const json* o : objects) {
    for (const auto& [k, v] : numeric_fields(*o)) keys.insert(k);
  }
  return ordered_columns({keys.begin(), keys.end()});
}

std::map<std::string, std::string> benchmark_labels(const json& benchmark) {
  std::map<std::string, std::string> labels;
  if (benchmark.contains("columns") && benchmark["columns"].is_array()) {
    for (const json& c : benchmark["columns"]) {
      if (c.is_object() && c.contains("key") && c.contains("label") && c["key"].is_string() &&
          c["label"].is_string()) {
        labels[c["key"].get<std::string>()] = c["label"].get<std::string>();
      }
    }
  }
  return labels;
}

const json& array_field(const json& j, const char* key, const char* what) {
  if (!j.contains(key) || !j[key].is_array()) {
    throw InputError(std::string(what) + " has no \"" + key + "\" array");
  }
  return j[key];
}

std::string string_field(const json& j, const char* key) {
  return j.is_object() && j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : "";
}

}  // namespace

std::string format_number(double v) {
  if (!std::isfinite(v)) return "–";
  const double a = std::fabs(v);
  if (a == 0.0) return "0";
  if (a < 1e-3 || a >= 1e4) return fmt::format("{:.3e}", v);
  // Four significant digits in fixed notation: decimals = 3 − floor(log10 |v|).
  const int decimals = std::max(0, 3 - static_cast<int>(std::floor(std::log10(a))));
  // Trailing zeros are kept (20.10, not 20.1), so that a column's digits line up.
  return fmt::format("{:.{}f}", v, decimals);
}

std::vector<std::pair<std::string, json>> numeric_fields(const json& object) {
  std::vector<std::pair<std::string, json>> out;
  if (!object.is_object()) return out;
  for (const auto& [k, v] : object.items()) {
    if (v.is_number() || v.is_null()) {
      out.emplace_back(k, v);
    } else if (v.is_object()) {
      for (const auto& [k2, v2] : v.items()) {
        if (v2.is_number() || v2.is_null()) out.emplace_back(k + "." + k2, v2);
      }
    }
  }
  return out;
}

std::vector<std::string> ordered_columns(std::vector<std::string> keys) {
  std::vector<std::string> out;
  for (const auto& [k, label] : known_columns()) {
    const auto it = std::find(keys.begin(), keys.end(), k);
    if (it != keys.end()) {
      out.push_back(k);
      keys.erase(it);
    }
  }
  std::sort(keys.begin(), keys.end());
  out.insert(out.end(), keys.begin(), keys.end());
  return out;
}

std::string eval_metrics_table(const json& metrics) {
  const json& models = array_field(metrics, "models", "metrics.json");
  std::vector<const json*> rows;
  std::vector<std::string> names;
  for (const json& m : models) {
    const std::string name = string_field(m, "name");
    if (name.empty()) throw InputError("metrics.json: a model has no \"name\"");
    rows.push_back(&m);
    names.push_back(name);
  }
  static const json no_hq = json::object();
  const json& hq = metrics.contains("hq") && metrics["hq"].is_object() ? metrics["hq"] : no_hq;
  rows.push_back(&hq);
  names.emplace_back("HQ");
  const std::vector<std::string> columns = keys_of(rows);
  std::string s =
      "<table class=\"metrics\" id=\"metrics\">" + header_html("model", columns, {}) + "<tbody>";
  for (std::size_t i = 0; i < rows.size(); ++i) {
    s += "<tr><td class=\"name\">" + escape_html(names[i]) + "</td>";
    for (const std::string& c : columns) s += value_cell(attrs(names[i], c), field(*rows[i], c));
    s += "</tr>";
  }
  return s + "</tbody></table>\n";
}

std::string rapsd_plot_svg(const json& metrics) {
  if (!metrics.contains("rapsd_frequency") || !metrics["rapsd_frequency"].is_array()) return "";
  const json& freq = metrics["rapsd_frequency"];
  struct Series {
    std::string name;
    std::vector<std::pair<double, double>> points;  // log10 f, log10 power
  };
  std::vector<Series> series;
  const auto add = [&](const std::string& name, const json& power) {
    if (!power.is_array()) return;
    Series s{name, {}};
    for (std::size_t i = 0; i < std::min(freq.size(), power.size()); ++i) {
      const double f = as_double(freq[i]), p = as_double(power[i]);
      if (f > 0 && p > 0 && std::isfinite(f) && std::isfinite(p)) {
        s.points.emplace_back(std::log10(f), std::log10(p));
      }
    }
    if (s.points.size() >= 2) series.push_back(std::move(s));
  };
  if (metrics.contains("models") && metrics["models"].is_array()) {
    for (const json& m : metrics["models"]) {
      if (m.is_object() && m.contains("rapsd_power"))
        add(string_field(m, "name"), m["rapsd_power"]);
    }
  }
  if (metrics.contains("hq") && metrics["hq"].is_object() &&
      metrics["hq"].contains("rapsd_power")) {
    add("HQ", metrics["hq"]["rapsd_power"]);
  }
  if (series.empty()) return "";
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const Series& s : series) {
    for (const auto& [x, y] : s.points) {
      x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
    }
  }
  if (x1 - x0 < 1e-9) x1 = x0 + 1;
  if (y1 - y0 < 1e-9) y1 = y0 + 1;
  constexpr double kW = 640, kH = 360, kLeft = 70, kRight = 130, kTop = 20, kBottom = 45;
  const auto px = [&](double x) { return kLeft + (x - x0) / (x1 - x0) * (kW - kLeft - kRight); };
  const auto py = [&](double y) { return kTop + (y1 - y) / (y1 - y0) * (kH - kTop - kBottom); };
  std::string s = fmt::format(
      "<svg id=\"rapsd\" xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" "
      "viewBox=\"0 0 {} {}\"><title>RAPSD (radially averaged power spectral density)</title>"
      "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#999\"/>",
      kW, kH, kW, kH, kLeft, kTop, kW - kLeft - kRight, kH - kTop - kBottom);
  for (int d = static_cast<int>(std::ceil(x0)); d <= static_cast<int>(std::floor(x1)); ++d) {
    s += fmt::format(
        "<line x1=\"{0:.1f}\" x2=\"{0:.1f}\" y1=\"{1}\" y2=\"{2}\" stroke=\"#eee\"/>"
        "<text x=\"{0:.1f}\" y=\"{3}\" text-anchor=\"middle\">1e{4}</text>",
        px(d), kTop, kH - kBottom, kH - kBottom + 16, d);
  }
  for (int d = static_cast<int>(std::ceil(y0)); d <= static_cast<int>(std::floor(y1)); ++d) {
    s += fmt::format(
        "<line x1=\"{0}\" x2=\"{1}\" y1=\"{2:.1f}\" y2=\"{2:.1f}\" stroke=\"#eee\"/>"
        "<text x=\"{3}\" y=\"{4:.1f}\" text-anchor=\"end\">1e{5}</text>",
        kLeft, kW - kRight, py(d), kLeft - 6, py(d) + 4, d);
  }
  s += fmt::format(
      "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">frequency (cycles per pixel)</text>"
      "<text transform=\"translate(16 {}) rotate(-90)\" text-anchor=\"middle\">power</text>",
      (kLeft + kW - kRight) / 2, kH - 8, (kTop + kH - kBottom) / 2);
  static const char* const kColours[] = {"#d62728", "#1f77b4", "#2ca02c", "#9467bd",
                                         "#ff7f0e", "#8c564b", "#e377c2"};
  int colour = 0;
  for (std::size_t i = 0; i < series.size(); ++i) {
    const bool hq = series[i].name == "HQ";
    const std::string c = hq ? "#000" : kColours[colour++ % 7];
    std::string pts;
    for (const auto& [x, y] : series[i].points) pts += fmt::format("{:.1f},{:.1f} ", px(x), py(y));
    s += "<polyline data-series=\"" + escape_html(series[i].name) + "\" fill=\"none\" stroke=\"" +
         c + "\" stroke-width=\"1.5\"" + (hq ? " stroke-dasharray=\"5 3\"" : "") + " points=\"" +
         pts + "\"/>";
    const double ly = kTop + 10 + 18.0 * static_cast<double>(i);
    s += fmt::format(
        "<line x1=\"{0}\" x2=\"{1}\" y1=\"{2}\" y2=\"{2}\" stroke=\"{3}\" stroke-width=\"2\"/>"
        "<text x=\"{4}\" y=\"{5}\">",
        kW - kRight + 10, kW - kRight + 30, ly, c, kW - kRight + 35, ly + 4);
    s += escape_html(series[i].name) + "</text>";
  }
  return s + "</svg>\n";
}

std::string benchmark_summary_table(const json& benchmark) {
  const json& summary = array_field(benchmark, "summary", "benchmark.json");
  std::vector<const json*> means;
  for (const json& a : summary) {
    if (a.is_object() && a.contains("mean")) means.push_back(&a["mean"]);
  }
  const std::vector<std::string> columns = keys_of(means);
  const auto labels = benchmark_labels(benchmark);
  std::string s = "<table class=\"metrics\" id=\"summary\">" +
                  header_html("model", columns, labels, "assets") + "<tbody>";
  for (const json& a : summary) {
    const std::string model = string_field(a, "model");
    const json count = a.is_object() && a.contains("count") ? a["count"] : json(nullptr);
    s += "<tr><td class=\"name\">" + escape_html(model) + "</td><td>" +
         escape_html(count.is_number() ? count.dump() : "–") + "</td>";
    for (const std::string& c : columns) {
      const json mean = field(a.value("mean", json::object()), c);
      const json sd = field(a.value("std", json::object()), c);
      std::string text = mean.is_number() ? format_number(mean.get<double>()) : "–";
      if (mean.is_number() && sd.is_number()) text += " ± " + format_number(sd.get<double>());
      s += "<td " + attrs(model, c) + " data-value=\"" +
           escape_html(mean.is_number() ? mean.dump() : "null") + "\" data-std=\"" +
           escape_html(sd.is_number() ? sd.dump() : "null") + "\"" +
           (mean.is_number() ? "" : " class=\"null\"") + ">" + escape_html(text) + "</td>";
    }
    s += "</tr>";
  }
  return s + "</tbody></table>\n";
}

std::string benchmark_rows_table(
    const json& benchmark,
    const std::function<std::string(const std::string& asset, const std::string& model)>& link,
    const std::string& asset) {
  const json& rows = array_field(benchmark, "rows", "benchmark.json");
  std::vector<const json*> shown;
  for (const json& r : rows) {
    if (!r.is_object() || !r.contains("metrics")) continue;
    if (!asset.empty() && string_field(r, "asset") != asset) continue;
    shown.push_back(&r);
  }
  std::vector<const json*> metrics;
  for (const json* r : shown) metrics.push_back(&(*r)["metrics"]);
  const std::vector<std::string> columns = keys_of(metrics);
  std::string s = "<table class=\"metrics\" id=\"rows\">" +
                  header_html("asset", columns, benchmark_labels(benchmark), "model") + "<tbody>";
  for (const json* r : shown) {
    const std::string a = string_field(*r, "asset"), m = string_field(*r, "model");
    const std::string url = link ? link(a, m) : "";
    const std::string model_html =
        url.empty() ? escape_html(m)
                    : "<a href=\"" + escape_html(url) + "\">" + escape_html(m) + "</a>";
    s += "<tr><td class=\"name\">" + escape_html(a) + "</td><td class=\"name\">" + model_html +
         "</td>";
    for (const std::string& c : columns) s += value_cell(attrs(m, c, a), field((*r)["metrics"], c));
    s += "</tr>";
  }
  return s + "</tbody></table>\n";
}

}  // namespace e3d::report
