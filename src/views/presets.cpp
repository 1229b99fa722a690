#include "views/presets.hpp"

#include <charconv>
#include <cmath>
#include <sstream>

#include "core/error.hpp"

namespace e3d {

namespace {

std::string trim(const std::string& s) {
  const auto a = s.find_first_not_of(" \t");
  if (a == std::string::npos) return {};
  const auto b = s.find_last_not_of(" \t");
  return s.substr(a, b - a + 1);
}

double parse_angle(const std::string& text, const std::string& entry) {
  const std::string t = trim(text);
  double value = 0.0;
  const auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), value);
  if (t.empty() || ec != std::errc() || end != t.data() + t.size() || !std::isfinite(value)) {
    throw InputError("view '" + entry + "': '" + t + "' is not a number of degrees");
  }
  return value;
}

}  // namespace

std::vector<ViewAngles> main_schedule() {
  std::vector<ViewAngles> views;
  for (double pitch : {0.0, 45.0, -45.0}) {
    for (double yaw : {0.0, 90.0, 180.0, 270.0}) views.push_back({yaw, pitch});
  }
  return views;
}

const char* view_preset_names() { return "main, ring8, cube, front"; }

std::vector<ViewAngles> view_preset(const std::string& name) {
  if (name == "main") return main_schedule();
  if (name == "ring8") {
    std::vector<ViewAngles> views;
    for (int i = 0; i < 8; ++i) views.push_back({45.0 * i, 0.0});
    return views;
  }
  if (name == "cube") return {{0, 0}, {90, 0}, {180, 0}, {270, 0}, {0, 90}, {0, -90}};
  if (name == "front") return {{0, 0}};
  throw InputError("unknown view preset '" + name + "' (valid: " + view_preset_names() + ")");
}

std::vector<ViewAngles> parse_views(const std::string& text) {
  std::vector<ViewAngles> views;
  std::stringstream ss(text);
  std::string entry;
  while (std::getline(ss, entry, ';')) {
    if (trim(entry).empty()) continue;
    const auto comma = entry.find(',');
    if (comma == std::string::npos) {
      throw InputError("view '" + trim(entry) + "' must be 'yaw,pitch' in degrees");
    }
    const ViewAngles v{parse_angle(entry.substr(0, comma), trim(entry)),
                       parse_angle(entry.substr(comma + 1), trim(entry))};
    if (std::abs(v.pitch_deg) > 90.0) {
      throw InputError("view '" + trim(entry) + "': pitch must be within [-90, 90] degrees");
    }
    views.push_back(v);
  }
  if (views.empty()) throw InputError("no views given (expected 'yaw,pitch;yaw,pitch;...')");
  return views;
}

}  // namespace e3d
