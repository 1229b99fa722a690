#include <cstdio>
#include <iostream>
#include <string>

#include <spdlog/fmt/fmt.h>
#include <nlohmann/json.hpp>

#include "apps/commands.hpp"
#include "core/mesh_stats.hpp"
#include "io/mesh_io.hpp"

namespace e3d::cli {

namespace {

struct InfoArgs {
  std::string input;
  bool json = false;
  ReadOptions read;
};

nlohmann::json to_json(const Mesh& mesh, const MeshStats& s, const ReadReport& report) {
  nlohmann::json j;
  j["vertices"] = s.vertices;
  j["faces"] = s.faces;
  j["uvs"] = s.uvs;
  j["normals"] = s.normals;
  j["vertex_colors"] = s.vertex_colors;
  j["bounds"] = {{"min", {s.bounds.min.x(), s.bounds.min.y(), s.bounds.min.z()}},
                 {"max", {s.bounds.max.x(), s.bounds.max.y(), s.bounds.max.z()}},
                 {"diagonal", s.bounds.diagonal()}};
  j["surface_area"] = s.surface_area;
  if (s.uvs > 0) {
    j["uv_range"] = {{"min", {s.uv_min.x(), s.uv_min.y()}}, {"max", {s.uv_max.x(), s.uv_max.y()}}};
  }
  j["boundary_edges"] = s.boundary_edges;
  j["non_manifold_edges"] = s.non_manifold_edges;
  j["connected_components"] = s.connected_components;
  nlohmann::json mats = nlohmann::json::array();
  for (std::size_t m = 0; m < mesh.materials.size(); ++m) {
    const Material& mat = mesh.materials[m];
    nlohmann::json jm;
    jm["name"] = mat.name;
    jm["faces"] = s.faces_per_material[m];
    jm["base_color_factor"] = {mat.base_color_factor[0], mat.base_color_factor[1],
                               mat.base_color_factor[2], mat.base_color_factor[3]};
    jm["wrap"] = {to_string(mat.wrap_u), to_string(mat.wrap_v)};
    if (mat.base_color_texture) {
      jm["texture"] = {{"name", mat.texture_name},
                       {"width", mat.base_color_texture->width()},
                       {"height", mat.base_color_texture->height()},
                       {"channels", mat.base_color_texture->channels()}};
    }
    mats.push_back(jm);
  }
  j["materials"] = mats;
  nlohmann::json problems = report.warnings;
  for (const auto& p : s.problems) problems.push_back(p);
  j["problems"] = problems;
  return j;
}

void print_text(const std::string& input, const Mesh& mesh, const MeshStats& s,
                const ReadReport& report) {
  std::cout << fmt::format("{}\n", input);
  std::cout << fmt::format("  vertices {}  faces {}  uvs {}  normals {}  vertex colours {}\n",
                           s.vertices, s.faces, s.uvs, s.normals, s.vertex_colors ? "yes" : "no");
  std::cout << fmt::format(
      "  bounds   min ({:.4g}, {:.4g}, {:.4g})  max ({:.4g}, {:.4g}, {:.4g})"
      "  diagonal {:.4g}\n",
      s.bounds.min.x(), s.bounds.min.y(), s.bounds.min.z(), s.bounds.max.x(), s.bounds.max.y(),
      s.bounds.max.z(), s.bounds.diagonal());
  std::cout << fmt::format(
      "  surface area {:.4g}  components {}  boundary edges {}"
      "  non-manifold edges {}\n",
      s.surface_area, s.connected_components, s.boundary_edges, s.non_manifold_edges);
  if (s.uvs > 0) {
    std::cout << fmt::format("  UV range u [{:.4g}, {:.4g}]  v [{:.4g}, {:.4g}]\n", s.uv_min.x(),
                             s.uv_max.x(), s.uv_min.y(), s.uv_max.y());
  }
  std::cout << fmt::format("  materials {}\n", mesh.materials.size());
  for (std::size_t m = 0; m < mesh.materials.size(); ++m) {
    const Material& mat = mesh.materials[m];
    std::string tex = "no texture";
    if (mat.base_color_texture) {
      tex = fmt::format("texture '{}' {}x{}x{}", mat.texture_name, mat.base_color_texture->width(),
                        mat.base_color_texture->height(), mat.base_color_texture->channels());
    }
    std::cout << fmt::format(
        "    [{}] '{}'  faces {}  factor ({:.3g}, {:.3g}, {:.3g}, {:.3g})  wrap {}/{}  {}\n", m,
        mat.name, s.faces_per_material[m], mat.base_color_factor[0], mat.base_color_factor[1],
        mat.base_color_factor[2], mat.base_color_factor[3], to_string(mat.wrap_u),
        to_string(mat.wrap_v), tex);
  }
  const std::size_t n_problems = report.warnings.size() + s.problems.size();
  std::cout << fmt::format("  problems {}\n",
                           n_problems == 0 ? std::string("none") : std::to_string(n_problems));
  for (const auto& w : report.warnings) std::cout << "    - " << w << "\n";
  for (const auto& p : s.problems) std::cout << "    - " << p << "\n";
}

}  // namespace

Command add_info(CLI::App& app) {
  auto args = std::make_shared<InfoArgs>();
  app.add_option("input", args->input,
                 std::string("Model file (") + supported_mesh_extensions() + ")")
      ->required();
  app.add_flag("--json", args->json, "Print the summary as JSON on stdout");
  add_read_options(app, args->read);
  return [args] {
    ReadReport report;
    const Mesh mesh = read_mesh(args->input, &report, args->read);
    const MeshStats stats = compute_stats(mesh);
    if (args->json) {
      std::cout << to_json(mesh, stats, report).dump(2) << "\n";
    } else {
      print_text(args->input, mesh, stats, report);
    }
  };
}

}  // namespace e3d::cli
