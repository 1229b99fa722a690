#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/error.hpp"
#include "core/image_io.hpp"
#include "io/io_test_util.hpp"
#include "io/mesh_io.hpp"

namespace e3d {
namespace {

using namespace e3d::test;

// Every face's geometric normal agrees with its corner normals: catches a missing winding flip
// under mirroring transforms and normals not transformed by the inverse transpose.
double worst_normal_agreement(const Mesh& m) {
  double worst = 1.0;
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    const Eigen::Vector3f g = face_normal(m, f);
    for (int k = 0; k < 3; ++k) {
      worst = std::min(
          worst,
          static_cast<double>(g.dot(m.normals[static_cast<std::size_t>(m.normal_faces[f][k])])));
    }
  }
  return worst;
}

TEST(ReadGltf, CesiumMilkTruckInstancesEveryNodeWithItsTransform) {
  ReadReport report;
  const Mesh m = read_gltf(truck_glb(), &report);
  // 2,088 triangles in the truck body + 768 in the "Wheels" mesh = 2,856 distinct triangles; the
  // scene instantiates Wheels twice (front and rear axle nodes), so the flattened scene has 3,624.
  EXPECT_EQ(m.faces.size(), 2088u + 2u * 768u);
  ASSERT_EQ(m.materials.size(), 4u);
  EXPECT_EQ(m.materials[0].name, "truck");
  EXPECT_EQ(m.materials[1].name, "glass");
  EXPECT_EQ(m.materials[2].name, "window_trim");
  EXPECT_EQ(m.materials[3].name, "wheels");
  ASSERT_TRUE(m.materials[0].base_color_texture);
  EXPECT_EQ(m.materials[0].base_color_texture->width(), 2048);
  EXPECT_EQ(m.materials[0].base_color_texture->height(), 2048);
  // Both textured materials use image 0: one decoded Image, shared.
  EXPECT_EQ(m.materials[0].base_color_texture, m.materials[3].base_color_texture);
  EXPECT_FALSE(m.materials[1].base_color_texture);
  EXPECT_FALSE(m.materials[2].base_color_texture);
  EXPECT_NEAR(m.materials[1].base_color_factor[1], 0.0405063f, 1e-6f);
  EXPECT_NEAR(m.materials[2].base_color_factor[0], 0.064f, 1e-6f);
  EXPECT_EQ(m.materials[0].wrap_u, WrapMode::kRepeat);

  // Reference box computed independently (a Python script reading the accessors and composing
  // the node matrices and quaternions). Without the node transforms the wheels would reach down
  // to y = −0.4278.
  const Bounds b = bounding_box(m);
  EXPECT_NEAR(b.min.x(), -2.4309101f, 1e-5f);
  EXPECT_NEAR(b.min.y(), 0.0014519f, 1e-5f);
  EXPECT_NEAR(b.min.z(), -1.3960000f, 1e-5f);
  EXPECT_NEAR(b.max.x(), 2.4379999f, 1e-5f);
  EXPECT_NEAR(b.max.y(), 2.5843699f, 1e-5f);
  EXPECT_NEAR(b.max.z(), 1.3960000f, 1e-5f);

  // Per-material face counts: truck 1,744, glass 56, trim 288, wheels 2 × 768.
  std::array<std::size_t, 4> per{};
  for (std::size_t f = 0; f < m.faces.size(); ++f)
    ++per[static_cast<std::size_t>(m.material_of(f))];
  EXPECT_EQ(per[0], 1744u);
  EXPECT_EQ(per[1], 56u);
  EXPECT_EQ(per[2], 288u);
  EXPECT_EQ(per[3], 1536u);

  ASSERT_TRUE(m.has_normals());
  for (const auto& n : m.normals) EXPECT_NEAR(n.norm(), 1.0f, 1e-5f);
  EXPECT_TRUE(m.has_uvs());
}

TEST(ReadGltf, BoxTexturedKeepsUvsOutsideUnitSquareAndRepeat) {
  const Mesh m = read_gltf(box_glb());
  EXPECT_EQ(m.faces.size(), 12u);
  ASSERT_EQ(m.materials.size(), 1u);
  const Material& mat = m.materials[0];
  EXPECT_EQ(mat.name, "Texture");
  EXPECT_EQ(mat.wrap_u, WrapMode::kRepeat);
  EXPECT_EQ(mat.wrap_v, WrapMode::kRepeat);
  ASSERT_TRUE(mat.base_color_texture);
  EXPECT_EQ(mat.base_color_texture->width(), 256);
  EXPECT_EQ(mat.texture_name, "CesiumLogoFlat.png");
  float max_u = 0.0f;
  for (const auto& uv : m.uvs) max_u = std::max(max_u, uv.x());
  EXPECT_FLOAT_EQ(max_u, 6.0f);  // the accessor's max
  const Bounds b = bounding_box(m);
  EXPECT_NEAR(b.min.x(), -0.5f, 1e-6f);
  EXPECT_NEAR(b.max.z(), 0.5f, 1e-6f);
  // The root node rotates by −90° about x; outward normals must survive it.
  EXPECT_GT(worst_normal_agreement(m), 0.999);
}

// A hand-made file exercising what the sample assets do not: an external .bin and PNG, TRS with
// a mirroring scale composed down a hierarchy, strips, fans, non-indexed and point primitives,
// interleaved attributes (byteStride), normalized integer UVs and colours, sampler wrap modes,
// a primitive without material.
struct HandMade {
  GltfFile file;
  Image texture{2, 4, 3};
};

HandMade hand_made(bool embed_image, const fs::path& dir) {
  HandMade h;
  for (int y = 0; y < 2; ++y) {
    for (int x = 0; x < 4; ++x) {
      h.texture.at(y, x, 0) = static_cast<float>(x * 60) / 255.0f;
      h.texture.at(y, x, 1) = static_cast<float>(y * 200) / 255.0f;
      h.texture.at(y, x, 2) = 17.0f / 255.0f;
    }
  }
  h.texture = decode_image(encode_png(h.texture), "fixture");  // 8-bit, as a file holds it
  GltfFile& g = h.file;
  // Quad: interleaved position + normal, stride 24.
  std::vector<float> interleaved = {0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 1,
                                    1, 1, 0, 0, 0, 1, 0, 1, 0, 0, 0, 1};
  const int iv = g.add_view(interleaved, 24);
  const int pos = g.add_accessor(iv, 0, 5126, 4, "VEC3");
  const int nrm = g.add_accessor(iv, 12, 5126, 4, "VEC3");
  std::vector<std::uint16_t> uv = {0, 0, 65535, 0, 65535, 65535, 0, 65535};
  const int uva = g.add_accessor(g.add_view(uv), 0, 5123, 4, "VEC2", true);
  std::vector<std::uint8_t> col = {255, 0, 0,   255, 0,   255, 0,   255,
                                   0,   0, 255, 255, 255, 255, 255, 255};
  const int cola = g.add_accessor(g.add_view(col), 0, 5121, 4, "VEC4", true);
  std::vector<std::uint8_t> quad_idx = {0, 1, 2, 0, 2, 3};
  const int qi = g.add_accessor(g.add_view(quad_idx), 0, 5121, 6, "SCALAR");
  // Strip (non-indexed, 5 vertices → 3 triangles) and fan (indexed, 5 → 3).
  std::vector<float> strip = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0, 0, 2, 0};
  const int sp = g.add_accessor(g.add_view(strip), 0, 5126, 5, "VEC3");
  std::vector<float> fan = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, -1, 1, 0};
  const int fp = g.add_accessor(g.add_view(fan), 0, 5126, 5, "VEC3");
  std::vector<std::uint32_t> fan_idx = {0, 1, 2, 3, 4};
  const int fi = g.add_accessor(g.add_view(fan_idx), 0, 5125, 5, "SCALAR");

  auto& j = g.json;
  j["meshes"] = nlohmann::json::array();
  j["meshes"].push_back(
      {{"primitives",
        {{{"attributes",
           {{"POSITION", pos}, {"NORMAL", nrm}, {"TEXCOORD_0", uva}, {"COLOR_0", cola}}},
          {"indices", qi},
          {"material", 0}}}}});
  j["meshes"].push_back(
      {{"primitives",
        {{{"attributes", {{"POSITION", sp}}}, {"mode", 5}},
         {{"attributes", {{"POSITION", fp}}}, {"indices", fi}, {"mode", 6}, {"material", 1}},
         {{"attributes", {{"POSITION", fp}}}, {"mode", 0}}}}});
  // n0 mirrors x (scale −1) and moves by 10; n1, its child, rotates 90° about x.
  const double s = std::sqrt(0.5);
  j["nodes"] = {
      {{"mesh", 0}, {"translation", {10, 0, 0}}, {"scale", {-1, 2, 1}}, {"children", {1}}},
      {{"mesh", 0}, {"rotation", {s, 0, 0, s}}},
      {{"mesh", 1}}};
  j["scenes"] = {{{"nodes", {0, 2}}}};
  j["scene"] = 0;
  j["materials"] = {
      {{"name", "painted"},
       {"pbrMetallicRoughness",
        {{"baseColorFactor", {0.5, 0.25, 1.0, 1.0}}, {"baseColorTexture", {{"index", 0}}}}}},
      {{"name", "plain"}, {"pbrMetallicRoughness", {{"baseColorFactor", {0.1, 0.2, 0.3, 1.0}}}}}};
  j["samplers"] = {{{"wrapS", 33071}, {"wrapT", 33648}}};
  j["textures"] = {{{"sampler", 0}, {"source", 0}}};
  if (embed_image) {
    const std::vector<std::uint8_t> png = encode_png(h.texture);
    j["images"] = {{{"bufferView", g.add_view(png)}, {"mimeType", "image/png"}, {"name", "tex"}}};
  } else {
    write_image(dir / "hand_tex.png", h.texture);
    j["images"] = {{{"uri", "hand_tex.png"}}};
  }
  return h;
}

