// Resume equivalence, refusals and the exact files of the run directory (issue 6): a run stopped
// after its 2nd view and resumed ends with the same model, byte for byte, as an uninterrupted one.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "../temp_dir.hpp"
#include "core/error.hpp"
#include "io/mesh_io.hpp"
#include "pipeline/refine.hpp"
#include "pipeline/run_state.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

const fs::path kSpot = fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj";

fs::path temp_dir(const std::string& name) {
  return testing_fixture::fresh_dir("e3d_resume", name, false);
}

// The resume case: 128 px views, at most 4 of them, with a small fusion and export.
RefineConfig small_config() {
  RefineConfig c;
  c.run.resolution = 128;
  c.run.max_views = 4;
  c.views.planner.pool_size = 20;
  c.views.planner.scoring_resolution = 64;
  c.sampler.steps = 4;
  c.fusion.poisson.sample_points = 20'000;
  c.fusion.poisson.octree_depth = 6;
  c.output.options.export_faces = 1500;
  c.output.options.atlas.resolution = c.output.options.bake.resolution = 256;
  // Views 3 and 4 (scores ≈ 0.6) become minor: the resumed views then refine inside masks that
  // the restored planner's refined set decides.
  c.views.planner.thresholds.significant = 0.7;
  return c;
}

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

nlohmann::json read_json(const fs::path& p) { return nlohmann::json::parse(file_bytes(p)); }

struct StopHere : std::runtime_error {
  StopHere() : std::runtime_error("stopped by the test") {}
};

// Largest |a − b| over positions and texels (+inf when the layouts differ).
double max_difference(const Mesh& a, const Mesh& b) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (a.positions.size() != b.positions.size() || a.faces != b.faces ||
      a.materials.size() != b.materials.size()) {
    return kInf;
  }
  double d = 0.0;
  for (std::size_t i = 0; i < a.positions.size(); ++i) {
    d = std::max(d, static_cast<double>((a.positions[i] - b.positions[i]).cwiseAbs().maxCoeff()));
  }
  for (std::size_t m = 0; m < a.materials.size(); ++m) {
    const auto& ta = a.materials[m].base_color_texture;
    const auto& tb = b.materials[m].base_color_texture;
    if (!ta || !tb) {
      if (ta != tb) return kInf;
      continue;
    }
    if (ta->data().size() != tb->data().size()) return kInf;
    for (std::size_t i = 0; i < ta->data().size(); ++i) {
      d = std::max(d, static_cast<double>(std::abs(ta->data()[i] - tb->data()[i])));
    }
  }
  return d;
}

