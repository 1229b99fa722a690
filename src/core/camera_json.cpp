#include "core/camera_json.hpp"

#include <cmath>
#include <fstream>

#include <nlohmann/json.hpp>

#include "core/error.hpp"

namespace e3d {

namespace fs = std::filesystem;

namespace {

constexpr const char* kFormat = "elevate3d-cameras";
constexpr int kVersion = 1;
constexpr int kMaxSide = 16384;

}  // namespace

nlohmann::json camera_to_json(const Camera& c) {
  return {{"yaw_deg", c.yaw_deg},         {"pitch_deg", c.pitch_deg}, {"distance", c.distance},
          {"half_extent", c.half_extent}, {"width", c.width},         {"height", c.height}};
}

Camera camera_from_json(const nlohmann::json& j, const std::string& what) {
  Camera c;
  try {
    c.yaw_deg = j.at("yaw_deg").get<double>();
    c.pitch_deg = j.at("pitch_deg").get<double>();
    c.distance = j.at("distance").get<double>();
    c.half_extent = j.at("half_extent").get<double>();
    c.width = j.at("width").get<int>();
    c.height = j.at("height").get<int>();
  } catch (const nlohmann::json::exception& e) {
    throw InputError(what + ": missing or malformed camera field (" + std::string(e.what()) +
                     "); a camera has yaw_deg, pitch_deg, distance, half_extent, width, height");
  }
  if (!(std::isfinite(c.yaw_deg) && std::isfinite(c.pitch_deg) && std::isfinite(c.distance) &&
        c.distance > 0.0 && std::isfinite(c.half_extent) && c.half_extent > 0.0)) {
    throw InputError(what + ": angles must be finite, distance and half_extent positive");
  }
  if (c.width < 1 || c.height < 1 || c.width > kMaxSide || c.height > kMaxSide) {
    throw InputError(what + ": size " + std::to_string(c.width) + "×" + std::to_string(c.height) +
                     " is outside [1, " + std::to_string(kMaxSide) + "] pixels");
  }
  return c;
}

nlohmann::json cameras_to_json(const std::vector<NamedCamera>& cameras,
                               const nlohmann::json& extra) {
  nlohmann::json doc = nlohmann::json::object();
  doc["format"] = kFormat;
  doc["version"] = kVersion;
  if (extra.is_object()) {
    for (const auto& [key, value] : extra.items()) doc[key] = value;
  }
  nlohmann::json list = nlohmann::json::array();
  for (const NamedCamera& nc : cameras) {
    nlohmann::json jc = camera_to_json(nc.camera);
    if (!nc.view.empty()) jc["view"] = nc.view;
    list.push_back(std::move(jc));
  }
  doc["cameras"] = std::move(list);
  return doc;
}

std::vector<NamedCamera> read_cameras(const fs::path& path) {
  std::error_code ec;
  const fs::path file = fs::is_directory(path, ec) ? path / kCamerasFileName : path;
  std::ifstream in(file, std::ios::binary);
  if (!in) throw IoError("cannot open '" + file.string() + "': no such file or unreadable");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw InputError("'" + file.string() + "' is not valid JSON: " + e.what());
  }
  const std::string name = "'" + file.string() + "'";
  std::vector<NamedCamera> cameras;
  auto view_name = [](const nlohmann::json& e, const char* key) {
    return e.is_object() && e.contains(key) && e[key].is_string() ? e[key].get<std::string>()
                                                                  : std::string();
  };
  if (j.is_object() && j.contains("cameras")) {
    if (j.contains("format") && j["format"] != kFormat) {
      throw InputError(name + " is a \"" + j["format"].dump() + "\" file, not a camera file");
    }
    if (j.contains("version") && j["version"] != kVersion) {
      throw InputError(name + " has camera format version " + j["version"].dump() +
                       ", this elevate3d reads version " + std::to_string(kVersion));
    }
    const nlohmann::json& list = j["cameras"];
    if (!list.is_array()) throw InputError(name + ": \"cameras\" is not a list");
    for (std::size_t i = 0; i < list.size(); ++i) {
      cameras.push_back({view_name(list[i], "view"),
                         camera_from_json(list[i], name + ", camera " + std::to_string(i))});
    }
  } else if (j.is_array()) {
    // views.json: view records; the ones that were refined carry their camera.
    for (std::size_t i = 0; i < j.size(); ++i) {
      if (!j[i].is_object() || !j[i].contains("camera")) continue;
      cameras.push_back({view_name(j[i], "folder"),
                         camera_from_json(j[i]["camera"], name + ", view " + std::to_string(i))});
    }
  } else {
    throw InputError(name +
                     " is not a camera file: give the cameras.json that `elevate3d render` "
                     "or a refine run directory holds, or the run's views.json");
  }
  if (cameras.empty()) throw InputError(name + " holds no camera");
  return cameras;
}

}  // namespace e3d