void check_hand_made(const Mesh& m, const Image& texture, const ReadReport& report) {
  // 2 quads (two instances of mesh 0) + 3 strip + 3 fan triangles; the points are skipped.
  ASSERT_EQ(m.faces.size(), 10u);
  EXPECT_TRUE(has_warning(report, "point or line"));
  ASSERT_EQ(m.materials.size(), 3u);  // painted, plain, and the default for the strip
  EXPECT_EQ(m.materials[0].name, "painted");
  EXPECT_EQ(m.materials[2].name, "default");
  EXPECT_EQ(m.materials[0].wrap_u, WrapMode::kClamp);
  EXPECT_EQ(m.materials[0].wrap_v, WrapMode::kMirror);
  EXPECT_FLOAT_EQ(m.materials[0].base_color_factor[1], 0.25f);
  ASSERT_TRUE(m.materials[0].base_color_texture);
  EXPECT_TRUE(*m.materials[0].base_color_texture == texture);
  EXPECT_EQ(m.material_of(4), 2);  // strip → default
  EXPECT_EQ(m.material_of(7), 1);  // fan → plain

  // Instance n0: x' = 10 − x, y' = 2y. Corner 1 of face 0 is quad vertex 1 = (1, 0, 0), but the
  // mirror flips the winding, so corners 1 and 2 trade places: corner 2 is (1,0,0) → (9, 0, 0).
  EXPECT_TRUE(
      m.positions[static_cast<std::size_t>(m.faces[0][2])].isApprox(Eigen::Vector3f(9, 0, 0)));
  EXPECT_TRUE(
      m.positions[static_cast<std::size_t>(m.faces[0][1])].isApprox(Eigen::Vector3f(9, 2, 0)));
  // Instance n1 = n0 · R_x(90°): (x, y, 0) → (10 − x, 0, y); the normal +z → −y.
  EXPECT_TRUE(m.positions[static_cast<std::size_t>(m.faces[2][1])].isApprox(
      Eigen::Vector3f(9, 0, 1), 1e-6f));
  EXPECT_TRUE(m.normals[static_cast<std::size_t>(m.normal_faces[2][0])].isApprox(
      Eigen::Vector3f(0, -1, 0), 1e-6f));
  EXPECT_TRUE(m.normals[static_cast<std::size_t>(m.normal_faces[0][0])].isApprox(
      Eigen::Vector3f(0, 0, 1), 1e-6f));
  // Strips, fans and both quad instances keep their faces outward (flat normals were added for
  // the primitives without NORMAL).
  EXPECT_GT(worst_normal_agreement(m), 0.999);
  for (std::size_t f = 4; f < 10; ++f) EXPECT_GT(face_normal(m, f).z(), 0.999f) << f;

  // Normalized UNSIGNED_SHORT UVs and UNSIGNED_BYTE VEC4 colours.
  EXPECT_TRUE(m.uvs[static_cast<std::size_t>(m.uv_faces[0][0])].isApprox(Eigen::Vector2f(0, 0)));
  EXPECT_TRUE(m.uvs[static_cast<std::size_t>(m.uv_faces[0][1])].isApprox(Eigen::Vector2f(1, 1)));
  ASSERT_TRUE(m.has_colors());
  EXPECT_TRUE(m.colors[static_cast<std::size_t>(m.faces[0][0])].isApprox(Eigen::Vector3f(1, 0, 0)));
  EXPECT_TRUE(m.colors[static_cast<std::size_t>(m.faces[5][0])].isApprox(Eigen::Vector3f(1, 1, 1)));
}

