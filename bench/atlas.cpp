// UV atlas benchmark (texture/atlas.hpp, issue 5): charts, LSCM and packing on spot (5.9k faces),
// spot subdivided to ~94k faces, and a bumpy icosphere (1.31M faces at subdivision 8).
//
//   bench_atlas           the full table (targets: 100k faces < 10 s, 1M faces < 90 s on 2 cores,
//                         packing efficiency ≥ 60 %, no flips)
//   bench_atlas --quick   smaller sizes (spot, spot ×4 = 23k, icosphere 6 = 82k) for development

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "core/primitives.hpp"
#include "io/mesh_io.hpp"
#include "texture/atlas.hpp"

namespace {

using e3d::Mesh;

// Splits every triangle into four at its edge midpoints (midpoints shared between neighbours).
Mesh subdivide(const Mesh& in) {
  Mesh out;
  out.positions = in.positions;
  std::map<std::pair<int, int>, int> midpoint;
  const auto mid = [&](int a, int b) {
    const std::pair<int, int> key{std::min(a, b), std::max(a, b)};
    const auto it = midpoint.find(key);
    if (it != midpoint.end()) return it->second;
    const int id = static_cast<int>(out.positions.size());
    out.positions.push_back(0.5f * (in.positions[a] + in.positions[b]));
    midpoint.emplace(key, id);
    return id;
  };
  for (const Eigen::Vector3i& f : in.faces) {
    const int ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
    out.faces.emplace_back(f[0], ab, ca);
    out.faces.emplace_back(ab, f[1], bc);
    out.faces.emplace_back(ca, bc, f[2]);
    out.faces.emplace_back(ab, bc, ca);
  }
  return out;
}

Mesh bumpy_sphere(int subdivisions) {
  Mesh mesh = e3d::make_icosphere(subdivisions, 0.5f);
  for (Eigen::Vector3f& p : mesh.positions) {
    const Eigen::Vector3f n = p.normalized();
    const float bump =
        0.04f * std::sin(9.0f * n.x()) * std::sin(7.0f * n.y()) * std::sin(8.0f * n.z()) +
        0.01f * std::sin(31.0f * n.x() + 17.0f * n.z());
    p = n * (0.5f + bump);
  }
  return mesh;
}

// Only the positions and faces of spot: the atlas ignores the rest, and the OBJ's separate UV
// indices would not survive subdivide().
Mesh spot_geometry() {
  const Mesh spot = e3d::read_mesh(std::filesystem::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj");
  Mesh m;
  m.positions = spot.positions;
  m.faces = spot.faces;
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::string(argv[1]) == "--quick";
  std::vector<std::pair<std::string, Mesh>> meshes;
  const Mesh spot = spot_geometry();
  meshes.emplace_back("spot", spot);
  // A flat grid (every face looks one way) is the worst case for one chart's solve size.
  if (quick) {
    meshes.emplace_back("spot x4", subdivide(spot));
    meshes.emplace_back("bumpy sphere 6", bumpy_sphere(6));
    meshes.emplace_back("quad grid 128", e3d::make_quad(0.5f, 128));
  } else {
    meshes.emplace_back("spot x16", subdivide(subdivide(spot)));
    meshes.emplace_back("bumpy sphere 8", bumpy_sphere(8));
    meshes.emplace_back("quad grid 708", e3d::make_quad(0.5f, 708));
  }
  if (argc > 2) meshes = {{"quad grid", e3d::make_quad(0.5f, std::stoi(argv[2]))}};
  std::printf("%-16s %9s %7s %8s %8s %8s %8s %6s %8s %6s\n", "mesh", "faces", "charts", "charts_s",
              "param_s", "pack_s", "total_s", "eff%", "L2", "flips");
  for (const auto& [name, mesh] : meshes) {
    const e3d::Atlas atlas = e3d::build_atlas(mesh);
    const e3d::AtlasStats& s = atlas.stats;
    std::printf("%-16s %9zu %7d %8.2f %8.2f %8.2f %8.2f %6.1f %8.4f %6d\n", name.c_str(),
                mesh.faces.size(), s.charts, s.seconds_charts, s.seconds_parameterize,
                s.seconds_pack, s.seconds_charts + s.seconds_parameterize + s.seconds_pack,
                100.0 * s.packing_efficiency, s.l2_stretch, s.flipped_triangles);
    std::fflush(stdout);
  }
  return 0;
}
