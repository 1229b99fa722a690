#include <gtest/gtest.h>

#include <ostream>
#include <set>

#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/primitives.hpp"
#include "io/io_test_util.hpp"
#include "io/mesh_io.hpp"

namespace e3d {
namespace {

using namespace e3d::test;

// Same materials: count, names, factors, wrap modes, texture presence, and texels equal for
// 8-bit textures (every asset's texture is 8-bit, so equality is exact).
void expect_same_materials(const Mesh& a, const Mesh& b) {
  ASSERT_EQ(a.materials.size(), b.materials.size());
  for (std::size_t i = 0; i < a.materials.size(); ++i) {
    const Material& ma = a.materials[i];
    const Material& mb = b.materials[i];
    EXPECT_EQ(ma.name, mb.name) << i;
    EXPECT_TRUE(ma.base_color_factor.isApprox(mb.base_color_factor, 1e-6f)) << i;
    EXPECT_EQ(ma.wrap_u, mb.wrap_u) << i;
    EXPECT_EQ(ma.wrap_v, mb.wrap_v) << i;
    ASSERT_EQ(static_cast<bool>(ma.base_color_texture), static_cast<bool>(mb.base_color_texture))
        << i;
    if (ma.base_color_texture) {
      const Image& ta = *ma.base_color_texture;
      const Image& tb = *mb.base_color_texture;
      ASSERT_EQ(ta.width(), tb.width());
      ASSERT_EQ(ta.height(), tb.height());
      ASSERT_EQ(ta.channels(), tb.channels());
      EXPECT_TRUE(ta == tb) << "texels of material " << i << " differ";
    }
  }
}

struct Asset {
  const char* name;
  fs::path (*path)();
  std::size_t faces;
};

void PrintTo(const Asset& a, std::ostream* os) { *os << a.name; }

class RoundTrip : public ::testing::TestWithParam<Asset> {};

TEST_P(RoundTrip, Glb) {
  const Asset& asset = GetParam();
  const Mesh original = read_mesh(asset.path());
  ASSERT_EQ(original.faces.size(), asset.faces);
  TempDir dir;
  const fs::path out = dir / "out.glb";
  write_mesh(out, original);
  ReadReport report;
  const Mesh back = read_mesh(out, &report);
  EXPECT_TRUE(report.warnings.empty()) << report.warnings.front();
  EXPECT_EQ(back.faces.size(), original.faces.size());
  // The writer makes one primitive per material: faces come back grouped by material.
  expect_same_corners(original, faces_grouped_by_material(original), back);
  expect_same_materials(original, back);
  // Only the GLB and nothing else (no temporary left behind).
  EXPECT_EQ(files_in(dir.path()), std::vector<std::string>{"out.glb"});
}

TEST_P(RoundTrip, Obj) {
  const Asset& asset = GetParam();
  const Mesh original = read_mesh(asset.path());
  TempDir dir;
  const fs::path out = dir / "model.obj";
  write_mesh(out, original);
  ReadReport report;
  const Mesh back = read_mesh(out, &report);
  EXPECT_TRUE(report.warnings.empty()) << report.warnings.front();
  EXPECT_EQ(back.faces.size(), original.faces.size());
  std::vector<std::size_t> same_order(original.faces.size());
  for (std::size_t f = 0; f < same_order.size(); ++f) same_order[f] = f;
  // vt is written as 1 − v and read back as 1 − vt: allow the float rounding of that.
  expect_same_corners(original, same_order, back, 2e-6f);
  expect_same_materials(original, back);
  std::size_t pngs = 0;
  for (const auto& name : files_in(dir.path())) {
    EXPECT_EQ(name.rfind("model", 0), 0u) << name;  // every file named after the stem
    pngs += name.size() > 4 && name.substr(name.size() - 4) == ".png" ? 1 : 0;
  }
  std::size_t textures = 0;
  std::set<const Image*> distinct;
  for (const auto& m : original.materials) {
    if (m.base_color_texture) distinct.insert(m.base_color_texture.get());
  }
  textures = distinct.size();
  EXPECT_EQ(pngs, textures);
  EXPECT_EQ(files_in(dir.path()).size(), 2 + textures);  // .obj, .mtl, one PNG per image
}

INSTANTIATE_TEST_SUITE_P(Assets, RoundTrip,
                         ::testing::Values(Asset{"spot", &spot_obj, 5856},
                                           Asset{"fuze", &fuze_obj, 1000},
                                           Asset{"BoxTextured", &box_glb, 12},
                                           Asset{"CesiumMilkTruck", &truck_glb, 3624}),
                         [](const auto& info) { return std::string(info.param.name); });

// A procedural mesh with what the assets lack: vertex colours, clamp and mirror wrap modes,
// a translucent factor, an RGBA texture with alpha, and a material without faces.
Mesh synthetic() {
  Mesh m = make_cube(2.0f);
  m.colors.resize(m.positions.size());
  for (std::size_t i = 0; i < m.colors.size(); ++i) {
    m.colors[i] = Eigen::Vector3f(static_cast<float>(i % 3) * 0.5f, 0.25f, 1.0f);
  }
  auto tex = std::make_shared<Image>(3, 5, 4);
  for (int y = 0; y < 3; ++y) {
    for (int x = 0; x < 5; ++x) {
      for (int c = 0; c < 4; ++c)
        tex->at(y, x, c) = static_cast<float>((x * 37 + y * 11 + c * 50) % 256) / 255.0f;
    }
  }
  *tex = decode_image(encode_png(*tex), "fixture");  // 8-bit, as a file holds it
  Material a;
  a.name = "clamped";
  a.base_color_texture = tex;
  a.wrap_u = a.wrap_v = WrapMode::kClamp;
  Material b;
  b.name = "mirrored";
  b.base_color_texture = tex;  // the same Image: written once
  b.wrap_u = WrapMode::kMirror;
  b.base_color_factor = {0.5f, 0.6f, 0.7f, 0.4f};
  Material c;
  c.name = "unused";
  c.base_color_factor = {0.1f, 0.2f, 0.3f, 1.0f};
  m.materials = {a, b, c};
  m.face_materials.resize(m.faces.size());
  for (std::size_t f = 0; f < m.faces.size(); ++f) m.face_materials[f] = static_cast<int>(f % 2);
  return m;
}

TEST(WriteGlb, SyntheticMeshRoundTripsWithSharedImageAndWrapModes) {
  const Mesh m = synthetic();
  TempDir dir;
  write_glb(dir / "s.glb", m);
  const Mesh back = read_gltf(dir / "s.glb");
  expect_same_corners(m, faces_grouped_by_material(m), back);
  expect_same_materials(m, back);
  EXPECT_EQ(back.materials[0].base_color_texture, back.materials[1].base_color_texture);
  EXPECT_EQ(back.materials[1].wrap_u, WrapMode::kMirror);
  EXPECT_EQ(back.materials[1].wrap_v, WrapMode::kRepeat);

  // The file itself, read as JSON (an independent check of what tinygltf serialized).
  const nlohmann::json j = glb_json(dir / "s.glb");
  EXPECT_EQ(j["asset"]["version"], "2.0");
  ASSERT_EQ(j["images"].size(), 1u);
  EXPECT_EQ(j["images"][0]["mimeType"], "image/png");
  EXPECT_TRUE(j["images"][0].contains("bufferView"));
  EXPECT_FALSE(j["images"][0].contains("uri"));
  ASSERT_EQ(j["samplers"].size(), 2u);
  EXPECT_EQ(j["samplers"][0]["wrapS"], 33071);
  EXPECT_EQ(j["samplers"][1]["wrapS"], 33648);
  EXPECT_EQ(j["samplers"][1]["wrapT"], 10497);
  ASSERT_EQ(j["materials"].size(), 3u);
  EXPECT_EQ(j["materials"][1]["alphaMode"], "BLEND");
  EXPECT_FALSE(j["materials"][0].contains("emissiveFactor"));
  ASSERT_EQ(j["meshes"][0]["primitives"].size(), 2u);  // "unused" has no faces, no primitive
  const auto& prim = j["meshes"][0]["primitives"][0];
  for (const char* attr : {"POSITION", "NORMAL", "TEXCOORD_0", "COLOR_0"}) {
    EXPECT_TRUE(prim["attributes"].contains(attr)) << attr;
  }
  const auto& pos = j["accessors"][prim["attributes"]["POSITION"].get<int>()];
  EXPECT_EQ(pos["min"], nlohmann::json({-1.0, -1.0, -1.0}));
  EXPECT_EQ(pos["max"], nlohmann::json({1.0, 1.0, 1.0}));
  EXPECT_EQ(j["accessors"][prim["indices"].get<int>()]["componentType"], 5125);
  // The cube has 24 distinct (position, uv, normal) corners; half its faces are in material 0.
  EXPECT_LE(pos["count"].get<int>(), 24);
}

TEST(WriteObj, SyntheticMeshRoundTripsColoursClampAndAlpha) {
  const Mesh m = synthetic();
  TempDir dir;
  write_obj(dir / "s.obj", m);
  EXPECT_EQ(files_in(dir.path()), (std::vector<std::string>{"s.mtl", "s.obj", "s_texture.png"}));
  ReadReport report;
  const Mesh back = read_obj(dir / "s.obj", &report);
  std::vector<std::size_t> order(m.faces.size());
  for (std::size_t f = 0; f < order.size(); ++f) order[f] = f;
  expect_same_corners(m, order, back, 2e-6f);
  ASSERT_EQ(back.materials.size(), 3u);
  EXPECT_EQ(back.materials[0].wrap_u, WrapMode::kClamp);
  EXPECT_EQ(back.materials[0].wrap_v, WrapMode::kClamp);
  EXPECT_FLOAT_EQ(back.materials[1].base_color_factor[3], 0.4f);
  EXPECT_EQ(back.materials[0].base_color_texture, back.materials[1].base_color_texture);
  EXPECT_TRUE(*back.materials[0].base_color_texture == *m.materials[0].base_color_texture);
  // OBJ cannot say "mirror": it comes back as repeat.
  EXPECT_EQ(back.materials[1].wrap_u, WrapMode::kRepeat);
}

TEST(WriteObj, NamesWithSpacesAndDuplicatesStayReadable) {
  Mesh m = make_quad(0.5f, 2);
  m.materials = {Material{}, Material{}};
  m.materials[0].name = "my material";
  m.materials[1].name = "my material";
  m.materials[1].base_color_factor = {0, 1, 0, 1};
  m.face_materials = {0, 1, 0, 1, 0, 1, 0, 1};
  TempDir dir;
  write_obj(dir / "a model.obj", m);
  const Mesh back = read_obj(dir / "a model.obj");
  ASSERT_EQ(back.materials.size(), 2u);
  EXPECT_EQ(back.materials[0].name, "my_material");
  EXPECT_EQ(back.materials[1].name, "my_material_1");
  EXPECT_EQ(back.face_materials, m.face_materials);
  EXPECT_FLOAT_EQ(back.materials[1].base_color_factor[1], 1.0f);
}

TEST(Writers, MissingDirectoryIsAnIoErrorAndWritesNothing) {
  const Mesh m = synthetic();
  TempDir dir;
  const fs::path missing = dir / "no" / "such";
  EXPECT_THROW(write_glb(missing / "x.glb", m), IoError);
  EXPECT_THROW(write_obj(missing / "x.obj", m), IoError);
  EXPECT_FALSE(fs::exists(dir / "no"));
  EXPECT_TRUE(files_in(dir.path()).empty());
}

TEST(Writers, InvalidMeshIsAnInputErrorAndLeavesNoFile) {
  Mesh m = synthetic();
  m.faces[3][1] = 1000;
  TempDir dir;
  EXPECT_THROW(write_glb(dir / "x.glb", m), InputError);
  EXPECT_THROW(write_obj(dir / "x.obj", m), InputError);
  EXPECT_THROW(write_glb(dir / "e.glb", Mesh{}), InputError);
  EXPECT_TRUE(files_in(dir.path()).empty());
}

TEST(Writers, FailedRenameLeavesNoTemporary) {
  // The target is an existing non-empty directory: rename fails after the data was written.
  const Mesh m = synthetic();
  TempDir dir;
  fs::create_directories(dir / "taken.glb" / "inside");
  EXPECT_THROW(write_glb(dir / "taken.glb", m), IoError);
  EXPECT_EQ(files_in(dir.path()), std::vector<std::string>{"taken.glb"});
}

TEST(Writers, UnknownExtensionIsAnInputError) {
  TempDir dir;
  try {
    write_mesh(dir / "x.stl", synthetic());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("x.stl"), std::string::npos);
  }
  write_mesh(dir / "UPPER.GLB", synthetic());  // case-insensitive dispatch
  EXPECT_TRUE(fs::exists(dir / "UPPER.GLB"));
}

}  // namespace
}  // namespace e3d
