#include <gtest/gtest.h>

#include <cmath>

#include <spdlog/spdlog.h>

#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/primitives.hpp"
#include "io/io_test_util.hpp"
#include "io/mesh_io.hpp"

namespace e3d {
namespace {

using namespace e3d::test;

// The first line of `path` that starts with `prefix`, split into numbers.
std::vector<double> first_line(const fs::path& path, const std::string& prefix) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(prefix, 0) == 0) {
      std::istringstream s(line.substr(prefix.size()));
      std::vector<double> v;
      double x;
      while (s >> x) v.push_back(x);
      return v;
    }
  }
  return {};
}

TEST(ReadObj, SpotHasItsFacesUvsAndTexture) {
  ReadReport report;
  const Mesh m = read_obj(spot_obj(), &report);
  EXPECT_EQ(m.faces.size(), 5856u);
  ASSERT_TRUE(m.has_uvs());
  EXPECT_FALSE(m.has_normals());  // spot.obj has no vn
  ASSERT_EQ(m.materials.size(), 1u);
  EXPECT_EQ(m.materials[0].name, "spot");
  ASSERT_TRUE(m.materials[0].base_color_texture);
  EXPECT_EQ(m.materials[0].base_color_texture->width(), 1024);
  EXPECT_EQ(m.materials[0].base_color_texture->height(), 1024);
  EXPECT_EQ(m.materials[0].texture_name, "spot_texture.png");
  // The first vt, flipped to v-down.
  const std::vector<double> vt = first_line(spot_obj(), "vt ");
  ASSERT_EQ(vt.size(), 2u);
  EXPECT_NEAR(m.uvs[0].x(), vt[0], 1e-6);
  EXPECT_NEAR(m.uvs[0].y(), 1.0 - vt[1], 1e-6);
  // UV seams: more texture coordinates than vertices.
  EXPECT_GT(m.uvs.size(), m.positions.size());
  EXPECT_TRUE(report.warnings.empty());
}

TEST(ReadObj, FuzeKeepsSeparateIndexSetsAndUnitNormals) {
  const Mesh m = read_obj(fuze_obj());
  EXPECT_EQ(m.faces.size(), 1000u);
  ASSERT_TRUE(m.has_uvs());
  ASSERT_TRUE(m.has_normals());
  EXPECT_EQ(m.positions.size(), 502u);
  EXPECT_NE(m.uvs.size(), m.positions.size());
  std::size_t differing = 0;
  for (std::size_t f = 0; f < m.faces.size(); ++f) differing += m.uv_faces[f] != m.faces[f] ? 1 : 0;
  EXPECT_GT(differing, 0u);
  // The file stores normals of length 2π; the reader normalizes them.
  for (const auto& n : m.normals) EXPECT_NEAR(n.norm(), 1.0f, 1e-5f);
  ASSERT_TRUE(m.materials[0].base_color_texture);
  EXPECT_EQ(m.materials[0].base_color_texture->width(), 1024);
  // "Tr 1.000000" would make the material invisible; it is read as opaque.
  EXPECT_FLOAT_EQ(m.materials[0].base_color_factor[3], 1.0f);
}

