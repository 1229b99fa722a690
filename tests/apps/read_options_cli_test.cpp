// The read options every model-reading command shares (apps/read_options.cpp): a model whose
// buffer lies outside its folder is refused by `info` and `render` with exit code 1 and a message
// naming the reference and the flag, and read with --allow-external-files; the size limits are
// flags whose refusals name them; every command that reads models has the three flags, degrade,
// benchmark and refine with lower --max-faces defaults.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "../temp_dir.hpp"
#include "run_cli.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using testing_cli::q;
using testing_cli::run_cli;

const fs::path kSpot = fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj";

// <d>/model/m.gltf: one triangle whose buffer is <d>/outside/secret.bin, named "../outside/...".
fs::path escaping_model(const fs::path& d) {
  fs::create_directories(d / "model");
  fs::create_directories(d / "outside");
  const float pos[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  std::ofstream(d / "outside" / "secret.bin", std::ios::binary)
      .write(reinterpret_cast<const char*>(pos), sizeof pos);
  const nlohmann::json j = {
      {"asset", {{"version", "2.0"}}},
      {"buffers", {{{"byteLength", 36}, {"uri", "../outside/secret.bin"}}}},
      {"bufferViews", {{{"buffer", 0}, {"byteLength", 36}}}},
      {"accessors", {{{"bufferView", 0}, {"componentType", 5126}, {"count", 3}, {"type", "VEC3"}}}},
      {"meshes", {{{"primitives", {{{"attributes", {{"POSITION", 0}}}}}}}}},
      {"nodes", {{{"mesh", 0}}}},
      {"scenes", {{{"nodes", {0}}}}}};
  std::ofstream(d / "model" / "m.gltf") << j.dump();
  return d / "model" / "m.gltf";
}

TEST(ReadOptionsCli, ReferenceOutsideTheFolderIsRefusedUnlessAllowed) {
  const fs::path d = testing_fixture::fresh_dir("e3d_readopt_cli", "escape");
  const fs::path m = escaping_model(d);
  auto r = run_cli("info " + q(m));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("buffers[0].uri '../outside/secret.bin'"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("--allow-external-files"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("faces 1"), std::string::npos) << r.out;
  r = run_cli("render " + q(m) + " -o " + q(d / "views") + " --resolution 32 --views 0,0");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("'../outside/secret.bin'"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d / "views"));

  r = run_cli("info " + q(m) + " --allow-external-files");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("faces 1"), std::string::npos) << r.out;
  fs::remove_all(d);
}

TEST(ReadOptionsCli, LimitsAreFlagsNamedByTheirRefusals) {
  auto r = run_cli("info " + q(kSpot) + " --max-faces 1000");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("limit of 1000 (max_faces, --max-faces raises it)"), std::string::npos)
      << r.out;
  r = run_cli("info " + q(kSpot) + " --max-texture-pixels 4096");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("--max-texture-pixels raises it"), std::string::npos) << r.out;
  EXPECT_EQ(run_cli("info " + q(kSpot) + " --max-faces 0").code, 1);
  EXPECT_EQ(run_cli("info " + q(kSpot) + " --max-texture-pixels 1e12").code, 1);
  EXPECT_EQ(run_cli("info " + q(kSpot) + " --max-faces 100000").code, 0);
}

TEST(ReadOptionsCli, EveryCommandThatReadsModelsHasTheFlags) {
  for (const char* command : {"info", "render", "degrade", "refine", "eval", "benchmark"}) {
    const auto r = run_cli(std::string(command) + " --help");
    EXPECT_EQ(r.code, 0) << command;
    for (const char* flag : {"--allow-external-files", "--max-faces", "--max-texture-pixels"}) {
      EXPECT_NE(r.out.find(flag), std::string::npos) << command << " lacks " << flag;
    }
  }
  // The commands whose memory grows fastest with the face count refuse large inputs sooner.
  EXPECT_NE(run_cli("degrade --help").out.find("POSITIVE=2000000"), std::string::npos);
  EXPECT_NE(run_cli("benchmark --help").out.find("POSITIVE=2000000"), std::string::npos);
  EXPECT_NE(run_cli("refine --help").out.find("POSITIVE=10000000"), std::string::npos);
  EXPECT_NE(run_cli("info --help").out.find("POSITIVE=33554432"), std::string::npos);
}

}  // namespace
}  // namespace e3d
