#include "pipeline/run_directory.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <span>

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

// ---- The records.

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

// ---- The layout.

RunDirectory RunDirectory::beside_output(const fs::path& output) {
  return RunDirectory(output.parent_path() / (output.stem().string() + "_run"));
}

std::optional<RunDirectory> RunDirectory::of_refined_model(const fs::path& model) {
  if (model.empty()) return std::nullopt;
  RunDirectory own(model.parent_path());
  if (own.is_run()) return own;
  RunDirectory sibling = beside_output(model);
  if (sibling.is_run()) return sibling;
  return std::nullopt;
}

std::string RunDirectory::view_folder_name(int order, const ViewAngles& a) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%02d_%+04d_%+03d", order,
                static_cast<int>(std::lround(a.yaw_deg)),
                static_cast<int>(std::lround(a.pitch_deg)));
  return buf;
}

fs::path RunDirectory::cameras_json() const { return root_ / kCamerasFileName; }

bool RunDirectory::is_run() const {
  std::error_code ec;
  return fs::is_regular_file(run_json(), ec);
}

void RunDirectory::write_records(const RunCheckpoint& checkpoint) const {
  auto write_json = [&](const fs::path& file, const nlohmann::json& j) {
    const std::string text = j.dump(2) + "\n";
    write_file_atomically(file, std::span<const char>(text.data(), text.size()));
  };
  write_json(this->checkpoint(), checkpoint_to_json(checkpoint));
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
  write_json(views_json(), views);
  write_json(cameras_json(), cameras_to_json(cameras, nlohmann::json()));
}

std::optional<RunCheckpoint> RunDirectory::read_checkpoint(const std::string& command) const {
  const fs::path file = checkpoint();
  std::error_code ec;
  if (!fs::exists(file, ec)) return std::nullopt;
  try {
    return checkpoint_from_json(nlohmann::json::parse(read_file(file)), file.string());
  } catch (const nlohmann::json::exception& e) {
    throw InputError(command + ": '" + file.string() + "' is damaged (" + e.what() +
                     "); give a new run directory");
  }
}

// ---- Starting, resuming and refusing.

namespace {

// run.json: what the run directory was made from.
nlohmann::json run_record(const RefineOptions& options, const std::string& input_hash,
                          const std::string& config_hash) {
  return {{"format", 1},
          {"input", {{"name", options.input_name}, {"hash", input_hash}}},
          {"config_hash", config_hash}};
}

// A temporary file or folder of an atomic write (core/atomic_write.hpp names them
// ".NAME.tmp-PID-N").
bool is_temporary_name(const std::string& name) {
  return name.size() > 1 && name[0] == '.' && name.find(".tmp-") != std::string::npos;
}

// A view folder's name starts with its two-digit (or longer) order and '_' (view_folder_name).
bool is_view_folder_name(const std::string& name) {
  std::size_t digits = 0;
  while (digits < name.size() && std::isdigit(static_cast<unsigned char>(name[digits]))) ++digits;
  return digits >= 2 && digits < name.size() && name[digits] == '_';
}

// Removes what a stopped run left beyond its checkpoint: view folders it does not list (killed
// between writing a folder and the checkpoint) and temporary files and folders of atomic writes.
void discard_unlisted(const fs::path& run_dir, const RunCheckpoint& checkpoint) {
  std::vector<std::string> listed;
  for (const CheckpointView& v : checkpoint.views) listed.push_back(v.record.folder);
  std::vector<fs::path> doomed;
  for (const fs::directory_entry& e : fs::directory_iterator(run_dir)) {
    const std::string name = e.path().filename().string();
    const bool unlisted = e.is_directory() && is_view_folder_name(name) &&
                          std::find(listed.begin(), listed.end(), name) == listed.end();
    if (is_temporary_name(name) || unlisted) doomed.push_back(e.path());
  }
  for (const fs::path& p : doomed) {
    spdlog::info("refine --resume: removing '{}', which the checkpoint does not list", p.string());
    std::error_code ec;
    fs::remove_all(p, ec);
    if (ec) throw IoError("cannot remove '" + p.string() + "': " + ec.message());
  }
}

// Only debris of a run killed before its run.json: the probe, temporaries, config.yaml.
bool only_set_up_debris(const RunDirectory& run) {
  std::error_code ec;
  const std::string config = run.config_yaml().filename().string();
  for (const fs::directory_entry& e : fs::directory_iterator(run.root(), ec)) {
    const std::string n = e.path().filename().string();
    const bool probe = n.rfind(kWriteProbePrefix, 0) == 0;
    if (n != config && !probe && !is_temporary_name(n)) return false;
  }
  return !ec;
}

}  // namespace