TEST(ReadObj, SeveralMaterialsSubdirectoriesClampAndSharedTexture) {
  TempDir dir;
  fs::create_directories(dir / "mat");
  Image tex(2, 2, 3, 0.5f);
  write_image(dir / "mat" / "t.png", tex);
  write_text(dir / "mat" / "lib.mtl",
             "newmtl a\nKd 1 0.5 0.25\nmap_Kd -clamp on t.png\n"
             "newmtl b\nKd 0.2 0.2 0.2\nd 0.5\n"
             "newmtl c\nmap_Kd t.png\n");
  write_text(dir / "m.obj",
             "mtllib mat/lib.mtl\n"
             "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 2 0\n"
             "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
             "usemtl a\nf 1/1 2/2 3/3\n"
             "usemtl b\nf 1 3 4\n"
             "usemtl c\nf 4/4 3/3 5/4\n"
             "usemtl nosuch\nf 1/1 2/2 4/4 \n");
  ReadReport report;
  const Mesh m = read_obj(dir / "m.obj", &report);
  ASSERT_EQ(m.faces.size(), 4u);
  ASSERT_EQ(m.materials.size(), 4u);  // a, b, c and the default for "nosuch"
  EXPECT_EQ(m.face_materials, (std::vector<int>{0, 1, 2, 3}));
  EXPECT_EQ(m.materials[3].name, "default");
  EXPECT_EQ(m.materials[0].wrap_u, WrapMode::kClamp);
  EXPECT_EQ(m.materials[2].wrap_u, WrapMode::kRepeat);
  EXPECT_TRUE(m.materials[0].base_color_factor.isApprox(Eigen::Vector4f(1, 0.5f, 0.25f, 1)));
  EXPECT_FLOAT_EQ(m.materials[1].base_color_factor[3], 0.5f);
  // c has map_Kd without Kd: factor 1 (not tinyobj's 0.6).
  EXPECT_FLOAT_EQ(m.materials[2].base_color_factor[0], 1.0f);
  ASSERT_TRUE(m.materials[0].base_color_texture);
  EXPECT_EQ(m.materials[0].base_color_texture, m.materials[2].base_color_texture);
  // Face 1 has no vt: it points at the extra (0, 0) UV, with a warning.
  ASSERT_TRUE(m.has_uvs());
  EXPECT_EQ(m.uv_faces[1][0], m.uv_faces[1][2]);
  EXPECT_TRUE(m.uvs[static_cast<std::size_t>(m.uv_faces[1][0])].isZero());
  EXPECT_TRUE(has_warning(report, "1 of 4 faces have no texture coordinates"));
  EXPECT_NEAR(m.uvs[static_cast<std::size_t>(m.uv_faces[0][2])].y(), 0.0f, 1e-7f);  // vt 1 1
}

TEST(ReadObj, QuadsAreTriangulatedAndColoursRead) {
  TempDir dir;
  write_text(dir / "q.obj",
             "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 1 1 0 0 0 1\nv 0 1 0 1 1 1\n"
             "vn 0 0 2\n"
             "f 1//1 2//1 3//1 4//1\n");
  const Mesh m = read_obj(dir / "q.obj");
  ASSERT_EQ(m.faces.size(), 2u);
  ASSERT_TRUE(m.has_colors());
  EXPECT_TRUE(m.colors[1].isApprox(Eigen::Vector3f(0, 1, 0)));
  ASSERT_TRUE(m.has_normals());
  EXPECT_TRUE(m.normals[0].isApprox(Eigen::Vector3f(0, 0, 1)));
  EXPECT_FALSE(m.has_uvs());
  for (std::size_t f = 0; f < 2; ++f) EXPECT_GT(face_normal(m, f).z(), 0.99f);
}

TEST(ReadObj, MissingTextureLoadsWithWarningAndFlatColour) {
  TempDir dir;
  write_text(dir / "m.mtl", "newmtl red\nKd 0.8 0.1 0.1\nmap_Kd gone.png\n");
  write_text(dir / "m.obj",
             "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n"
             "usemtl red\nf 1/1 2/2 3/3\n");
  ReadReport report;
  const Mesh m = read_mesh(dir / "m.obj", &report);
  ASSERT_EQ(m.materials.size(), 1u);
  EXPECT_FALSE(m.materials[0].base_color_texture);
  EXPECT_TRUE(m.materials[0].base_color_factor.isApprox(Eigen::Vector4f(0.8f, 0.1f, 0.1f, 1.0f)));
  EXPECT_TRUE(has_warning(report, "gone.png"));
}

TEST(ReadObj, MissingMtlIsAWarning) {
  TempDir dir;
  write_text(dir / "m.obj", "mtllib none.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  ReadReport report;
  const Mesh m = read_obj(dir / "m.obj", &report);
  EXPECT_EQ(m.faces.size(), 1u);
  ASSERT_EQ(m.materials.size(), 1u);
  EXPECT_TRUE(has_warning(report, "none.mtl"));
}

TEST(ReadObj, TextureThatIsNotAnImageIsAnInputError) {
  TempDir dir;
  write_text(dir / "notes.png", "this is text, not a PNG\n");
  write_text(dir / "m.mtl", "newmtl x\nmap_Kd notes.png\n");
  write_text(dir / "m.obj", "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl x\nf 1 2 3\n");
  try {
    read_obj(dir / "m.obj");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("m.obj"), std::string::npos) << msg;
    EXPECT_NE(msg.find("notes.png"), std::string::npos) << msg;
  }
}

