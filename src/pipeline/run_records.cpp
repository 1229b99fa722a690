// The run directory's records (pipeline/run_state.hpp): the view records, checkpoint.json,
// views.json and cameras.json.

#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/camera_json.hpp"
#include "core/error.hpp"
#include "pipeline/run_state.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

// 2: cameras in the one camera format (core/camera_json.hpp: yaw_deg, pitch_deg, ...).
constexpr int kCheckpointFormat = 2;

int get_int(const nlohmann::json& j, const char* key, const std::string& what) {
  if (!j.contains(key) || !j.at(key).is_number_integer()) {
    throw InputError(what + ": missing or non-integer '" + key + "'");
  }
  return j.at(key).get<int>();
}

}  // namespace

nlohmann::json record_to_json(const RefineViewRecord& r) {
  nlohmann::json j;
  j["order"] = r.order;
  j["yaw"] = r.angles.yaw_deg;
  j["pitch"] = r.angles.pitch_deg;
  j["source"] = r.source;
  j["type"] = to_string(r.type);
  j["score"] = r.score;
  j["folder"] = r.folder;
  j["seconds"] = r.seconds;
  j["bini_outer_iterations"] = r.bini_outer_iterations;
  j["bini_converged"] = r.bini_converged;
  j["patch_vertices"] = r.patch_vertices;
  j["vertices_moved"] = r.vertices_moved;
  j["faces_cap_hit"] = r.faces_cap_hit;
  j["mesh_faces"] = r.mesh_faces;
  return j;
}

RefineViewRecord record_from_json(const nlohmann::json& j) {
  RefineViewRecord r;
  r.order = j.at("order").get<int>();
  r.angles.yaw_deg = j.at("yaw").get<double>();
  r.angles.pitch_deg = j.at("pitch").get<double>();
  r.source = j.at("source").get<std::string>();
  const std::string type = j.at("type").get<std::string>();
  bool known = false;
  for (const RefineType t :
       {RefineType::kSignificant, RefineType::kMinor, RefineType::kNegligible, RefineType::kSkip}) {
    if (type == to_string(t)) {
      r.type = t;
      known = true;
    }
  }
  if (!known) throw InputError("unknown refine type '" + type + "'");
  r.score = j.at("score").get<double>();
  r.folder = j.at("folder").get<std::string>();
  r.seconds = j.at("seconds").get<std::map<std::string, double>>();
  r.bini_outer_iterations = j.at("bini_outer_iterations").get<int>();
  r.bini_converged = j.at("bini_converged").get<bool>();
  r.patch_vertices = j.at("patch_vertices").get<std::int64_t>();
  r.vertices_moved = j.value("vertices_moved", std::int64_t{0});
  r.faces_cap_hit = j.value("faces_cap_hit", false);
  r.mesh_faces = j.at("mesh_faces").get<std::int64_t>();
  return r;
}

nlohmann::json checkpoint_to_json(const RunCheckpoint& c) {
  nlohmann::json views = nlohmann::json::array();
  for (const CheckpointView& v : c.views) {
    nlohmann::json j = record_to_json(v.record);
    j["camera"] = camera_to_json(v.camera);
    j["has_patch"] = v.has_patch;
    views.push_back(std::move(j));
  }
  return {{"format", kCheckpointFormat},
          {"next_order", c.next_order},
          {"refined_count", c.refined_count},
          {"geometry_changed", c.geometry_changed},
          {"last_fusion_order", c.last_fusion_order},
          {"planner",
           {{"main_views_done", c.planner.main_views_done}, {"proposed", c.planner.proposed}}},
          {"views", std::move(views)}};
}

void write_run_records(const fs::path& run_dir, const RunCheckpoint& checkpoint) {
  auto write_json = [&](const char* name, const nlohmann::json& j) {
    const std::string text = j.dump(2) + "\n";
    write_file_atomically(run_dir / name, std::span<const char>(text.data(), text.size()));
  };
  write_json("checkpoint.json", checkpoint_to_json(checkpoint));
  nlohmann::json views = nlohmann::json::array();
  std::vector<NamedCamera> cameras;
  for (const CheckpointView& v : checkpoint.views) {
    nlohmann::json j = record_to_json(v.record);
    if (v.record.type != RefineType::kSkip) {
      j["camera"] = camera_to_json(v.camera);
      cameras.push_back({v.record.folder, v.camera});
    }
    views.push_back(std::move(j));
  }
  write_json("views.json", views);
  write_json("cameras.json", cameras_to_json(cameras, nlohmann::json()));
}

RunCheckpoint checkpoint_from_json(const nlohmann::json& j, const std::string& what) {
  try {
    if (get_int(j, "format", what) != kCheckpointFormat) {
      throw InputError(what + ": written by another version of elevate3d (format " +
                       std::to_string(j.at("format").get<int>()) + ")");
    }
    RunCheckpoint c;
    c.next_order = get_int(j, "next_order", what);
    c.refined_count = get_int(j, "refined_count", what);
    c.geometry_changed = j.at("geometry_changed").get<bool>();
    c.last_fusion_order = get_int(j, "last_fusion_order", what);
    c.planner.main_views_done = get_int(j.at("planner"), "main_views_done", what);
    c.planner.proposed = j.at("planner").at("proposed").get<std::vector<int>>();
    for (const nlohmann::json& v : j.at("views")) {
      CheckpointView cv;
      cv.record = record_from_json(v);
      cv.camera =
          camera_from_json(v.at("camera"), what + ", view " + std::to_string(c.views.size()));
      cv.has_patch = v.at("has_patch").get<bool>();
      c.views.push_back(std::move(cv));
    }
    if (static_cast<int>(c.views.size()) != c.next_order) {
      throw InputError(what + ": lists " + std::to_string(c.views.size()) + " views but " +
                       std::to_string(c.next_order) + " are finished");
    }
    return c;
  } catch (const nlohmann::json::exception& e) {
    throw InputError(what + ": malformed (" + std::string(e.what()) +
                     "); start a new run directory");
  }
}

}  // namespace e3d
