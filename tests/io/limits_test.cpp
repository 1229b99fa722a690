// Size lies and decompression bombs (ReadLimits in io/mesh_io.hpp): a PLY header claiming 10^12
// vertices, a glTF buffer claiming 4 GiB in a small file, an accessor claiming more elements than
// the limit, image headers declaring 100000×100000 pixels. Each is refused with an InputError that
// names the size, the limit and the option that raises it, and (where the allocation probe runs,
// i.e. outside AddressSanitizer builds) before any large allocation.
#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "core/error.hpp"
#include "core/image_io.hpp"
#include "io/alloc_probe.hpp"
#include "io/io_test_util.hpp"
#include "io/mesh_io.hpp"

namespace e3d {
namespace {

using namespace e3d::test;

constexpr std::size_t kSmallAllocation = std::size_t{64} << 20;

// The InputError message of `read`, with the largest allocation it made checked.
std::string refusal(const std::function<void()>& read) {
  reset_largest_allocation();
  std::string message = "(no InputError)";
  try {
    read();
  } catch (const InputError& e) {
    message = e.what();
  }
  if (allocation_probe_active()) {
    EXPECT_LT(largest_allocation(), kSmallAllocation) << "allocated before refusing: " << message;
  }
  return message;
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

void put_be32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  for (int k = 3; k >= 0; --k) out.push_back(static_cast<std::uint8_t>(v >> (8 * k)));
}

// A PNG signature and IHDR declaring w × h RGB pixels, then a tiny IDAT and IEND (CRCs are not
// checked before the header is read, which is the point).
std::vector<std::uint8_t> png_header_only(std::uint32_t w, std::uint32_t h) {
  std::vector<std::uint8_t> b = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  put_be32(b, 13);
  b.insert(b.end(), {'I', 'H', 'D', 'R'});
  put_be32(b, w);
  put_be32(b, h);
  b.insert(b.end(), {8, 2, 0, 0, 0});
  put_be32(b, 0);
  put_be32(b, 2);
  b.insert(b.end(), {'I', 'D', 'A', 'T', 0x78, 0x9c});
  put_be32(b, 0);
  put_be32(b, 0);
  b.insert(b.end(), {'I', 'E', 'N', 'D'});
  put_be32(b, 0);
  return b;
}

// A JPEG SOI and a baseline SOF0 declaring w × h, three components.
std::vector<std::uint8_t> jpeg_header_only(std::uint16_t w, std::uint16_t h) {
  return {0xFF,
          0xD8,
          0xFF,
          0xC0,
          0x00,
          0x11,
          0x08,
          static_cast<std::uint8_t>(h >> 8),
          static_cast<std::uint8_t>(h),
          static_cast<std::uint8_t>(w >> 8),
          static_cast<std::uint8_t>(w),
          0x03,
          0x01,
          0x22,
          0x00,
          0x02,
          0x11,
          0x01,
          0x03,
          0x11,
          0x01,
          0xFF,
          0xD9};
}

// One triangle whose material's base-colour texture is `image`, embedded in a GLB bufferView.
fs::path glb_with_texture(const fs::path& path, const std::vector<std::uint8_t>& image) {
  GltfFile g;
  const std::vector<float> pos = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  const std::vector<float> uv = {0, 0, 1, 0, 0, 1};
  const int pa = g.add_accessor(g.add_view(pos), 0, 5126, 3, "VEC3");
  const int ta = g.add_accessor(g.add_view(uv), 0, 5126, 3, "VEC2");
  const int iv = g.add_view(image.data(), image.size());
  g.json["meshes"] = nlohmann::json::array(
      {{{"primitives",
         {{{"attributes", {{"POSITION", pa}, {"TEXCOORD_0", ta}}}, {"material", 0}}}}}});
  g.json["nodes"] = nlohmann::json::array({{{"mesh", 0}}});
  g.json["scenes"] = nlohmann::json::array({{{"nodes", {0}}}});
  g.json["images"] = nlohmann::json::array({{{"bufferView", iv}, {"mimeType", "image/png"}}});
  g.json["textures"] = nlohmann::json::array({{{"source", 0}}});
  g.json["materials"] =
      nlohmann::json::array({{{"pbrMetallicRoughness", {{"baseColorTexture", {{"index", 0}}}}}}});
  return g.write_glb(path);
}

TEST(ReadLimits, PlyHeaderClaimingATrillionVerticesIsRefusedBeforeAllocating) {
  TempDir dir;
  const std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\n"
      "property float x\nproperty float y\nproperty float z\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n";
  write_text(dir / "lie.ply", header + std::string(64, '\0'));
  const std::string m = refusal([&] { (void)read_mesh(dir / "lie.ply"); });
  EXPECT_TRUE(contains(m, "lie.ply")) << m;
  EXPECT_TRUE(contains(m, "more data than the file holds")) << m;
  // Counts the file could hold but the limit does not allow name the option.
  std::string body;
  for (int k = 0; k < 40; ++k) body += "0 0 0\n";
  write_text(dir / "big.ply",
             "ply\nformat ascii 1.0\nelement vertex 40\nproperty float x\n"
             "property float y\nproperty float z\nend_header\n" +
                 body);
  ReadOptions small;
  small.limits.max_faces = 10;
  const std::string m2 = refusal([&] { (void)read_mesh(dir / "big.ply", nullptr, small); });
  EXPECT_TRUE(contains(m2, "40 vertices")) << m2;
  EXPECT_TRUE(contains(m2, "limit of 30")) << m2;
  EXPECT_TRUE(contains(m2, "--max-faces")) << m2;
}

TEST(ReadLimits, GltfBufferClaimingFourGibibytesInASmallFileIsRefused) {
  TempDir dir;
  GltfFile g;
  const std::vector<float> pos = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  g.add_accessor(g.add_view(pos), 0, 5126, 3, "VEC3");
  g.json["meshes"] =
      nlohmann::json::array({{{"primitives", {{{"attributes", {{"POSITION", 0}}}}}}}});
  const std::size_t four_gib = std::size_t{4} << 30;

  // .gltf + .bin: the declared length against the file's size, before anything is read.
  g.write_gltf(dir.path(), "lie");
  nlohmann::json j = nlohmann::json::parse(read_bytes(dir / "lie.gltf"));
  j["buffers"][0]["byteLength"] = four_gib;
  write_text(dir / "lie.gltf", j.dump());
  std::string m = refusal([&] { (void)read_mesh(dir / "lie.gltf"); });
  EXPECT_TRUE(contains(m, "buffers[0] declares a byteLength of 4294967296")) << m;
  EXPECT_TRUE(contains(m, "has 36 bytes")) << m;
  ReadOptions small;
  small.limits.max_file_bytes = 1000;
  m = refusal([&] { (void)read_mesh(dir / "lie.gltf", nullptr, small); });
  EXPECT_TRUE(contains(m, "limit of 1000")) << m;
  EXPECT_TRUE(contains(m, "max_file_bytes")) << m;

  // .glb: the BIN chunk holds 36 bytes.
  j = g.json;
  j["buffers"] = nlohmann::json::array({{{"byteLength", four_gib}}});
  write_bytes(dir / "lie.glb", glb_bytes(j, g.bin));
  m = refusal([&] { (void)read_mesh(dir / "lie.glb"); });
  EXPECT_TRUE(contains(m, "lie.glb")) << m;
  EXPECT_TRUE(contains(m, "byteLength")) << m;
}

TEST(ReadLimits, AccessorClaimingMoreElementsThanTheLimitIsRefused) {
  TempDir dir;
  GltfFile g;
  const std::vector<float> pos = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  const int v = g.add_view(pos);
  g.add_accessor(v, 0, 5126, 3, "VEC3");
  g.json["accessors"][0]["count"] = std::size_t{1} << 40;
  g.json["meshes"] =
      nlohmann::json::array({{{"primitives", {{{"attributes", {{"POSITION", 0}}}}}}}});
  g.write_glb(dir / "count.glb");
  const std::string m = refusal([&] { (void)read_mesh(dir / "count.glb"); });
  EXPECT_TRUE(contains(m, "claims 1099511627776 elements")) << m;
  EXPECT_TRUE(contains(m, "--max-faces")) << m;
}

TEST(ReadLimits, ImageHeadersDeclaringHugeSizesAreRefusedBeforeDecoding) {
  TempDir dir;
  // 100000² (beyond any limit) and 10000² (beyond ReadLimits' 8192², within Image::kMaxPixels, so
  // only the read option stops OpenCV from decoding it).
  for (const std::uint32_t side : {100000u, 10000u}) {
    const fs::path glb = glb_with_texture(dir / "bomb.glb", png_header_only(side, side));
    const std::string m = refusal([&] { (void)read_mesh(glb); });
    const std::string size = std::to_string(side) + "x" + std::to_string(side);
    EXPECT_TRUE(contains(m, "the PNG header declares " + size)) << m;
    EXPECT_TRUE(contains(m, "--max-texture-pixels")) << m;
  }
  const fs::path jpeg = glb_with_texture(dir / "bomb.glb", jpeg_header_only(60000, 60000));
  std::string m = refusal([&] { (void)read_mesh(jpeg); });
  EXPECT_TRUE(contains(m, "the JPEG header declares 60000x60000")) << m;

  // The same file as an OBJ texture, and in an external glTF image.
  write_bytes(dir / "bomb.png", png_header_only(100000, 100000));
  write_text(dir / "a.mtl", "newmtl m\nmap_Kd bomb.png\n");
  write_text(dir / "a.obj", "mtllib a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n");
  m = refusal([&] { (void)read_mesh(dir / "a.obj"); });
  EXPECT_TRUE(contains(m, "a.obj: material 'm': texture 'bomb.png'")) << m;
  EXPECT_TRUE(contains(m, "100000x100000")) << m;

  // A real texture over a lowered limit, and under the default.
  const fs::path real = glb_with_texture(dir / "real.glb", encode_png(Image(64, 64, 3, 0.5f)));
  ReadOptions small;
  small.limits.max_texture_pixels = 1000;
  m = refusal([&] { (void)read_mesh(real, nullptr, small); });
  EXPECT_TRUE(contains(m, "64x64 = 4096 pixels, more than the limit of 1000")) << m;
  EXPECT_EQ(read_mesh(real).materials[0].base_color_texture->width(), 64);
}

TEST(ReadLimits, TexturesInFormatsWithoutACheckableHeaderAreRefused) {
  TempDir dir;
  write_text(dir / "tex.ppm", "P6\n100000 100000\n255\n");
  write_text(dir / "a.mtl", "newmtl m\nmap_Kd tex.ppm\n");
  write_text(dir / "a.obj", "mtllib a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n");
  const std::string m = refusal([&] { (void)read_mesh(dir / "a.obj"); });
  EXPECT_TRUE(contains(m, "not a PNG, JPEG, WebP or BMP image")) << m;
}

}  // namespace
}  // namespace e3d