TEST(BadInput, MissingFilesAreIoErrors) {
  TempDir dir;
  for (const char* name : {"none.glb", "none.gltf", "none.obj", "none.ply"}) {
    try {
      read_mesh(dir / name);
      FAIL() << name;
    } catch (const IoError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(read_gltf(dir.path()), IoError);  // a directory
}

TEST(BadInput, TruncatedGlb) {
  TempDir dir;
  std::vector<std::uint8_t> bytes = read_bytes(box_glb());
  for (const std::size_t keep :
       {std::size_t{10}, std::size_t{100}, bytes.size() / 2, bytes.size() - 4}) {
    std::vector<std::uint8_t> cut(bytes.begin(), bytes.begin() + static_cast<long>(keep));
    write_bytes(dir / "cut.glb", cut);
    try {
      read_gltf(dir / "cut.glb");
      FAIL() << keep;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("cut.glb"), std::string::npos) << e.what();
    }
  }
}

TEST(BadInput, GlbWithWrongMagic) {
  TempDir dir;
  std::vector<std::uint8_t> bytes = read_bytes(box_glb());
  std::memcpy(bytes.data(), "GLTF", 4);
  write_bytes(dir / "magic.glb", bytes);
  try {
    read_gltf(dir / "magic.glb");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("magic.glb"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("glTF"), std::string::npos) << e.what();
  }
  write_text(dir / "junk.gltf", "{ not json");
  EXPECT_THROW(read_gltf(dir / "junk.gltf"), InputError);
}

const char* kAsciiPlyForNan =
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float "
    "z\n"
    "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
    "0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n";

TEST(BadInput, NonFinitePositionsAreCounted) {
  TempDir dir;
  // tinyobjloader alone would read all three as 0.
  write_text(dir / "nan.obj",
             "v 0 0 0\nv nan 0 0\nv 0 -inf 0\nv 1 1 0\nv 0 0 1e999\nv 1e-3 2E2 0\n"
             "f 1 2 3\nf 1 3 4\nf 1 4 5\nf 1 4 6\n");
  std::string ply = kAsciiPlyForNan;
  write_text(dir / "nan.ply", ply);
  for (const auto& [name, count] :
       {std::pair{"nan.obj", "3 of 6"}, std::pair{"nan.ply", "1 of 3"}}) {
    try {
      read_mesh(dir / name);
      FAIL() << name;
    } catch (const InputError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(count), std::string::npos) << msg;
      EXPECT_NE(msg.find(name), std::string::npos) << msg;
    }
  }
}

TEST(BadInput, DegenerateAndDuplicateFacesAreDroppedWithWarning) {
  TempDir dir;
  write_text(dir / "dup.obj",
             "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\n"
             "f 1 2 3\nf 2 3 1\nf 1 1 2\nf 1 2 4\n");  // duplicate, repeated index, collinear
  ReadReport report;
  const Mesh m = read_obj(dir / "dup.obj", &report);
  EXPECT_EQ(m.faces.size(), 1u);
  EXPECT_TRUE(has_warning(report, "dropped 2 degenerate"));
  EXPECT_TRUE(has_warning(report, "dropped 1 duplicate"));
}

TEST(BadInput, IndexOutOfRange) {
  TempDir dir;
  write_text(dir / "tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n");
  write_text(dir / "quad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 9\n");
  write_text(dir / "vt.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/2 3/1\n");
  write_text(dir / "neg.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -5\n");
  for (const char* name : {"tri.obj", "quad.obj", "vt.obj", "neg.obj"}) {
    try {
      read_obj(dir / name);
      FAIL() << name;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  }
}

TEST(BadInput, NoFaces) {
  TempDir dir;
  write_text(dir / "points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n");
  write_text(dir / "empty.obj", "");
  write_text(dir / "lines.obj", "v 0 0 0\nv 1 0 0\nl 1 2\n");
  for (const char* name : {"points.obj", "empty.obj", "lines.obj"}) {
    try {
      read_obj(dir / name);
      FAIL() << name;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("no triangles"), std::string::npos) << e.what();
    }
  }
}

