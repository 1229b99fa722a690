// Confinement of a model's external references to its folder (ReadOptions in io/mesh_io.hpp): one
// crafted file per way out (path escape, absolute path, symbolic link out, percent-encoded
// escape, a URI scheme), for glTF buffers and images, OBJ mtllib, MTL map_Kd and PLY TextureFile;
// each is refused naming the model and the reference, and read with allow_external_files.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "core/error.hpp"
#include "core/image_io.hpp"
#include "io/io_test_util.hpp"
#include "io/mesh_io.hpp"

namespace e3d {
namespace {

using namespace e3d::test;

// Layout of every test: <tmp>/outside/ holds the "secret" files, <tmp>/model/ the model.
struct Layout {
  TempDir tmp;
  fs::path outside = tmp / "outside";
  fs::path model = tmp / "model";
  Layout() {
    fs::create_directories(outside);
    fs::create_directories(model);
  }
};

// One triangle; its buffer is the caller's to write and name.
GltfFile triangle() {
  GltfFile g;
  const std::vector<float> pos = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  const int v = g.add_view(pos);
  const int a = g.add_accessor(v, 0, 5126, 3, "VEC3");
  g.json["meshes"] =
      nlohmann::json::array({{{"primitives", {{{"attributes", {{"POSITION", a}}}}}}}});
  g.json["nodes"] = nlohmann::json::array({{{"mesh", 0}}});
  g.json["scenes"] = nlohmann::json::array({{{"nodes", {0}}}});
  g.json["scene"] = 0;
  return g;
}

// Writes `dir`/m.gltf whose buffer 0 is `uri`, and the buffer's bytes at `bin` (if not empty).
fs::path gltf_with_buffer(const fs::path& dir, const std::string& uri, const fs::path& bin) {
  const GltfFile g = triangle();
  nlohmann::json j = g.json;
  j["buffers"] = nlohmann::json::array({{{"byteLength", g.bin.size()}, {"uri", uri}}});
  if (!bin.empty()) write_bytes(bin, g.bin);
  write_text(dir / "m.gltf", j.dump());
  return dir / "m.gltf";
}

// Writes `dir`/m.gltf with its buffer beside it and images[0] = `uri`.
fs::path gltf_with_image(const fs::path& dir, const std::string& uri) {
  const GltfFile g = triangle();
  nlohmann::json j = g.json;
  j["buffers"] = nlohmann::json::array({{{"byteLength", g.bin.size()}, {"uri", "m.bin"}}});
  j["images"] = nlohmann::json::array({{{"uri", uri}}});
  write_bytes(dir / "m.bin", g.bin);
  write_text(dir / "m.gltf", j.dump());
  return dir / "m.gltf";
}

void write_png(const fs::path& path) { write_image(path, Image(4, 4, 3, 0.5f)); }

std::string base64(const std::vector<std::uint8_t>& bytes) {
  static const char* kAlphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (std::size_t i = 0; i < bytes.size(); i += 3) {
    const std::uint32_t n = (std::uint32_t{bytes[i]} << 16) |
                            (i + 1 < bytes.size() ? std::uint32_t{bytes[i + 1]} << 8 : 0) |
                            (i + 2 < bytes.size() ? std::uint32_t{bytes[i + 2]} : 0);
    out += kAlphabet[(n >> 18) & 63];
    out += kAlphabet[(n >> 12) & 63];
    out += i + 1 < bytes.size() ? kAlphabet[(n >> 6) & 63] : '=';
    out += i + 2 < bytes.size() ? kAlphabet[n & 63] : '=';
  }
  return out;
}

ReadOptions allowed() {
  ReadOptions o;
  o.allow_external_files = true;
  return o;
}

// The message of the InputError that reading `path` throws ("(no InputError)" otherwise).
std::string refusal(const fs::path& path) {
  try {
    (void)read_mesh(path);
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no InputError)";
}

// A refusal names the model file, the reference as written, why, and the way to allow it.
void expect_refused(const fs::path& model, const std::string& reference, const std::string& why) {
  const std::string m = refusal(model);
  EXPECT_NE(m.find(model.string()), std::string::npos) << m;
  EXPECT_NE(m.find("'" + reference + "'"), std::string::npos) << m;
  EXPECT_NE(m.find(why), std::string::npos) << m;
  EXPECT_NE(m.find("--allow-external-files"), std::string::npos) << m;
}

TEST(Confinement, GltfBufferThatLeavesTheFolderIsRefusedUnlessAllowed) {
  Layout l;
  const fs::path m = gltf_with_buffer(l.model, "../outside/secret.bin", l.outside / "secret.bin");
  expect_refused(m, "../outside/secret.bin", "through '..'");
  EXPECT_EQ(read_mesh(m, nullptr, allowed()).faces.size(), 1u);
  // A '..' that stays inside is fine.
  fs::create_directories(l.model / "sub");
  gltf_with_buffer(l.model, "sub/../sub/b.bin", l.model / "sub" / "b.bin");
  EXPECT_EQ(read_mesh(m).faces.size(), 1u);
}

TEST(Confinement, GltfAbsoluteAndSchemeUrisAreRefused) {
  Layout l;
  const fs::path secret = l.outside / "secret.bin";
  fs::path m = gltf_with_buffer(l.model, secret.string(), secret);
  expect_refused(m, secret.string(), "absolute path");
  // tinygltf joins every URI onto the model's folder, so even when allowed an absolute URI does
  // not reach the file.
  EXPECT_THROW((void)read_mesh(m, nullptr, allowed()), InputError);
  m = gltf_with_buffer(l.model, "file://" + secret.string(), {});
  expect_refused(m, "file://" + secret.string(), "scheme 'file:'");
  m = gltf_with_buffer(l.model, "https://example.com/secret.bin", {});
  expect_refused(m, "https://example.com/secret.bin", "scheme 'https:'");
  m = gltf_with_buffer(l.model, "C:\\Users\\x\\secret.bin", {});
  expect_refused(m, "C:\\Users\\x\\secret.bin", "absolute Windows path");
}

TEST(Confinement, PercentEncodedEscapesAreDecodedBeforeTheCheck) {
  Layout l;
  const std::vector<std::string> uris = {
      "%2e%2e/outside/secret.bin", "%2E%2E%2Foutside%2Fsecret.bin", "..%2foutside/secret.bin",
      "%2F" + l.outside.relative_path().string() + "/secret.bin"};
  for (const std::string& uri : uris) {
    const fs::path m = gltf_with_buffer(l.model, uri, l.outside / "secret.bin");
    const std::string msg = refusal(m);
    EXPECT_NE(msg.find("'" + uri + "'"), std::string::npos) << msg;
    EXPECT_NE(msg.find("only inside its folder"), std::string::npos) << msg;
  }
  const fs::path m = gltf_with_buffer(l.model, "bad%zzname.bin", {});
  expect_refused(m, "bad%zzname.bin", "malformed percent-escape");
  // Percent-encoded names inside the folder still work.
  gltf_with_buffer(l.model, "with%20space.bin", l.model / "with space.bin");
  EXPECT_EQ(read_mesh(m).faces.size(), 1u);
}

TEST(Confinement, SymbolicLinksLeadingOutAreRefused) {
  Layout l;
  const fs::path m = gltf_with_buffer(l.model, "link.bin", l.outside / "secret.bin");
  fs::create_symlink(l.outside / "secret.bin", l.model / "link.bin");
  expect_refused(m, "link.bin", "symbolic link");
  EXPECT_EQ(read_mesh(m, nullptr, allowed()).faces.size(), 1u);
  // A linked folder, and a link that stays inside.
  fs::create_directory_symlink(l.outside, l.model / "linked");
  gltf_with_buffer(l.model, "linked/secret.bin", {});
  expect_refused(m, "linked/secret.bin", "symbolic link");
  write_bytes(l.model / "real.bin", read_bytes(l.outside / "secret.bin"));
  fs::create_symlink("real.bin", l.model / "inner.bin");
  gltf_with_buffer(l.model, "inner.bin", {});
  EXPECT_EQ(read_mesh(m).faces.size(), 1u);
}

TEST(Confinement, GltfImagesAreConfinedAndDataUrisStillWork) {
  Layout l;
  write_png(l.outside / "x.png");
  fs::path m = gltf_with_image(l.model, "../outside/x.png");
  expect_refused(m, "../outside/x.png", "through '..'");
  m = gltf_with_image(l.model, (l.outside / "x.png").string());
  expect_refused(m, (l.outside / "x.png").string(), "absolute path");
  // An image inside, and data: URIs for both the buffer and the image (a textured material).
  write_png(l.model / "x.png");
  m = gltf_with_image(l.model, "x.png");
  EXPECT_EQ(read_mesh(m).faces.size(), 1u);
  const GltfFile g = triangle();
  nlohmann::json j = g.json;
  j["buffers"] =
      nlohmann::json::array({{{"byteLength", g.bin.size()},
                              {"uri", "data:application/octet-stream;base64," + base64(g.bin)}}});
  j["images"] = nlohmann::json::array(
      {{{"uri", "data:image/png;base64," + base64(encode_png(Image(2, 3, 3, 0.25f)))}}});
  j["textures"] = nlohmann::json::array({{{"source", 0}}});
  j["materials"] =
      nlohmann::json::array({{{"pbrMetallicRoughness", {{"baseColorTexture", {{"index", 0}}}}}}});
  j["meshes"][0]["primitives"][0]["material"] = 0;
  write_text(l.model / "embedded.gltf", j.dump());
  const Mesh e = read_mesh(l.model / "embedded.gltf");
  ASSERT_TRUE(e.materials[0].base_color_texture);
  EXPECT_EQ(e.materials[0].base_color_texture->width(), 3);
}

TEST(Confinement, ObjMtllibAndMapKdAreConfined) {
  Layout l;
  write_png(l.outside / "tex.png");
  write_text(l.outside / "secret.mtl", "newmtl m\nKd 1 1 1\nmap_Kd tex.png\n");
  const std::string tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n";
  write_text(l.model / "a.obj",
             "mtllib ../outside/secret.mtl\n" + tri + "usemtl m\nf 1/1 2/2 3/3\n");
  expect_refused(l.model / "a.obj", "../outside/secret.mtl", "through '..'");
  EXPECT_TRUE(read_mesh(l.model / "a.obj", nullptr, allowed()).materials[0].base_color_texture);

  // An MTL inside whose map_Kd leaves the folder: relative, absolute, through a link.
  const std::string obj = "mtllib a.mtl\n" + tri + "usemtl m\nf 1/1 2/2 3/3\n";
  write_text(l.model / "a.obj", obj);
  const std::vector<std::string> maps = {"../outside/tex.png", (l.outside / "tex.png").string(),
                                         "link/tex.png"};
  for (const std::string& map : maps) {
    write_text(l.model / "a.mtl", "newmtl m\nKd 1 1 1\nmap_Kd " + map + "\n");
    if (map == "link/tex.png") fs::create_directory_symlink(l.outside, l.model / "link");
    expect_refused(l.model / "a.obj", map, "map_Kd of material 'm'");
    EXPECT_TRUE(read_mesh(l.model / "a.obj", nullptr, allowed()).materials[0].base_color_texture)
        << map;
  }
  // An exporter's absolute path whose file is shipped beside the MTL is read from there.
  write_png(l.model / "tex.png");
  write_text(l.model / "a.mtl", "newmtl m\nKd 1 1 1\nmap_Kd C:\\Users\\artist\\tex.png\n");
  EXPECT_TRUE(read_mesh(l.model / "a.obj").materials[0].base_color_texture);
  write_text(l.model / "a.mtl",
             "newmtl m\nKd 1 1 1\nmap_Kd " + (l.outside / "tex.png").string() + "\n");
  ReadReport report;
  EXPECT_TRUE(read_mesh(l.model / "a.obj", &report).materials[0].base_color_texture);
  // An MTL in a subfolder names its texture relative to itself, and may not climb out either.
  fs::create_directories(l.model / "mat");
  write_text(l.model / "a.obj", "mtllib mat/a.mtl\n" + tri + "usemtl m\nf 1/1 2/2 3/3\n");
  write_text(l.model / "mat" / "a.mtl", "newmtl m\nmap_Kd ../tex.png\n");
  EXPECT_TRUE(read_mesh(l.model / "a.obj").materials[0].base_color_texture);
  write_text(l.model / "mat" / "a.mtl", "newmtl m\nmap_Kd ../../outside/tex.png\n");
  expect_refused(l.model / "a.obj", "../../outside/tex.png", "through '..'");
}

TEST(Confinement, PlyTextureFileIsConfined) {
  Layout l;
  write_png(l.outside / "tex.png");
  const std::string body =
      "element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "property float s\nproperty float t\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n"
      "0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n3 0 1 2\n";
  write_text(l.model / "a.ply",
             "ply\nformat ascii 1.0\ncomment TextureFile ../outside/tex.png\n" + body);
  expect_refused(l.model / "a.ply", "../outside/tex.png", "comment TextureFile");
  EXPECT_TRUE(read_mesh(l.model / "a.ply", nullptr, allowed()).materials[0].base_color_texture);
}

TEST(Confinement, MissingFileInsideTheFolderIsStillAWarning) {
  Layout l;
  const fs::path m = gltf_with_image(l.model, "missing.png");
  ReadReport report;
  EXPECT_EQ(read_mesh(m, &report).faces.size(), 1u);
  EXPECT_TRUE(has_warning(report, "missing.png"));
}

}  // namespace
}  // namespace e3d
