#pragma once
// Fixtures shared by the io tests: temporary directories, per-face-corner comparison of meshes,
// and a small glTF writer for hand-made (and deliberately broken) files.

#include <gtest/gtest.h>

#include <unistd.h>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/mesh.hpp"
#include "io/mesh_io.hpp"

namespace e3d::test {

namespace fs = std::filesystem;

inline fs::path data_dir() { return fs::path(E3D_TEST_DATA_DIR); }
inline fs::path examples_dir() { return fs::path(E3D_EXAMPLES_DIR); }

inline fs::path truck_glb() { return data_dir() / "CesiumMilkTruck" / "CesiumMilkTruck.glb"; }
inline fs::path box_glb() { return data_dir() / "BoxTextured" / "BoxTextured.glb"; }
inline fs::path fuze_obj() { return data_dir() / "fuze" / "fuze.obj"; }
inline fs::path spot_obj() { return examples_dir() / "spot" / "spot.obj"; }

// A fresh directory under the system temp dir, removed with everything in it at scope exit.
class TempDir {
 public:
  TempDir() {
    static std::atomic<int> counter{0};
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = "e3d_io_" + std::to_string(::getpid()) + "_" + std::to_string(counter++);
    if (info != nullptr) name += std::string("_") + info->name();
    path_ = fs::temp_directory_path() / name;
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const fs::path& path() const { return path_; }
  [[nodiscard]] fs::path operator/(const std::string& name) const { return path_ / name; }

 private:
  fs::path path_;
};

// True when one of the reader's warnings contains `text`.
inline bool has_warning(const ReadReport& r, const std::string& text) {
  for (const auto& w : r.warnings) {
    if (w.find(text) != std::string::npos) return true;
  }
  return false;
}

inline void write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

inline std::vector<std::uint8_t> read_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

inline void write_bytes(const fs::path& path, const std::vector<std::uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
}

inline std::vector<std::string> files_in(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// Face indices in the order a GLB write + read gives back: grouped by material, stable.
inline std::vector<std::size_t> faces_grouped_by_material(const Mesh& m) {
  std::vector<std::size_t> order(m.faces.size());
  for (std::size_t f = 0; f < order.size(); ++f) order[f] = f;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return m.material_of(a) < m.material_of(b);
  });
  return order;
}

// Expects `b` to have, face by face and corner by corner, the positions, UVs and normals of `a`
// taken in `order_a`, and the same material per face.
inline void expect_same_corners(const Mesh& a, const std::vector<std::size_t>& order_a,
                                const Mesh& b, float tol = 1e-6f) {
  ASSERT_EQ(order_a.size(), b.faces.size());
  ASSERT_EQ(a.has_uvs(), b.has_uvs());
  ASSERT_EQ(a.has_normals(), b.has_normals());
  ASSERT_EQ(a.has_colors(), b.has_colors());
  std::size_t bad_p = 0, bad_t = 0, bad_n = 0, bad_c = 0, bad_m = 0;
  for (std::size_t fb = 0; fb < b.faces.size(); ++fb) {
    const std::size_t fa = order_a[fb];
    if (a.material_of(fa) != b.material_of(fb)) ++bad_m;
    for (int k = 0; k < 3; ++k) {
      const auto pa = a.positions[static_cast<std::size_t>(a.faces[fa][k])];
      const auto pb = b.positions[static_cast<std::size_t>(b.faces[fb][k])];
      if ((pa - pb).cwiseAbs().maxCoeff() > tol) ++bad_p;
      if (a.has_uvs()) {
        const auto ta = a.uvs[static_cast<std::size_t>(a.uv_faces[fa][k])];
        const auto tb = b.uvs[static_cast<std::size_t>(b.uv_faces[fb][k])];
        if ((ta - tb).cwiseAbs().maxCoeff() > tol) ++bad_t;
      }
      if (a.has_normals()) {
        const auto na = a.normals[static_cast<std::size_t>(a.normal_faces[fa][k])];
        const auto nb = b.normals[static_cast<std::size_t>(b.normal_faces[fb][k])];
        if ((na - nb).cwiseAbs().maxCoeff() > tol) ++bad_n;
      }
      if (a.has_colors()) {
        const auto ca = a.colors[static_cast<std::size_t>(a.faces[fa][k])];
        const auto cb = b.colors[static_cast<std::size_t>(b.faces[fb][k])];
        if ((ca - cb).cwiseAbs().maxCoeff() > tol) ++bad_c;
      }
    }
  }
  EXPECT_EQ(bad_p, 0u) << "corner positions differ";
  EXPECT_EQ(bad_t, 0u) << "corner UVs differ";
  EXPECT_EQ(bad_n, 0u) << "corner normals differ";
  EXPECT_EQ(bad_c, 0u) << "corner colours differ";
  EXPECT_EQ(bad_m, 0u) << "face materials differ";
}

// Builds glTF files by hand: JSON with nlohmann, one binary buffer.
// A GLB of `json` (its buffers as given) and the BIN chunk `bin`: the 12-byte header, then the
// JSON chunk padded with spaces and the BIN chunk padded with zeros to 4 bytes (glTF 2.0, "GLB
// File Format Specification").
inline std::vector<std::uint8_t> glb_bytes(const nlohmann::json& json,
                                           std::vector<std::uint8_t> bin) {
  std::string text = json.dump();
  while (text.size() % 4 != 0) text += ' ';
  while (bin.size() % 4 != 0) bin.push_back(0);
  std::vector<std::uint8_t> out = {'g', 'l', 'T', 'F'};
  out.reserve(12 + 8 + text.size() + 8 + bin.size());
  auto put32 = [&](std::uint32_t v) {
    for (int k = 0; k < 4; ++k) out.push_back(static_cast<std::uint8_t>(v >> (8 * k)));
  };
  put32(2);
  put32(static_cast<std::uint32_t>(12 + 8 + text.size() + 8 + bin.size()));
  put32(static_cast<std::uint32_t>(text.size()));
  put32(0x4E4F534A);
  out.insert(out.end(), text.begin(), text.end());
  put32(static_cast<std::uint32_t>(bin.size()));
  put32(0x004E4942);
  out.insert(out.end(), bin.begin(), bin.end());
  return out;
}

class GltfFile {
 public:
  GltfFile() { json["asset"] = {{"version", "2.0"}}; }