TEST(BadInput, UnknownExtension) {
  TempDir dir;
  write_text(dir / "model.stl", "solid x\n");
  try {
    read_mesh(dir / "model.stl");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("model.stl"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find(".glb"), std::string::npos);
  }
  // Dispatch ignores case.
  fs::copy_file(box_glb(), dir / "BOX.GLB");
  EXPECT_EQ(read_mesh(dir / "BOX.GLB").faces.size(), 12u);
}

// ---- PLY ----

const char* kAsciiPly =
    "ply\n"
    "format ascii 1.0\n"
    "comment made by hand\n"
    "comment TextureFile tex.png\n"
    "element vertex 4\n"
    "property float x\nproperty float y\nproperty float z\n"
    "property uchar red\nproperty uchar green\nproperty uchar blue\n"
    "property float s\nproperty float t\n"
    "element face 1\n"
    "property list uchar int vertex_indices\n"
    "end_header\n"
    "0 0 0 255 0 0 0 0\n"
    "1 0 0 0 255 0 1 0\n"
    "1 1 0 0 0 255 1 1\n"
    "0 1 0 255 255 255 0 1\n"
    "4 0 1 2 3\n";

TEST(ReadPly, AsciiWithColoursVertexUvsAndTexture) {
  TempDir dir;
  write_text(dir / "q.ply", kAsciiPly);
  Image tex(4, 4, 3, 0.25f);
  write_image(dir / "tex.png", tex);
  const Mesh m = read_ply(dir / "q.ply");
  ASSERT_EQ(m.faces.size(), 2u);
  ASSERT_TRUE(m.has_colors());
  EXPECT_TRUE(m.colors[1].isApprox(Eigen::Vector3f(0, 1, 0)));
  ASSERT_TRUE(m.has_uvs());
  // PLY's t grows upward: (1, 1) becomes (1, 0).
  EXPECT_TRUE(m.uvs[2].isApprox(Eigen::Vector2f(1, 0)));
  ASSERT_TRUE(m.materials[0].base_color_texture);
  EXPECT_TRUE(*m.materials[0].base_color_texture == read_image(dir / "tex.png"));
  for (std::size_t f = 0; f < 2; ++f) EXPECT_GT(face_normal(m, f).z(), 0.99f);
}

std::vector<std::uint8_t> binary_ply(bool big_endian, int bad_index = -1) {
  std::string header =
      std::string("ply\nformat ") + (big_endian ? "binary_big_endian" : "binary_little_endian") +
      " 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "property float nx\nproperty float ny\nproperty float nz\n"
      "element face 1\nproperty list uchar int vertex_indices\n"
      "property list uchar float texcoord\nend_header\n";
  std::vector<std::uint8_t> out(header.begin(), header.end());
  auto put = [&](const void* p, std::size_t n) {
    const auto* b = static_cast<const std::uint8_t*>(p);
    std::vector<std::uint8_t> v(b, b + n);
    if (big_endian) std::reverse(v.begin(), v.end());
    out.insert(out.end(), v.begin(), v.end());
  };
  const float verts[3][6] = {{0, 0, 0, 0, 0, 3}, {1, 0, 0, 0, 0, 3}, {0, 1, 0, 0, 0, 3}};
  for (const auto& v : verts) {
    for (float x : v) put(&x, 4);
  }
  out.push_back(3);
  for (int i : {0, 1, bad_index >= 0 ? bad_index : 2}) put(&i, 4);
  out.push_back(6);
  for (float t : {0.0f, 0.0f, 1.0f, 0.0f, 0.0f, 1.0f}) put(&t, 4);
  return out;
}