TEST(ReadGltf, HandMadeGltfWithExternalBufferAndImage) {
  TempDir dir;
  HandMade h = hand_made(false, dir.path());
  const fs::path path = h.file.write_gltf(dir.path(), "hand");
  ReadReport report;
  const Mesh m = read_gltf(path, &report);
  check_hand_made(m, h.texture, report);
  EXPECT_EQ(m.materials[0].texture_name, "hand_tex.png");
}

TEST(ReadGltf, HandMadeGlbWithEmbeddedImage) {
  TempDir dir;
  HandMade h = hand_made(true, dir.path());
  const fs::path path = h.file.write_glb(dir / "hand.glb");
  ReadReport report;
  const Mesh m = read_mesh(path, &report);
  check_hand_made(m, h.texture, report);
  EXPECT_EQ(m.materials[0].texture_name, "tex");
}

TEST(ReadGltf, MissingExternalImageIsAWarningAndFlatColour) {
  TempDir dir;
  HandMade h = hand_made(false, dir.path());
  const fs::path path = h.file.write_gltf(dir.path(), "hand");
  fs::remove(dir / "hand_tex.png");
  ReadReport report;
  const Mesh m = read_gltf(path, &report);
  EXPECT_FALSE(m.materials[0].base_color_texture);
  EXPECT_FLOAT_EQ(m.materials[0].base_color_factor[2], 1.0f);
  EXPECT_TRUE(has_warning(report, "hand_tex.png"));
}

