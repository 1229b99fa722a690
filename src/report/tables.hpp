#pragma once
// The report's tables and plot (report/report.hpp), as HTML fragments built from the JSON files
// the other commands write. Internal to the report module.
//
// Every number cell is <td data-model=M data-key=K data-value=V>TEXT</td>: V is the JSON's value
// as nlohmann::json prints it (shortest text that reads back to the same double), "null" for a
// null; TEXT is V to 4 significant digits (format_number). The browser test compares both with
// the JSON files.

#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace e3d::report {

// 4 significant digits: fixed notation from 1e-3 to 1e4 ("20.12", "0.8123", "519.3", "1234"),
// scientific outside it ("1.234e-05"), "–" for NaN or infinity.
[[nodiscard]] std::string format_number(double v);

// The numeric fields of a JSON object, as (key, value): numbers and nulls at the top level, and
// those of nested objects as "outer.inner" (one level); arrays and strings are left out.
[[nodiscard]] std::vector<std::pair<std::string, nlohmann::json>> numeric_fields(
    const nlohmann::json& object);

// The columns for these keys: the metrics of eval/evaluate.hpp in the paper's table order first,
// then any other key in alphabetical order.
[[nodiscard]] std::vector<std::string> ordered_columns(std::vector<std::string> keys);

// The metrics table of an eval metrics.json (eval/evaluate.hpp to_json): one row per entry of
// "models" (by "name") and an "HQ" row with the numeric fields of "hq"; a column for every
// numeric field any row has (numeric_fields). Throws InputError when "models" is not an array
// of objects with a name.
[[nodiscard]] std::string eval_metrics_table(const nlohmann::json& metrics);

// The RAPSD plot of an eval metrics.json as an inline SVG (log-log, power against cycles per
// pixel, one line per model and the HQ); "" when the file has no RAPSD data.
[[nodiscard]] std::string rapsd_plot_svg(const nlohmann::json& metrics);

// benchmark.json (pipeline/benchmark.hpp): the summary (one row per model, cells "mean ± std",
// data-value the mean, data-std the std, data-count) and the per-asset rows (one per asset and
// model; `link(asset, model)` gives the URL of that row's page, or "" for none). `asset` not
// empty: only that asset's rows.
[[nodiscard]] std::string benchmark_summary_table(const nlohmann::json& benchmark);
[[nodiscard]] std::string benchmark_rows_table(
    const nlohmann::json& benchmark,
    const std::function<std::string(const std::string& asset, const std::string& model)>& link,
    const std::string& asset = "");

}  // namespace e3d::report
