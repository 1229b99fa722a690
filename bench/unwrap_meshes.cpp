// Test meshes for the `elevate3d unwrap` benchmark (issue 18; bench/RESULTS.md, "unwrap"): bumpy
// textured tori with exactly 1,000,000 and 5,000,000 faces, written as OBJ + MTL + PNG so that
// both our unwrap and other atlas tools can read them.
//
//   bench_unwrap_meshes OUT_DIR [--quick]   (--quick: 100,000 faces only, for development)
//
// Surface: a torus (major radius 1, minor 0.4) displaced along its normal by two sine bumps and a
// finer ripple, so that charts cannot be planar; rows × columns quads, two triangles each, closed
// both ways, with one UV seam per direction (the grid's UVs, vertex ids shared across the seam).
// Texture: 2048² RGB, a hue sweep with a 32 × 16 checker and thin rings, so that a bake that
// shifts or blurs it loses PSNR.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "core/image.hpp"
#include "core/mesh.hpp"
#include "io/mesh_io.hpp"

namespace {

using e3d::Image;
using e3d::Mesh;

constexpr float kPi = 3.14159265358979f;

Eigen::Vector3f torus_point(float u, float v) {
  const float a = 2.0f * kPi * u, b = 2.0f * kPi * v;
  const Eigen::Vector3f n(std::cos(a) * std::cos(b), std::sin(b), std::sin(a) * std::cos(b));
  const Eigen::Vector3f c(std::cos(a), 0.0f, std::sin(a));
  const float bump =
      0.05f * std::sin(7.0f * a) * std::sin(3.0f * b) + 0.01f * std::sin(40.0f * a + 9.0f * b);
  return c + (0.4f + bump) * n;
}

std::shared_ptr<const Image> make_texture(int size) {
  auto image = std::make_shared<Image>(size, size, 3);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const float u = (x + 0.5f) / size, v = (y + 0.5f) / size;
      const bool check = (static_cast<int>(u * 32) + static_cast<int>(v * 16)) % 2 == 0;
      const float ring =
          0.5f + 0.5f * std::cos(2.0f * kPi * 24.0f * std::hypot(u - 0.5f, v - 0.5f));
      const float h = 2.0f * kPi * u;
      const float base = check ? 0.85f : 0.45f;
      for (int c = 0; c < 3; ++c) {
        const float hue = 0.5f + 0.5f * std::cos(h + 2.0944f * static_cast<float>(c));
        image->at(y, x, c) = base * (0.55f + 0.45f * hue) * (0.8f + 0.2f * ring);
      }
    }
  }
  return image;
}

Mesh make_torus(int rows, int columns, std::shared_ptr<const Image> texture) {
  Mesh m;
  m.positions.reserve(static_cast<std::size_t>(rows) * columns);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < columns; ++j) {
      m.positions.push_back(
          torus_point(static_cast<float>(j) / columns, static_cast<float>(i) / rows));
    }
  }
  // UVs on a (rows + 1) × (columns + 1) grid: the last row and column repeat the first positions.
  for (int i = 0; i <= rows; ++i) {
    for (int j = 0; j <= columns; ++j) {
      m.uvs.emplace_back(static_cast<float>(j) / columns, static_cast<float>(i) / rows);
    }
  }
  const auto p = [&](int i, int j) { return (i % rows) * columns + (j % columns); };
  const auto t = [&](int i, int j) { return i * (columns + 1) + j; };
  m.faces.reserve(2u * rows * columns);
  m.uv_faces.reserve(2u * rows * columns);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < columns; ++j) {
      m.faces.emplace_back(p(i, j), p(i + 1, j), p(i + 1, j + 1));
      m.uv_faces.emplace_back(t(i, j), t(i + 1, j), t(i + 1, j + 1));
      m.faces.emplace_back(p(i, j), p(i + 1, j + 1), p(i, j + 1));
      m.uv_faces.emplace_back(t(i, j), t(i + 1, j + 1), t(i, j + 1));
    }
  }
  e3d::Material material;
  material.name = "torus";
  material.base_color_texture = std::move(texture);
  material.texture_name = "torus_texture.png";
  m.materials.push_back(material);
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: bench_unwrap_meshes OUT_DIR [--quick]\n");
    return 1;
  }
  const std::filesystem::path out = argv[1];
  const bool quick = argc > 2 && std::string(argv[2]) == "--quick";
  std::filesystem::create_directories(out);
  const auto texture = make_texture(2048);
  struct Size {
    const char* name;
    int rows, columns;
  };
  std::vector<Size> sizes{{"torus_100k", 200, 250}};
  if (!quick) sizes = {{"torus_1m", 500, 1000}, {"torus_5m", 1000, 2500}};
  for (const Size& s : sizes) {
    const Mesh m = make_torus(s.rows, s.columns, texture);
    const std::filesystem::path file = out / (std::string(s.name) + ".obj");
    e3d::write_mesh(file, m);
    std::printf("%s: %zu faces, %zu vertices\n", file.c_str(), m.faces.size(), m.positions.size());
  }
  return 0;
}
