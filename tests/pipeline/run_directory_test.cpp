// The run directory's owner (pipeline/run_directory.hpp): its layout spelled out path by path, its
// records written and read back field for field, and the foreign-run check, which refuses a run
// directory made from another input or config with a message that says what to do.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "../temp_dir.hpp"
#include "core/camera_json.hpp"
#include "core/error.hpp"
#include "pipeline/run_directory.hpp"
#include "pipeline/run_state.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

fs::path temp_dir(const std::string& name) {
  return testing_fixture::fresh_dir("e3d_run_directory", name);
}

std::string text_of(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// The InputError's message, or a marker that none was thrown.
std::string refusal(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no InputError)";
}

TEST(RunDirectory, LayoutNamesEveryFile) {
  const RunDirectory run("/data/out/spot_run");
  EXPECT_EQ(run.root(), fs::path("/data/out/spot_run"));
  EXPECT_EQ(run.config_yaml(), fs::path("/data/out/spot_run/config.yaml"));
  EXPECT_EQ(run.run_json(), fs::path("/data/out/spot_run/run.json"));
  EXPECT_EQ(run.checkpoint(), fs::path("/data/out/spot_run/checkpoint.json"));
  EXPECT_EQ(run.views_json(), fs::path("/data/out/spot_run/views.json"));
  EXPECT_EQ(run.cameras_json(), fs::path("/data/out/spot_run/cameras.json"));
  EXPECT_EQ(run.refined_model(), fs::path("/data/out/spot_run/refined.glb"));
  EXPECT_EQ(run.summary(), fs::path("/data/out/spot_run/summary.png"));

  const ViewFolder view = run.view("03_+090_-20");
  EXPECT_EQ(view.path(), fs::path("/data/out/spot_run/03_+090_-20"));
  EXPECT_EQ(view.render(), view.path() / "render.png");
  EXPECT_EQ(view.refined(), view.path() / "refined.png");
  EXPECT_EQ(view.normals_pred(), view.path() / "normals_pred.png");
  EXPECT_EQ(view.mesh(), view.path() / "mesh.ply");
  EXPECT_EQ(view.refined_raw(), view.path() / "refined.rawimg");
  EXPECT_EQ(view.base_raw(), view.path() / "base.rawimg");
  EXPECT_EQ(view.mesh_raw(), view.path() / "mesh.rawmesh");
  EXPECT_EQ(view.displacement_state(), view.path() / "displacement.state");
  // A view folder's files are named the same in the temporary folder an atomic write fills.
  EXPECT_EQ(ViewFolder("/t/.03.tmp-1-2").patch_raw(), fs::path("/t/.03.tmp-1-2/patch.rawmesh"));

  // The default run directory of `refine -o OUTPUT`.
  EXPECT_EQ(RunDirectory::beside_output("/data/out/spot.glb").root(),
            fs::path("/data/out/spot_run"));
  EXPECT_EQ(RunDirectory::beside_output("model.v2.obj").root(), fs::path("model.v2_run"));

  // Order with at least two digits, yaw with three, pitch with two, both signed and rounded.
  EXPECT_EQ(RunDirectory::view_folder_name(3, {90.0, -20.0}), "03_+090_-20");
  EXPECT_EQ(RunDirectory::view_folder_name(0, {0.0, 0.0}), "00_+000_+00");
  EXPECT_EQ(RunDirectory::view_folder_name(12, {-45.4, 5.6}), "12_-045_+06");
  EXPECT_EQ(RunDirectory::view_folder_name(104, {270.0, 45.0}), "104_+270_+45");
}