TEST(ReadPly, BinaryBothEndiansWithCornerUvsAndNormals) {
  TempDir dir;
  for (const bool big : {false, true}) {
    write_bytes(dir / "b.ply", binary_ply(big));
    const Mesh m = read_ply(dir / "b.ply");
    ASSERT_EQ(m.faces.size(), 1u) << big;
    EXPECT_TRUE(m.positions[1].isApprox(Eigen::Vector3f(1, 0, 0))) << big;
    ASSERT_TRUE(m.has_normals());
    EXPECT_TRUE(m.normals[0].isApprox(Eigen::Vector3f(0, 0, 1))) << big;
    ASSERT_TRUE(m.has_uvs());
    EXPECT_EQ(m.uv_faces[0], Eigen::Vector3i(0, 1, 2));
    EXPECT_TRUE(m.uvs[2].isApprox(Eigen::Vector2f(0, 0))) << big;  // texcoord (0, 1) flipped
    EXPECT_TRUE(m.uvs[0].isApprox(Eigen::Vector2f(0, 1))) << big;
  }
}

TEST(ReadPly, HostileFilesAreInputErrorsNotCrashes) {
  TempDir dir;
  // A quad with index 10⁹ (Open3D 0.16 segfaults on this one).
  std::string quad = kAsciiPly;
  quad.replace(quad.find("4 0 1 2 3"), 9, "4 0 1 2 1000000000");
  write_text(dir / "quad.ply", quad);
  EXPECT_THROW(read_ply(dir / "quad.ply"), InputError);
  // A header claiming 2·10⁹ vertices in a file of a few hundred bytes.
  write_text(dir / "huge.ply",
             "ply\nformat binary_little_endian 1.0\nelement vertex 2000000000\n"
             "property float x\nproperty float y\nproperty float z\nend_header\n");
  EXPECT_THROW(read_ply(dir / "huge.ply"), InputError);
  // Truncated binary data, an out-of-range index, no end_header, not a PLY at all.
  std::vector<std::uint8_t> b = binary_ply(false);
  b.resize(b.size() - 10);
  write_bytes(dir / "cut.ply", b);
  EXPECT_THROW(read_ply(dir / "cut.ply"), InputError);
  write_bytes(dir / "index.ply", binary_ply(false, 7));
  EXPECT_THROW(read_ply(dir / "index.ply"), InputError);
  write_text(dir / "nohead.ply", "ply\nformat ascii 1.0\nelement vertex 3\n");
  EXPECT_THROW(read_ply(dir / "nohead.ply"), InputError);
  write_text(dir / "text.ply", "hello\n");
  try {
    read_ply(dir / "text.ply");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("text.ply"), std::string::npos);
  }
}

TEST(ReadPly, MissingTextureIsAWarning) {
  TempDir dir;
  write_text(dir / "q.ply", kAsciiPly);
  ReadReport report;
  const Mesh m = read_mesh(dir / "q.ply", &report);
  EXPECT_FALSE(m.materials[0].base_color_texture);
  EXPECT_TRUE(has_warning(report, "tex.png"));
}

// write_ply → read_ply gives back the same vertices, faces, per-vertex normals and colours, in
// binary little-endian form; normals indexed otherwise (per corner) are left out, not garbled.
TEST(WritePly, BinaryRoundTripKeepsPositionsFacesNormalsAndColours) {
  TempDir dir;
  Mesh m = make_icosphere(2, 0.7f);  // 320 faces, unit normals indexed like the positions
  ASSERT_EQ(m.normal_faces, m.faces);
  for (std::size_t v = 0; v < m.positions.size(); ++v) {
    // Colours on the uchar grid, so that they come back exactly (up to float rounding).
    m.colors.emplace_back(static_cast<float>(v % 256) / 255.0f,
                          static_cast<float>((7 * v) % 256) / 255.0f, 1.0f);
  }
  m.materials = {Material{}};
  write_mesh(dir / "sphere.PLY", m);  // the dispatch ignores case
  const std::vector<std::uint8_t> bytes = read_bytes(dir / "sphere.PLY");
  const std::string head(bytes.begin(), bytes.begin() + 36);
  EXPECT_EQ(head.rfind("ply\nformat binary_little_endian 1.0\n", 0), 0u) << head;
  const Mesh r = read_ply(dir / "sphere.PLY");
  ASSERT_EQ(r.positions.size(), m.positions.size());
  ASSERT_EQ(r.faces, m.faces);
  EXPECT_EQ(r.positions, m.positions);  // float32 written raw: bit-identical
  ASSERT_TRUE(r.has_normals());
  EXPECT_EQ(r.normal_faces, r.faces);
  ASSERT_TRUE(r.has_colors());
  for (std::size_t v = 0; v < m.positions.size(); ++v) {
    EXPECT_TRUE(r.normals[v].isApprox(m.normals[v], 1e-6f)) << v;
    EXPECT_TRUE(r.colors[v].isApprox(m.colors[v], 1e-6f)) << v;
  }
  EXPECT_FALSE(r.has_uvs());
  // Size: header + 27 bytes per vertex (xyz, normal, rgb) + 13 per face.
  const std::size_t body = m.positions.size() * 27 + m.faces.size() * 13;
  ASSERT_GT(bytes.size(), body);
  EXPECT_LT(bytes.size() - body, 400u);

  // The cube's normals are per face corner: written without normals, geometry intact.
  const Mesh cube = make_cube(2.0f);
  write_ply(dir / "cube.ply", cube);
  const Mesh rc = read_mesh(dir / "cube.ply");
  EXPECT_FALSE(rc.has_normals());
  EXPECT_FALSE(rc.has_colors());
  EXPECT_EQ(rc.positions, cube.positions);
  EXPECT_EQ(rc.faces, cube.faces);
}

