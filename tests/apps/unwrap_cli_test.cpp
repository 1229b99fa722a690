// `elevate3d unwrap` end to end (issue 18) on the bundled example: renders of the result against
// the input's, progress output on a terminal and elsewhere, refusals; and the Khronos validator
// on the GLBs that degrade, refine and unwrap write (required: fails when it cannot run).
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <string>

#include "../gltf_validator.hpp"
#include "../temp_dir.hpp"
#include "core/camera.hpp"
#include "core/image.hpp"
#include "eval/image_metrics.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"
#include "run_cli.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using testing_cli::q;
using testing_cli::run_cli;

const std::string kSpot = std::string(E3D_EXAMPLES_DIR) + "/spot/spot.obj";

fs::path fresh_dir(const std::string& name) {
  return testing_fixture::fresh_dir("e3d_unwrap_cli", name);
}

// The worst PSNR over 6 views at 256² of `b`'s colour renders against `a`'s, over a's
// foreground (both in a's frame; the cameras fitted to a).
double worst_render_psnr(const Mesh& a, const Mesh& b) {
  const MeshRenderer ra(a), rb(b);
  double worst = 1e9;
  for (const double yaw : {0.0, 60.0, 150.0, 240.0, 300.0}) {
    for (const double pitch : {15.0}) {
      const Camera cam = fit_camera(a, yaw, pitch, 256, 256);
      const GBuffer ga = ra.render(cam), gb = rb.render(cam);
      worst = std::min(worst, psnr(convert_channels(ga.color, 3), convert_channels(gb.color, 3),
                                   &ga.foreground));
    }
  }
  const Camera top = fit_camera(a, 0.0, 80.0, 256, 256);
  const GBuffer ga = ra.render(top), gb = rb.render(top);
  return std::min(
      worst, psnr(convert_channels(ga.color, 3), convert_channels(gb.color, 3), &ga.foreground));
}