TEST(RunDirectory, FindsTheRunOfARefinedModel) {
  const fs::path d = temp_dir("of_model");
  EXPECT_FALSE(RunDirectory::of_refined_model(d / "spot.glb"));
  EXPECT_FALSE(RunDirectory::of_refined_model(fs::path()));
  // The default NAME_run beside NAME.glb.
  fs::create_directories(d / "spot_run");
  EXPECT_FALSE(RunDirectory::of_refined_model(d / "spot.glb"));  // no run.json: not a run
  std::ofstream(d / "spot_run" / "run.json") << "{}";
  ASSERT_TRUE(RunDirectory::of_refined_model(d / "spot.glb"));
  EXPECT_EQ(RunDirectory::of_refined_model(d / "spot.glb")->root(), d / "spot_run");
  // The run's own refined.glb: its folder.
  const RunDirectory inside = *RunDirectory::of_refined_model(d / "spot_run" / "refined.glb");
  EXPECT_EQ(inside.root(), d / "spot_run");
  EXPECT_TRUE(inside.is_run());
  fs::remove_all(d);
}

RunCheckpoint two_views() {
  RunCheckpoint c;
  c.next_order = 2;
  c.refined_count = 1;
  c.geometry_changed = true;
  c.last_fusion_order = 1;
  c.planner.main_views_done = 2;
  c.planner.proposed = {3, 17, 40};
  CheckpointView skipped;
  skipped.record.order = 0;
  skipped.record.angles = {0.0, 0.0};
  skipped.record.source = "main";
  skipped.record.type = RefineType::kSkip;
  skipped.record.score = 0.0125;
  skipped.record.mesh_faces = 5856;
  skipped.record.seconds = {{"plan", 0.5}, {"render", 0.25}};
  CheckpointView refined;
  refined.record.order = 1;
  refined.record.angles = {90.0, -20.0};
  refined.record.source = "candidate";
  refined.record.type = RefineType::kMinor;
  refined.record.score = 0.61;
  refined.record.folder = RunDirectory::view_folder_name(1, refined.record.angles);
  refined.record.seconds = {{"plan", 0.125}, {"sampler", 3.5}, {"fusion", 1.0 / 3.0}};
  refined.record.bini_outer_iterations = 7;
  refined.record.bini_converged = true;
  refined.record.patch_vertices = 1234;
  refined.record.vertices_moved = 567;
  refined.record.faces_cap_hit = true;
  refined.record.mesh_faces = 6000;
  refined.camera = {90.0, -20.0, 1.75, 0.5625, 128, 96};
  refined.has_patch = true;
  c.views = {skipped, refined};
  return c;
}

void expect_same_record(const RefineViewRecord& a, const RefineViewRecord& b) {
  EXPECT_EQ(a.order, b.order);
  EXPECT_EQ(a.angles, b.angles);
  EXPECT_EQ(a.source, b.source);
  EXPECT_EQ(a.type, b.type);
  EXPECT_EQ(a.score, b.score);
  EXPECT_EQ(a.folder, b.folder);
  EXPECT_EQ(a.seconds, b.seconds);
  EXPECT_EQ(a.bini_outer_iterations, b.bini_outer_iterations);
  EXPECT_EQ(a.bini_converged, b.bini_converged);
  EXPECT_EQ(a.patch_vertices, b.patch_vertices);
  EXPECT_EQ(a.vertices_moved, b.vertices_moved);
  EXPECT_EQ(a.faces_cap_hit, b.faces_cap_hit);
  EXPECT_EQ(a.mesh_faces, b.mesh_faces);
}

void expect_same_camera(const Camera& a, const Camera& b) {
  EXPECT_EQ(a.yaw_deg, b.yaw_deg);
  EXPECT_EQ(a.pitch_deg, b.pitch_deg);
  EXPECT_EQ(a.distance, b.distance);
  EXPECT_EQ(a.half_extent, b.half_extent);
  EXPECT_EQ(a.width, b.width);
  EXPECT_EQ(a.height, b.height);
}