TEST(WritePly, BadMeshOrDirectoryLeavesNoFile) {
  TempDir dir;
  EXPECT_THROW(write_ply(dir / "empty.ply", Mesh{}), InputError);
  Mesh bad = make_icosphere(0);
  bad.faces[3] = Eigen::Vector3i(0, 1, 999);
  EXPECT_THROW(write_ply(dir / "bad.ply", bad), InputError);
  EXPECT_THROW(write_ply(dir / "no_such_dir" / "m.ply", make_icosphere(0)), IoError);
  EXPECT_TRUE(fs::is_empty(dir.path()));
}

}  // namespace
}  // namespace e3d

namespace e3d {
namespace {

using namespace e3d::test;

// Corrupts `bytes` at a few deterministic pseudo-random places per round and reads the result:
// every outcome must be a mesh or an e3d::Error, never a crash or a foreign exception.
template <typename Reader>
void fuzz(const std::vector<std::uint8_t>& bytes, const fs::path& path, int rounds, Reader read,
          std::size_t first = 0) {
  std::uint64_t state = 0x9E3779B97F4A7C15ull;
  auto next = [&] {
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return state;
  };
  int errors = 0;
  for (int r = 0; r < rounds; ++r) {
    std::vector<std::uint8_t> b = bytes;
    const int edits = 1 + static_cast<int>(next() % 4);
    for (int e = 0; e < edits; ++e) {
      const std::size_t at = first + next() % (std::min(b.size(), first + 4096) - first);
      b[at] = static_cast<std::uint8_t>(next());
    }
    if (r % 7 == 0) b.resize(first + next() % (b.size() - first));
    write_bytes(path, b);
    try {
      read(path);
    } catch (const Error&) {
      ++errors;
    } catch (const std::exception& e) {
      ADD_FAILURE() << "round " << r << ": foreign exception " << e.what();
    }
  }
  EXPECT_GT(errors, 0);  // the corruption was noticed at least sometimes
}

TEST(BadInput, CorruptedFilesNeverCrash) {
  TempDir dir;
  struct Quiet {  // hundreds of expected warnings
    spdlog::level::level_enum saved = spdlog::get_level();
    Quiet() { spdlog::set_level(spdlog::level::off); }
    ~Quiet() { spdlog::set_level(saved); }
  } quiet;
  fuzz(read_bytes(box_glb()), dir / "f.glb", 300, [](const fs::path& p) { read_gltf(p); });
  fuzz(
      read_bytes(fuze_obj()), dir / "f.obj", 150, [](const fs::path& p) { read_obj(p); }, 300);
  std::string ply = kAsciiPly;
  fuzz(std::vector<std::uint8_t>(ply.begin(), ply.end()), dir / "a.ply", 300,
       [](const fs::path& p) { read_ply(p); });
  fuzz(binary_ply(false), dir / "b.ply", 300, [](const fs::path& p) { read_ply(p); });
}

}  // namespace
}  // namespace e3d