TEST(RunState, RawMeshAndImageRoundTripExactly) {
  const fs::path d = temp_dir("raw");
  fs::create_directories(d);
  Mesh spot = read_mesh(kSpot);
  spot.colors.assign(spot.positions.size(), Eigen::Vector3f(0.1f, 0.2f, 0.3f));
  compute_vertex_normals(spot);  // the OBJ has none; fused meshes have them
  ASSERT_TRUE(spot.has_uvs() && spot.has_normals());
  ASSERT_TRUE(spot.materials.at(0).base_color_texture);
  write_raw_mesh(d / "m.rawmesh", spot);
  const Mesh back = read_raw_mesh(d / "m.rawmesh");
  EXPECT_EQ(back.positions, spot.positions);
  EXPECT_EQ(back.faces, spot.faces);
  EXPECT_EQ(back.uvs, spot.uvs);
  EXPECT_EQ(back.uv_faces, spot.uv_faces);
  EXPECT_EQ(back.normals, spot.normals);
  EXPECT_EQ(back.normal_faces, spot.normal_faces);
  EXPECT_EQ(back.colors, spot.colors);
  EXPECT_EQ(back.face_materials, spot.face_materials);
  ASSERT_EQ(back.materials.size(), spot.materials.size());
  EXPECT_EQ(back.materials[0].name, spot.materials[0].name);
  EXPECT_EQ(*back.materials[0].base_color_texture, *spot.materials[0].base_color_texture);
  EXPECT_EQ(mesh_fingerprint(back), mesh_fingerprint(spot));

  // A depth-like image with +inf background and values that 8 or 16 bits would round.
  Image depth(5, 7, 1, std::numeric_limits<float>::infinity());
  depth.at(2, 3) = 1.0f / 3.0f;
  depth.at(4, 6) = 1e-30f;
  write_raw_image(d / "i.rawimg", depth);
  EXPECT_EQ(read_raw_image(d / "i.rawimg"), depth);

  // A damaged file is refused with its name, not read as garbage.
  const std::string bytes = file_bytes(d / "m.rawmesh");
  std::ofstream(d / "cut.rawmesh", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  try {
    (void)read_raw_mesh(d / "cut.rawmesh");
    ADD_FAILURE() << "a truncated mesh was read";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cut.rawmesh"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)read_raw_image(d / "m.rawmesh"), InputError);
  fs::remove_all(d);
}

TEST(RunState, FingerprintsSeeOneTexelAndOneKey) {
  const Mesh spot = read_mesh(kSpot);
  const std::string h = mesh_fingerprint(spot);
  EXPECT_EQ(h.size(), 16u);
  Mesh moved = spot;
  moved.positions[17].x() += 1e-6f;
  EXPECT_NE(mesh_fingerprint(moved), h);
  Mesh texel = spot;
  auto tex = std::make_shared<Image>(*spot.materials[0].base_color_texture);
  tex->at(10, 10, 1) += 1.0f / 255.0f;
  texel.materials[0].base_color_texture = tex;
  EXPECT_NE(mesh_fingerprint(texel), h);

  RefineConfig a = small_config();
  RefineConfig b = a;
  EXPECT_EQ(config_fingerprint(a), config_fingerprint(b));
  EXPECT_TRUE(differing_config_keys(a, b).empty());
  b.views.planner.mask.tau = 0.4;
  b.run.max_views = 5;
  EXPECT_NE(config_fingerprint(a), config_fingerprint(b));
  EXPECT_EQ(differing_config_keys(a, b), (std::vector<std::string>{"run.max_views", "views.tau"}));
}

// The test: stopped after the 2nd finished view (an exception from the callback, as a
// kill would leave it, plus the debris of a kill between a view folder and its checkpoint), then
// resumed: the same GLB, byte for byte, as the uninterrupted run. Then a resume of the finished run
// exports again and gives the same file.
TEST(Resume, StoppedAfterTwoViewsThenResumedGivesTheSameModel) {
  const Mesh spot = read_mesh(kSpot);
  const RefineConfig config = small_config();
  RefineOptions resume;
  resume.resume = true;
  resume.input_name = kSpot.string();

  const fs::path full = temp_dir("full");
  const RefineResult a = refine_mesh(spot, config, full, {}, {false, kSpot.string()});
  ASSERT_EQ(a.views.size(), 4u);

  const fs::path stopped = temp_dir("stopped");
  RefineCallbacks stop;
  int finished = 0;
  stop.view_finished = [&](const RefineViewRecord&) {
    if (++finished == 2) throw StopHere();
  };
  EXPECT_THROW((void)refine_mesh(spot, config, stopped, stop, {false, kSpot.string()}), StopHere);
  const nlohmann::json cp = read_json(stopped / "checkpoint.json");
  EXPECT_EQ(cp.at("next_order").get<int>(), 2);
  EXPECT_EQ(cp.at("views").size(), 2u);
  EXPECT_FALSE(fs::exists(stopped / "refined.glb"));
  // A kill after the 3rd view's folder was renamed into place but before its checkpoint, and one
  // in the middle of an atomic write: both must be discarded and redone.
  const std::string third = a.views[2].folder;
  ASSERT_FALSE(third.empty());
  fs::create_directories(stopped / third);
  std::ofstream(stopped / third / "junk.txt") << "half a view";
  fs::create_directories(stopped / ("." + third + ".tmp-1-2"));

  std::vector<RefineViewRecord> restored;
  RefineCallbacks watch;
  watch.resumed = [&](const std::vector<RefineViewRecord>& done) { restored = done; };
  const RefineResult b = refine_mesh(spot, config, stopped, watch, resume);
  EXPECT_EQ(b.resumed_views, 2);
  EXPECT_FALSE(b.was_complete);
  ASSERT_EQ(restored.size(), 2u);
  EXPECT_EQ(restored[1].folder, a.views[1].folder);
  ASSERT_EQ(b.views.size(), a.views.size());
  for (std::size_t i = 0; i < a.views.size(); ++i) {
    EXPECT_EQ(b.views[i].folder, a.views[i].folder);
    EXPECT_EQ(b.views[i].score, a.views[i].score) << "view " << i;
    EXPECT_EQ(b.views[i].mesh_faces, a.views[i].mesh_faces) << "view " << i;
  }
  EXPECT_FALSE(fs::exists(stopped / third / "junk.txt"));
  EXPECT_FALSE(fs::exists(stopped / ("." + third + ".tmp-1-2")));
  EXPECT_EQ(max_difference(a.mesh, b.mesh), 0.0);
  const std::string glb_a = file_bytes(full / "refined.glb");
  EXPECT_GT(glb_a.size(), 1000u);
  EXPECT_TRUE(glb_a == file_bytes(stopped / "refined.glb")) << "the resumed GLB differs";
  for (const RefineViewRecord& v : a.views) {
    EXPECT_TRUE(file_bytes(full / v.folder / "mesh.ply") ==
                file_bytes(stopped / v.folder / "mesh.ply"))
        << v.folder;
  }
  // Only the last fusion's raw mesh is kept (a resume reads no other).
  EXPECT_FALSE(fs::exists(full / a.views[2].folder / "mesh.rawmesh"));
  EXPECT_TRUE(file_bytes(full / a.views[3].folder / "mesh.rawmesh") ==
              file_bytes(stopped / a.views[3].folder / "mesh.rawmesh"));

  // Resuming a finished run: nothing left to refine, the same export again.
  fs::remove(full / "refined.glb");
  fs::copy_file(stopped / "refined.glb", full / "refined.glb");
  const RefineResult c = refine_mesh(spot, config, full, {}, resume);
  EXPECT_TRUE(c.was_complete);
  EXPECT_EQ(c.resumed_views, 4);
  EXPECT_EQ(c.views.size(), 4u);
  EXPECT_TRUE(glb_a == file_bytes(full / "refined.glb"));
  fs::remove_all(full);
  fs::remove_all(stopped);
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no InputError)";
}

// A run directory stopped before its first view (run.json and config.yaml only) is enough to
// check the refusals, which come before any view.
TEST(Resume, RefusesAnotherInputOrConfig) {
  const Mesh spot = read_mesh(kSpot);
  const RefineConfig config = small_config();
  const fs::path d = temp_dir("refuse");
  RefineCallbacks stop;
  stop.view_started = [](int, const PlannedView&) { throw StopHere(); };
  EXPECT_THROW((void)refine_mesh(spot, config, d, stop, {false, "a.obj"}), StopHere);
  ASSERT_TRUE(fs::exists(d / "run.json"));
  const std::string hash = read_json(d / "run.json").at("input").at("hash").get<std::string>();
  EXPECT_EQ(hash, mesh_fingerprint(spot));

  Mesh other = spot;
  other.positions[0].y() += 0.01f;
  std::string m = message_of([&] { (void)refine_mesh(other, config, d, {}, {true, "b.obj"}); });
  EXPECT_NE(m.find("was made from 'a.obj' (hash " + hash + "), not 'b.obj'"), std::string::npos)
      << m;
  m = message_of([&] { (void)refine_mesh(other, config, d, {}, {true, "a.obj"}); });
  EXPECT_NE(m.find("has changed since"), std::string::npos) << m;

  RefineConfig changed = config;
  changed.views.planner.mask.tau = 0.4;
  changed.sampler.steps = 5;
  m = message_of([&] { (void)refine_mesh(spot, changed, d, {}, {true, "a.obj"}); });
  EXPECT_NE(m.find("sampler.steps (4 then, 5 now)"), std::string::npos) << m;
  EXPECT_NE(m.find("views.tau"), std::string::npos) << m;
  EXPECT_EQ(m.find("run.max_views"), std::string::npos) << m;

  // Without --resume a used directory is refused, with a hint.
  m = message_of([&] { (void)refine_mesh(spot, config, d, {}, {false, "a.obj"}); });
  EXPECT_NE(m.find("not empty"), std::string::npos) << m;
  EXPECT_NE(m.find("--resume"), std::string::npos) << m;

  // A directory that no run made.
  const fs::path foreign = temp_dir("foreign");
  fs::create_directories(foreign);
  std::ofstream(foreign / "notes.txt") << "mine";
  m = message_of([&] { (void)refine_mesh(spot, config, foreign, {}, {true, "a.obj"}); });
  EXPECT_NE(m.find("not a run directory"), std::string::npos) << m;
  EXPECT_TRUE(fs::exists(foreign / "notes.txt"));

  // A damaged checkpoint.
  std::ofstream(d / "checkpoint.json") << "{\"format\": 1, \"next_order\": ";
  m = message_of([&] { (void)refine_mesh(spot, config, d, {}, {true, "a.obj"}); });
  EXPECT_NE(m.find("checkpoint.json"), std::string::npos) << m;
  fs::remove_all(d);
  fs::remove_all(foreign);
}

TEST(Resume, UnwritableRunDirectoryIsAnIoErrorBeforeAnyView) {
  const Mesh spot = read_mesh(kSpot);
  const fs::path d = temp_dir("unwritable");
  fs::create_directories(d);
  std::ofstream(d / "file") << "x";
  bool started = false;
  RefineCallbacks cb;
  cb.view_started = [&](int, const PlannedView&) { started = true; };
  try {
    (void)refine_mesh(spot, small_config(), d / "file" / "run", cb);
    ADD_FAILURE() << "no error";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find((d / "file" / "run").string()), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(started);
  fs::remove_all(d);
}

// --resume on a missing directory starts a fresh run there (so scripts can always pass it).
TEST(Resume, MissingDirectoryStartsAFreshRun) {
  const Mesh spot = read_mesh(kSpot);
  RefineConfig config = small_config();
  config.run.max_views = 1;
  config.run.texture_only = true;
  const fs::path d = temp_dir("missing");
  const RefineResult r = refine_mesh(spot, config, d, {}, {true, "spot"});
  EXPECT_EQ(r.resumed_views, 0);
  EXPECT_EQ(r.views.size(), 1u);
  EXPECT_TRUE(fs::exists(d / "refined.glb"));
  EXPECT_EQ(read_json(d / "checkpoint.json").at("refined_count").get<int>(), 1);
  fs::remove_all(d);
}

// A run killed while it set its directory up (after config.yaml, before run.json; or while the
// write probe existed) left no record: --resume starts it afresh instead of refusing a directory
// it does not recognize. Anything else in such a directory is still refused.
TEST(Resume, DirectoryLeftBeforeRunJsonStartsAfresh) {
  const Mesh spot = read_mesh(kSpot);
  RefineConfig config = small_config();
  config.run.max_views = 1;
  config.run.texture_only = true;
  const fs::path d = temp_dir("setup_debris");
  fs::create_directories(d);
  std::ofstream(d / "config.yaml") << "run:\n  seed: 1\n";
  std::ofstream(d / ".e3d-write-probe-123") << "x";
  std::ofstream(d / ".run.json.tmp-123-1") << "{\"form";
  EXPECT_NE(message_of([&] {
              (void)refine_mesh(spot, config, d, {}, {false, "spot"});
            }).find("not empty"),
            std::string::npos);
  const RefineResult r = refine_mesh(spot, config, d, {}, {true, "spot"});
  EXPECT_EQ(r.resumed_views, 0);
  EXPECT_TRUE(fs::exists(d / "run.json"));
  EXPECT_FALSE(fs::exists(d / ".e3d-write-probe-123"));
  EXPECT_FALSE(fs::exists(d / ".run.json.tmp-123-1"));
  EXPECT_EQ(read_json(d / "checkpoint.json").at("refined_count").get<int>(), 1);

  const fs::path foreign = temp_dir("setup_debris_foreign");
  fs::create_directories(foreign);
  std::ofstream(foreign / "config.yaml") << "run:\n  seed: 1\n";
  std::ofstream(foreign / "notes.txt") << "mine";
  EXPECT_NE(message_of([&] {
              (void)refine_mesh(spot, config, foreign, {}, {true, "spot"});
            }).find("not a run directory"),
            std::string::npos);
  EXPECT_TRUE(fs::exists(foreign / "notes.txt"));
  fs::remove_all(d);
  fs::remove_all(foreign);
}

}  // namespace
}  // namespace e3d