TEST(RunDirectory, RecordsRoundTripFieldForField) {
  const RunDirectory run(temp_dir("records"));
  EXPECT_FALSE(run.read_checkpoint("test"));  // none written yet
  const RunCheckpoint c = two_views();
  run.write_records(c);

  const std::optional<RunCheckpoint> back = run.read_checkpoint("test");
  ASSERT_TRUE(back);
  EXPECT_EQ(back->next_order, 2);
  EXPECT_EQ(back->refined_count, 1);
  EXPECT_TRUE(back->geometry_changed);
  EXPECT_EQ(back->last_fusion_order, 1);
  EXPECT_EQ(back->planner, c.planner);
  ASSERT_EQ(back->views.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    expect_same_record(back->views[i].record, c.views[i].record);
    expect_same_camera(back->views[i].camera, c.views[i].camera);
    EXPECT_EQ(back->views[i].has_patch, c.views[i].has_patch);
  }

  // views.json: every record, the refined one with its camera; the skipped one has none.
  const nlohmann::json views = nlohmann::json::parse(text_of(run.views_json()));
  ASSERT_EQ(views.size(), 2u);
  EXPECT_FALSE(views[0].contains("camera"));
  EXPECT_EQ(views[1].at("folder").get<std::string>(), "01_+090_-20");
  EXPECT_EQ(views[1].at("yaw").get<double>(), 90.0);
  EXPECT_EQ(views[1].at("type").get<std::string>(), "minor");
  expect_same_record(record_from_json(views[1]), c.views[1].record);
  expect_same_camera(camera_from_json(views[1].at("camera"), "views.json"), c.views[1].camera);

  // cameras.json: the refined views' cameras in the one camera format, named by folder.
  const std::vector<NamedCamera> cameras = read_cameras(run.root());
  ASSERT_EQ(cameras.size(), 1u);
  EXPECT_EQ(cameras[0].view, "01_+090_-20");
  expect_same_camera(cameras[0].camera, c.views[1].camera);

  // The files are what checkpoint_to_json gives, as the loop has always written them.
  EXPECT_EQ(text_of(run.checkpoint()), checkpoint_to_json(c).dump(2) + "\n");

  // A damaged checkpoint is refused with the file's name and the command.
  std::ofstream(run.checkpoint()) << "{\"format\": 2, \"next_";
  const std::string m = refusal([&] { (void)run.read_checkpoint("report"); });
  EXPECT_EQ(m.rfind("report: '" + run.checkpoint().string() + "' is damaged (", 0), 0u) << m;
  fs::remove_all(run.root());
}

// A run directory set up by prepare(), as refine does before its first view.
struct Started {
  explicit Started(RunDirectory r) : run(std::move(r)) {}
  RunDirectory run;
  RefineConfig config;
  std::string hash = "00000000000000aa";
};

Started start(const std::string& name) {
  Started s(RunDirectory(temp_dir(name) / "run"));
  s.config.run.resolution = 128;
  s.config.sampler.steps = 4;
  RefineOptions fresh;
  fresh.input_name = "a.obj";
  EXPECT_FALSE(s.run.prepare(s.config, fresh, s.hash));  // nothing to resume
  return s;
}

TEST(RunDirectory, PrepareWritesTheRecordOfWhatItWasMadeFrom) {
  const Started s = start("prepare");
  ASSERT_TRUE(s.run.is_run());
  const nlohmann::json run = nlohmann::json::parse(text_of(s.run.run_json()));
  EXPECT_EQ(run.at("format").get<int>(), 1);
  EXPECT_EQ(run.at("input").at("name").get<std::string>(), "a.obj");
  EXPECT_EQ(run.at("input").at("hash").get<std::string>(), s.hash);
  EXPECT_EQ(run.at("config_hash").get<std::string>(), config_fingerprint(s.config));
  EXPECT_EQ(text_of(s.run.config_yaml()), config_to_yaml(s.config));
  // Nothing else yet: no view, no checkpoint (the probe is gone).
  std::vector<std::string> names;
  for (const fs::directory_entry& e : fs::directory_iterator(s.run.root())) {
    names.push_back(e.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"config.yaml", "run.json"}));
  fs::remove_all(s.run.root().parent_path());
}