TEST(ReadGltf, UndecodableEmbeddedImageIsAnInputErrorNamingIt) {
  TempDir dir;
  HandMade h = hand_made(true, dir.path());
  // Overwrite the PNG signature inside the binary chunk.
  const auto& views = h.file.json["bufferViews"];
  const std::size_t off = views[views.size() - 1]["byteOffset"].get<std::size_t>();
  std::memcpy(h.file.bin.data() + off, "NOTPNG!!", 8);
  const fs::path path = h.file.write_glb(dir / "badimage.glb");
  try {
    read_gltf(path);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("badimage.glb"), std::string::npos) << msg;
    EXPECT_NE(msg.find("'tex'"), std::string::npos) << msg;
  }
}

TEST(ReadGltf, AccessorPastItsBufferViewIsRefused) {
  TempDir dir;
  HandMade h = hand_made(true, dir.path());
  h.file.json["accessors"][0]["count"] = 1000;  // interleaved positions: 4 in truth
  const fs::path path = h.file.write_glb(dir / "hostile.glb");
  try {
    read_gltf(path);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("do not fit"), std::string::npos) << e.what();
  }
  // A count no buffer could hold is refused before anything is allocated for it.
  HandMade h1 = hand_made(true, dir.path());
  h1.file.json["accessors"][0]["count"] = 4000000000u;
  EXPECT_THROW(read_gltf(h1.file.write_glb(dir / "huge.glb")), InputError);
  // An index beyond the vertices, and a bufferView beyond its buffer.
  HandMade h2 = hand_made(true, dir.path());
  h2.file.bin[h2.file.json["bufferViews"][3]["byteOffset"].get<std::size_t>() + 2] = 200;
  EXPECT_THROW(read_gltf(h2.file.write_glb(dir / "index.glb")), InputError);
  HandMade h3 = hand_made(true, dir.path());
  h3.file.json["bufferViews"][0]["byteLength"] = 1u << 30;
  EXPECT_THROW(read_gltf(h3.file.write_glb(dir / "view.glb")), InputError);
  HandMade h4 = hand_made(true, dir.path());
  h4.file.json["accessors"][0]["componentType"] = 5130;  // DOUBLE is not glTF 2.0
  EXPECT_THROW(read_gltf(h4.file.write_glb(dir / "double.glb")), InputError);
}

