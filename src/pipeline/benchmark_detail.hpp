#pragma once
// Helpers shared by pipeline/benchmark.cpp (the runner) and pipeline/benchmark_tables.cpp (the
// Markdown and JSON tables); not part of the library's interface.

#include <cmath>
#include <limits>
#include <map>
#include <string>

#include <nlohmann/json.hpp>

namespace e3d::benchmark_detail {

// JSON cannot hold NaN or infinity; the tables write them as null and read null back as NaN.
inline nlohmann::json number_or_null(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

inline nlohmann::json metrics_json(const std::map<std::string, double>& m) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [k, v] : m) j[k] = number_or_null(v);
  return j;
}

// m[key], NaN when the key is missing.
inline double lookup(const std::map<std::string, double>& m, const std::string& key) {
  const auto it = m.find(key);
  return it == m.end() ? std::numeric_limits<double>::quiet_NaN() : it->second;
}

}  // namespace e3d::benchmark_detail