TEST(RunDirectory, ForeignRunCheckRefusesAnotherInputOrConfigAndAcceptsItsOwn) {
  const Started s = start("foreign");
  // Its own input and config: accepted, and a resume there finds an empty checkpoint.
  EXPECT_NO_THROW(s.run.check_same_run(s.config, "a.obj", s.hash));
  RefineOptions resume;
  resume.resume = true;
  resume.input_name = "a.obj";
  const std::optional<RunCheckpoint> cp = s.run.prepare(s.config, resume, s.hash);
  ASSERT_TRUE(cp);
  EXPECT_EQ(cp->next_order, 0);
  EXPECT_TRUE(cp->views.empty());
  // The thread count and the server's address change nothing a run computes.
  RefineConfig elsewhere = s.config;
  elsewhere.run.threads = 3;
  elsewhere.run.endpoint = "http://127.0.0.1:9";
  EXPECT_NO_THROW(s.run.check_same_run(elsewhere, "a.obj", s.hash));

  // Another input: the message names both inputs and hashes and what to give instead.
  const std::string root = s.run.root().string();
  EXPECT_EQ(refusal([&] { s.run.check_same_run(s.config, "b.obj", "00000000000000bb"); }),
            "refine --resume: the run directory '" + root +
                "' was made from 'a.obj' (hash 00000000000000aa), not 'b.obj' (hash "
                "00000000000000bb); give that input or a new run directory");
  // The same input, changed since.
  EXPECT_EQ(refusal([&] { s.run.check_same_run(s.config, "a.obj", "00000000000000cc"); }),
            "refine --resume: the run directory '" + root +
                "' was made from 'a.obj' (hash 00000000000000aa), and that input has changed "
                "since (hash 00000000000000cc now); give a new run directory");
  // Another config: every differing key with its old and new value.
  RefineConfig changed = s.config;
  changed.sampler.steps = 5;
  changed.run.resolution = 256;
  EXPECT_EQ(refusal([&] { s.run.check_same_run(changed, "a.obj", s.hash); }),
            "refine --resume: the config differs from the one the run in '" + root +
                "' was started with, in run.resolution (128 then, 256 now), sampler.steps (4 "
                "then, 5 now); resume without config options to reuse its config.yaml, or give a "
                "new run directory");
  // prepare() makes the same check before it resumes, and leaves the directory as it was.
  resume.input_name = "b.obj";
  EXPECT_NE(refusal([&] {
              (void)s.run.prepare(s.config, resume, "00000000000000bb");
            }).find("not 'b.obj'"),
            std::string::npos);
  EXPECT_TRUE(s.run.is_run());

  // A damaged run.json is named as such.
  std::ofstream(s.run.run_json()) << "{\"input\": ";
  EXPECT_NE(refusal([&] {
              s.run.check_same_run(s.config, "a.obj", s.hash);
            }).find("'" + s.run.run_json().string() + "' is damaged"),
            std::string::npos);
  fs::remove_all(s.run.root().parent_path());
}

TEST(RunDirectory, ResumeDiscardsWhatTheCheckpointDoesNotList) {
  const Started s = start("discard");
  RunCheckpoint c = two_views();
  fs::create_directories(s.run.view(c.views[1].record.folder).path());
  s.run.write_records(c);
  // A view folder renamed into place before the kill that lost its checkpoint, and a temporary
  // folder of an atomic write: both go; the listed view and unrelated files stay.
  fs::create_directories(s.run.view("02_+180_+00").path());
  fs::create_directories(s.run.root() / ".02_+180_+00.tmp-7-1");
  std::ofstream(s.run.root() / "notes.txt") << "mine";
  RefineOptions resume;
  resume.resume = true;
  resume.input_name = "a.obj";
  const std::optional<RunCheckpoint> back = s.run.prepare(s.config, resume, s.hash);
  ASSERT_TRUE(back);
  EXPECT_EQ(back->views.size(), 2u);
  EXPECT_TRUE(fs::is_directory(s.run.view("01_+090_-20").path()));
  EXPECT_FALSE(fs::exists(s.run.view("02_+180_+00").path()));
  EXPECT_FALSE(fs::exists(s.run.root() / ".02_+180_+00.tmp-7-1"));
  EXPECT_TRUE(fs::exists(s.run.root() / "notes.txt"));
  fs::remove_all(s.run.root().parent_path());
}

}  // namespace
}  // namespace e3d