  // Appends bytes as a bufferView (4-byte aligned); returns its index.
  int add_view(const void* data, std::size_t size, int stride = 0) {
    while (bin.size() % 4 != 0) bin.push_back(0);
    nlohmann::json v = {{"buffer", 0}, {"byteOffset", bin.size()}, {"byteLength", size}};
    if (stride > 0) v["byteStride"] = stride;
    const auto* b = static_cast<const std::uint8_t*>(data);
    bin.insert(bin.end(), b, b + size);
    json["bufferViews"].push_back(v);
    return static_cast<int>(json["bufferViews"].size()) - 1;
  }
  template <typename T>
  int add_view(const std::vector<T>& values, int stride = 0) {
    return add_view(values.data(), values.size() * sizeof(T), stride);
  }
  int add_accessor(int view, std::size_t offset, int component_type, std::size_t count,
                   const std::string& type, bool normalized = false) {
    nlohmann::json a = {{"bufferView", view},
                        {"byteOffset", offset},
                        {"componentType", component_type},
                        {"count", count},
                        {"type", type}};
    if (normalized) a["normalized"] = true;
    json["accessors"].push_back(a);
    return static_cast<int>(json["accessors"].size()) - 1;
  }
  // Writes name.gltf + name.bin into dir.
  fs::path write_gltf(const fs::path& dir, const std::string& name) {
    nlohmann::json j = json;
    j["buffers"] = nlohmann::json::array({{{"byteLength", bin.size()}, {"uri", name + ".bin"}}});
    write_bytes(dir / (name + ".bin"), bin);
    write_text(dir / (name + ".gltf"), j.dump(1));
    return dir / (name + ".gltf");
  }
  fs::path write_glb(const fs::path& path) {
    nlohmann::json j = json;
    while (bin.size() % 4 != 0) bin.push_back(0);
    j["buffers"] = nlohmann::json::array({{{"byteLength", bin.size()}}});
    write_bytes(path, glb_bytes(j, bin));
    return path;
  }

  nlohmann::json json;
  std::vector<std::uint8_t> bin;
};

// The JSON chunk of a GLB file.
inline nlohmann::json glb_json(const fs::path& path) {
  const std::vector<std::uint8_t> b = read_bytes(path);
  std::uint32_t length = 0;
  std::memcpy(&length, b.data() + 12, 4);
  return nlohmann::json::parse(b.begin() + 20, b.begin() + 20 + length);
}

}  // namespace e3d::test