void RunDirectory::check_same_run(const RefineConfig& config, const std::string& input_name,
                                  const std::string& input_hash) const {
  try {
    const nlohmann::json run = nlohmann::json::parse(read_file(run_json()));
    const std::string then_name = run.at("input").at("name").get<std::string>();
    const std::string then_hash = run.at("input").at("hash").get<std::string>();
    if (then_hash != input_hash) {
      const std::string was = "the run directory '" + root_.string() + "' was made from '" +
                              then_name + "' (hash " + then_hash + ")";
      if (then_name == input_name) {
        throw InputError("refine --resume: " + was + ", and that input has changed since (hash " +
                         input_hash + " now); give a new run directory");
      }
      throw InputError("refine --resume: " + was + ", not '" + input_name + "' (hash " +
                       input_hash + "); give that input or a new run directory");
    }
    if (run.at("config_hash").get<std::string>() == config_fingerprint(config)) return;
  } catch (const nlohmann::json::exception& e) {
    throw InputError("refine --resume: '" + run_json().string() + "' is damaged (" + e.what() +
                     "); give a new run directory");
  }
  const RefineConfig stored = parse_config_yaml(read_file(config_yaml()));
  std::string keys;
  for (const std::string& k : differing_config_keys(stored, config)) {
    keys += (keys.empty() ? "" : ", ") + k + " (" + config_value(stored, k) + " then, " +
            config_value(config, k) + " now)";
  }
  throw InputError("refine --resume: the config differs from the one the run in '" +
                   root_.string() + "' was started with" +
                   (keys.empty() ? std::string() : ", in " + keys) +
                   "; resume without config options to reuse its config.yaml, or give a new run "
                   "directory");
}

std::optional<RunCheckpoint> RunDirectory::prepare(const RefineConfig& config,
                                                   const RefineOptions& options,
                                                   const std::string& input_hash) const {
  std::error_code ec;
  bool empty = !fs::exists(root_, ec) || (fs::is_directory(root_, ec) && fs::is_empty(root_, ec));
  const bool run = is_run();
  // A run stopped while it set its directory up has nothing to resume: start it afresh.
  if (!empty && !run && options.resume && only_set_up_debris(*this)) {
    spdlog::warn("refine --resume: '{}' was left before its run began; starting afresh there",
                 root_.string());
    for (const fs::directory_entry& e : fs::directory_iterator(root_)) fs::remove_all(e.path());
    empty = true;
  }
  if (!empty && !options.resume) {
    throw InputError("refine: the run directory '" + root_.string() +
                     "' exists and is not empty; give a new one" +
                     (run ? std::string(", or --resume to continue the run in it") : ""));
  }
  if (!empty && !run) {
    throw InputError("refine --resume: '" + root_.string() +
                     "' is not a run directory of elevate3d refine (it has no run.json); give the "
                     "--run-dir of an earlier run, or a new one");
  }
  if (empty && options.resume) {
    spdlog::warn("refine --resume: nothing to resume in '{}'; starting a new run there",
                 root_.string());
  }
  if (empty) {
    fs::create_directories(root_, ec);
    if (ec)
      throw IoError("cannot create the run directory '" + root_.string() + "': " + ec.message());
  }
  check_writable_directory(root_, "the run directory");
  if (empty) {
    const std::string yaml = config_to_yaml(config);
    write_file_atomically(config_yaml(), std::span<const char>(yaml.data(), yaml.size()));
    const std::string text =
        run_record(options, input_hash, config_fingerprint(config)).dump(2) + "\n";
    write_file_atomically(run_json(), std::span<const char>(text.data(), text.size()));
    return std::nullopt;
  }
  check_same_run(config, options.input_name, input_hash);
  // No checkpoint yet: stopped before the first view finished.
  RunCheckpoint checkpoint = read_checkpoint("refine --resume").value_or(RunCheckpoint{});
  discard_unlisted(root_, checkpoint);
  return checkpoint;
}

}  // namespace e3d
