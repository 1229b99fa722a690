// Rendering the real assets read by the IO stage: every material shows up, textures are sampled
// with their sampler's wrap mode, and a file round trip renders identically.

#include <gtest/gtest.h>

#include <unistd.h>
#include <cmath>
#include <filesystem>
#include <set>

#include "core/camera.hpp"
#include "core/transform.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"
#include "views/presets.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

const fs::path kData = E3D_TEST_DATA_DIR;

Mesh load_normalized(const fs::path& path) {
  Mesh m = read_mesh(path);
  normalize_mesh(m);
  return m;
}

double colour_stddev(const std::vector<Eigen::Vector3f>& colours) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& c : colours) mean += c.cast<double>();
  mean /= static_cast<double>(colours.size());
  double var = 0.0;
  for (const auto& c : colours) var += (c.cast<double>() - mean).squaredNorm();
  return std::sqrt(var / static_cast<double>(colours.size()));
}

TEST(RenderAssets, CesiumMilkTruckShowsEveryMaterial) {
  const Mesh truck = load_normalized(kData / "CesiumMilkTruck" / "CesiumMilkTruck.glb");
  ASSERT_EQ(truck.materials.size(), 4u);
  const MeshRenderer renderer(truck);
  std::vector<std::vector<Eigen::Vector3f>> per_material(truck.materials.size());
  for (const ViewAngles& v : main_schedule()) {
    const GBuffer g = renderer.render(fit_camera(truck, v.yaw_deg, v.pitch_deg, 128, 128));
    for (int y = 0; y < 128; ++y) {
      for (int x = 0; x < 128; ++x) {
        const int f = g.face_at(y, x);
        if (f < 0) continue;
        const float* c = g.color.pixel(y, x);
        per_material[static_cast<std::size_t>(truck.material_of(static_cast<std::size_t>(f)))]
            .push_back({c[0], c[1], c[2]});
      }
    }
  }
  for (std::size_t m = 0; m < truck.materials.size(); ++m) {
    const Material& mat = truck.materials[m];
    ASSERT_GT(per_material[m].size(), 20u) << "material '" << mat.name << "' never rendered";
    if (mat.base_color_texture) {
      // Textured: colours vary across the surface.
      EXPECT_GT(colour_stddev(per_material[m]), 0.05) << mat.name;
    } else {
      // Untextured: every pixel is exactly the base-colour factor.
      for (const auto& c : per_material[m]) {
        ASSERT_LT((c - mat.base_color_factor.head<3>()).norm(), 1e-5f) << mat.name;
      }
    }
  }
}

TEST(RenderAssets, BoxTexturedRepeatsItsTextureOutsideTheUnitSquare) {
  // BoxTextured's UVs reach beyond 1 with REPEAT: the rendered face must equal the texture
  // sampled at the wrapped UVs, which differs from a clamped lookup.
  Mesh box = load_normalized(kData / "BoxTextured" / "BoxTextured.glb");
  ASSERT_EQ(box.materials[0].wrap_u, WrapMode::kRepeat);
  const GBuffer repeat = render_gbuffer(box, fit_camera(box, 30, 30, 128, 128));
  box.materials[0].wrap_u = box.materials[0].wrap_v = WrapMode::kClamp;
  const GBuffer clamp = render_gbuffer(box, fit_camera(box, 30, 30, 128, 128));
  double diff = 0.0;
  int count = 0;
  for (int y = 0; y < 128; ++y) {
    for (int x = 0; x < 128; ++x) {
      if (repeat.face_at(y, x) < 0) continue;
      for (int c = 0; c < 3; ++c)
        diff += std::abs(repeat.color.at(y, x, c) - clamp.color.at(y, x, c));
      ++count;
    }
  }
  ASSERT_GT(count, 1000);
  EXPECT_GT(diff / count, 0.05);  // the wrap mode changes what is seen
}

TEST(RenderAssets, GlbRoundTripRendersIdentically) {
  const Mesh spot = read_mesh(fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
  const fs::path out =
      fs::temp_directory_path() / ("e3d_render_roundtrip_" + std::to_string(::getpid()) + ".glb");
  write_glb(out, spot);
  Mesh back = read_mesh(out);
  fs::remove(out);
  Mesh a = spot;
  const Similarity s = normalize_mesh(a);
  apply_similarity(back, s);
  const Camera cam = fit_camera(a, 45, 20, 192, 192);
  const GBuffer ga = render_gbuffer(a, cam);
  const GBuffer gb = render_gbuffer(back, cam);
  double max_diff = 0.0;
  for (std::size_t i = 0; i < ga.color.data().size(); ++i) {
    max_diff =
        std::max(max_diff, static_cast<double>(std::abs(ga.color.data()[i] - gb.color.data()[i])));
  }
  // 8-bit texture written back exactly; positions are float-identical.
  EXPECT_LT(max_diff, 1e-5);
}

}  // namespace
}  // namespace e3d