TEST(ReadGltf, NonFinitePositionsAreCounted) {
  TempDir dir;
  HandMade h = hand_made(true, dir.path());
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(h.file.bin.data() + 24, &nan, 4);  // x of quad vertex 1 (stride 24)
  try {
    read_gltf(h.file.write_glb(dir / "nan.glb"));
    FAIL();
  } catch (const InputError& e) {
    // Vertex 1 of mesh 0 is instanced twice, among 4 + 4 + 5 + 5 vertices.
    EXPECT_NE(std::string(e.what()).find("2 of 18"), std::string::npos) << e.what();
  }
}

TEST(ReadGltf, TextureTransformIsAppliedToUvs) {
  TempDir dir;
  HandMade h = hand_made(true, dir.path());
  h.file.json["extensionsUsed"] = {"KHR_texture_transform"};
  h.file.json["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] = {
      {"KHR_texture_transform", {{"offset", {0.5, 0.25}}, {"scale", {2.0, 3.0}}}}};
  const Mesh m = read_gltf(h.file.write_glb(dir / "transform.glb"));
  EXPECT_TRUE(
      m.uvs[static_cast<std::size_t>(m.uv_faces[0][0])].isApprox(Eigen::Vector2f(0.5f, 0.25f)));
  EXPECT_TRUE(
      m.uvs[static_cast<std::size_t>(m.uv_faces[0][1])].isApprox(Eigen::Vector2f(2.5f, 3.25f)));
}

TEST(ReadGltf, NodeCycleDoesNotHang) {
  TempDir dir;
  HandMade h = hand_made(true, dir.path());
  h.file.json["nodes"][1]["children"] = {0};  // n0 → n1 → n0
  ReadReport report;
  const Mesh m = read_gltf(h.file.write_glb(dir / "cycle.glb"), &report);
  EXPECT_EQ(m.faces.size(), 10u);
  EXPECT_TRUE(has_warning(report, "not a tree"));
}

TEST(ReadGltf, RequiredCompressionExtensionIsRefused) {
  TempDir dir;
  HandMade h = hand_made(true, dir.path());
  h.file.json["extensionsRequired"] = {"KHR_draco_mesh_compression"};
  h.file.json["extensionsUsed"] = {"KHR_draco_mesh_compression"};
  try {
    read_gltf(h.file.write_glb(dir / "draco.glb"));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("KHR_draco_mesh_compression"), std::string::npos);
  }
}

}  // namespace
}  // namespace e3d