TEST(UnwrapCli, NewAtlasKeepsTheLookWithAndWithoutDecimation) {
  const fs::path d = fresh_dir("ok");
  const Mesh input = read_mesh(kSpot);
  // Every face kept: the input's topology, new UVs, the texture baked at 1024².
  auto r =
      run_cli("unwrap " + q(kSpot) + " -o " + q(d / "spot_unwrapped.glb") + " --texture-size 1024");
  ASSERT_EQ(r.code, 0) << r.out;
  const Mesh same = read_mesh(d / "spot_unwrapped.glb");
  EXPECT_EQ(same.faces.size(), input.faces.size());
  ASSERT_EQ(same.materials.size(), 1u);
  ASSERT_TRUE(same.materials[0].base_color_texture);
  EXPECT_EQ(same.materials[0].base_color_texture->width(), 1024);
  for (const auto& uv : same.uvs) ASSERT_TRUE(uv.minCoeff() >= 0.0f && uv.maxCoeff() <= 1.0f);
  const double kept = worst_render_psnr(input, same);
  EXPECT_GE(kept, 30.0);
  // Not a terminal: one plain line per step.
  for (const char* step :
       {"unwrap: read", "unwrap: index", "unwrap: atlas", "unwrap: bake", "unwrap: write"}) {
    EXPECT_NE(r.out.find(step), std::string::npos) << step << "\n" << r.out;
  }
  EXPECT_EQ(r.out.find("unwrap: decimate"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find('\r'), std::string::npos);

  // Decimated to 2,000 faces with a 512² texture.
  r = run_cli("unwrap " + q(kSpot) + " -o " + q(d / "spot_2k.glb") +
              " --faces 2000 --texture-size 512");
  ASSERT_EQ(r.code, 0) << r.out;
  const Mesh small = read_mesh(d / "spot_2k.glb");
  EXPECT_LE(small.faces.size(), 2000u);
  EXPECT_GT(small.faces.size(), 1800u);
  EXPECT_EQ(small.materials[0].base_color_texture->width(), 512);
  const double decimated = worst_render_psnr(input, small);
  EXPECT_GE(decimated, 22.0);
  EXPECT_LT(decimated, kept);  // the coarser surface and texture cost something
  EXPECT_NE(r.out.find("unwrap: decimate"), std::string::npos) << r.out;
  std::printf("[ unwrap ] worst PSNR: all faces, 1024² %.2f dB; 2,000 faces, 512² %.2f dB\n", kept,
              decimated);

  // Both pass the Khronos validator.
  for (const char* f : {"spot_unwrapped.glb", "spot_2k.glb"}) {
    const testing_fixture::GltfValidation v = testing_fixture::validate_gltf(d / f);
    ASSERT_TRUE(v.ran) << v.output;
    EXPECT_EQ(v.errors, 0) << v.output;
  }
  fs::remove_all(d);
}

TEST(UnwrapCli, OnATerminalItDrawsABarWithStepsAndEta) {
  const fs::path d = fresh_dir("tty");
  // script(1) gives the command a pseudo-terminal; its output is the terminal's.
  const std::string cmd = "script -qec \"" + std::string(E3D_CLI) + " unwrap '" + kSpot + "' -o '" +
                          (d / "out.glb").string() + "' --texture-size 256\" /dev/null 2>&1";
  FILE* pipe = ::popen(cmd.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string out;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) out.append(buf, n);
  ASSERT_EQ(::pclose(pipe), 0) << out;
  EXPECT_NE(out.find("[----"), std::string::npos) << out;          // the bar, drawn empty first
  EXPECT_NE(out.find("step 4/5 bake"), std::string::npos) << out;  // k of N and the stage
  EXPECT_NE(out.find("\r\033[K"), std::string::npos) << out;       // redrawn in place
  EXPECT_NE(out.find("unwrap: atlas"), std::string::npos) << out;  // finished steps stay
  EXPECT_TRUE(fs::exists(d / "out.glb"));
  fs::remove_all(d);
}

TEST(UnwrapCli, BadInputIsRefused) {
  const fs::path d = fresh_dir("bad");
  auto r = run_cli("unwrap " + q(d / "missing.obj") + " -o " + q(d / "out.glb"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("missing.obj"), std::string::npos) << r.out;
  r = run_cli("unwrap " + q(kSpot) + " -o " + q(d / "out.ply"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(".glb or .obj"), std::string::npos) << r.out;
  r = run_cli("unwrap " + q(kSpot) + " -o " + q(d / "out.glb") + " --texture-size 8");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("--texture-size"), std::string::npos) << r.out;
  r = run_cli("unwrap " + q(kSpot) + " -o " + q(kSpot));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_FALSE(fs::exists(d / "out.glb"));
  fs::remove_all(d);
}

// The GLBs of the three commands that write models, on the bundled example at small settings.
TEST(GltfValidator, DegradeRefineAndUnwrapOutputsHaveNoErrors) {
  const fs::path d = fresh_dir("validator");
  auto r = run_cli("degrade " + q(kSpot) + " -o " + q(d / "lq.glb"));
  ASSERT_EQ(r.code, 0) << r.out;
  r = run_cli("refine " + q(d / "lq.glb") + " -o " + q(d / "refined.glb") +
              " --quiet --resolution 64 --max-views 2 --set sampler.steps=6"
              " --set fusion.points=20000 --set fusion.octree_depth=6 --export-faces 1500"
              " --set export.resolution=256");
  ASSERT_EQ(r.code, 0) << r.out;
  r = run_cli("unwrap " + q(d / "refined.glb") + " -o " + q(d / "unwrapped.glb") +
              " --faces 1000 --texture-size 256");
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f : {"lq.glb", "refined.glb", "unwrapped.glb"}) {
    const testing_fixture::GltfValidation v = testing_fixture::validate_gltf(d / f);
    ASSERT_TRUE(v.ran) << v.output;
    EXPECT_EQ(v.errors, 0) << f << ": " << v.output;
    std::printf("[ validator ] %s: %d errors, %d warnings\n", f, v.errors, v.warnings);
  }
  fs::remove_all(d);
}

}  // namespace
}  // namespace e3d
