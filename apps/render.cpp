#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <string>

#include <spdlog/fmt/fmt.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "apps/commands.hpp"
#include "core/atomic_write.hpp"
#include "core/camera_json.hpp"
#include "core/contact_sheet.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/transform.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"
#include "views/presets.hpp"

namespace e3d::cli {

namespace fs = std::filesystem;

namespace {

struct RenderArgs {
  std::string input;
  std::string output;
  std::string views;
  std::string preset = "main";
  int resolution = 512;
  bool supersample = false;
  bool all_layers = false;
  double fill = 0.9;
  ReadOptions read;
  std::string cameras;  // render exactly these cameras (a cameras.json, views.json or run dir)
  bool framing_given = false;  // --views, --preset, --resolution or --fill was given
};

// A file stem for a camera's outputs: its view name when it has a safe one, else view_NN.
std::string camera_stem(const NamedCamera& c, std::size_t i) {
  const bool safe =
      !c.view.empty() && c.view.size() <= 64 &&
      std::all_of(c.view.begin(), c.view.end(), [](char ch) {
        return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '-' || ch == '+';
      });
  return safe ? c.view : fmt::format("view_{:02d}", i);
}

Image face_id_image(const GBuffer& g) {
  // Face index + 1 (0 = background) as float: exact for up to 2^24 faces.
  Image img(g.camera.height, g.camera.width, 1);
  for (int y = 0; y < g.camera.height; ++y) {
    for (int x = 0; x < g.camera.width; ++x) img.at(y, x) = static_cast<float>(g.face_at(y, x) + 1);
  }
  return img;
}

void write_view(const fs::path& dir, const std::string& stem, const GBuffer& g, bool all_layers) {
  write_image(dir / (stem + "_color.png"), g.color);
  write_image(dir / (stem + "_normal.png"), normal_to_color(g));
  write_image(dir / (stem + "_depth.png"), depth_to_gray(g), BitDepth::k16);
  write_image(dir / (stem + "_depth.exr"), g.depth, BitDepth::kFloat);
  write_image(dir / (stem + "_foreground.png"), g.foreground);
  write_image(dir / (stem + "_cosine.png"), g.cosine);
  if (all_layers) {
    write_image(dir / (stem + "_position.exr"), g.position, BitDepth::kFloat);
    write_image(dir / (stem + "_normal.exr"), g.normal, BitDepth::kFloat);
    write_image(dir / (stem + "_barycentric.exr"), g.barycentric, BitDepth::kFloat);
    write_image(dir / (stem + "_faceid.exr"), face_id_image(g), BitDepth::kFloat);
  }
}

void run_render(const RenderArgs& args) {
  refuse_overwriting_input(args.input, args.output);
  if (args.resolution < 16 || args.resolution > 8192) {
    throw InputError("--resolution " + std::to_string(args.resolution) +
                     " is outside [16, 8192] pixels");
  }
  if (!(args.fill > 0.0 && args.fill <= 1.0)) throw InputError("--fill must be in (0, 1]");
  if (!args.cameras.empty() && args.framing_given) {
    throw InputError(
        "--cameras gives the views, their size and framing; leave out --views, "
        "--preset, --resolution and --fill");
  }
  std::vector<NamedCamera> given;
  if (!args.cameras.empty()) given = read_cameras(args.cameras);
  const std::vector<ViewAngles> views = !args.cameras.empty()
                                            ? std::vector<ViewAngles>(given.size())
                                        : args.views.empty() ? view_preset(args.preset)
                                                             : parse_views(args.views);

  ReadReport report;
  Mesh mesh = read_mesh(args.input, &report, args.read);
  const Similarity normalization = normalize_mesh(mesh);
  if (given.empty()) {
    spdlog::info("{}: {} faces, {} materials; rendering {} views at {}x{}", args.input,
                 mesh.faces.size(), mesh.materials.size(), views.size(), args.resolution,
                 args.resolution);
  } else {
    spdlog::info("{}: {} faces, {} materials; rendering the {} cameras of '{}'", args.input,
                 mesh.faces.size(), mesh.materials.size(), given.size(), args.cameras);
  }
  const MeshRenderer renderer(mesh);
  RenderOptions options;
  options.supersample = args.supersample;

  write_directory_atomically(args.output, [&](const fs::path& dir) {
    std::vector<NamedCamera> cameras;
    std::vector<ContactSheetTile> colors, normals, depths;
    for (std::size_t i = 0; i < views.size(); ++i) {
      const Camera camera = given.empty() ? fit_camera(mesh, views[i].yaw_deg, views[i].pitch_deg,
                                                       args.resolution, args.resolution, args.fill)
                                          : given[i].camera;
      const GBuffer g = renderer.render(camera, options);
      const std::string stem =
          given.empty() ? fmt::format("view_{:02d}", i) : camera_stem(given[i], i);
      write_view(dir, stem, g, args.all_layers);
      const std::string label =
          fmt::format("{:02d}  yaw {:g}  pitch {:g}", i, camera.yaw_deg, camera.pitch_deg);
      colors.push_back({g.color, label});
      normals.push_back({normal_to_color(g), "normals"});
      depths.push_back({depth_to_gray(g), "depth"});
      cameras.push_back({stem, camera});
    }
    // One column per view: colour, normals and depth stacked; at most 6 views per row block.
    const std::size_t per_row = std::min<std::size_t>(views.size(), 6);
    std::vector<ContactSheetTile> tiles;
    for (std::size_t start = 0; start < views.size(); start += per_row) {
      const std::size_t end = std::min(views.size(), start + per_row);
      for (auto* layer : {&colors, &normals, &depths}) {
        for (std::size_t i = start; i < start + per_row; ++i) {
          tiles.push_back(i < end ? (*layer)[i] : ContactSheetTile{Image(8, 8, 4, 0.0f), ""});
        }
      }
    }
    write_image(dir / "contact_sheet.png",
                make_contact_sheet(tiles, static_cast<int>(per_row), 256));
    nlohmann::json meta;
    meta["input"] = args.input;
    meta["normalization"] = {{"scale", normalization.scale},
                             {"translation",
                              {normalization.translation.x(), normalization.translation.y(),
                               normalization.translation.z()}}};
    meta["supersample"] = args.supersample;
    const nlohmann::json doc = cameras_to_json(cameras, meta);
    write_atomically(dir / kCamerasFileName, [&](const fs::path& tmp) {
      std::ofstream out(tmp);
      out << doc.dump(2) << "\n";
      if (!out) throw IoError("cannot write '" + (dir / kCamerasFileName).string() + "'");
    });
  });
  spdlog::info("wrote {} views and {}", views.size(),
               (fs::path(args.output) / "contact_sheet.png").string());
}

}  // namespace

Command add_render(CLI::App& app) {
  auto args = std::make_shared<RenderArgs>();
  app.add_option("input", args->input, "Model file")->required();
  app.add_option("-o,--output", args->output, "Output directory (replaced if it exists)")
      ->required();
  CLI::Option* views =
      app.add_option("--views", args->views, "Views as 'yaw,pitch;yaw,pitch;...' in degrees");
  CLI::Option* preset = app.add_option("--preset", args->preset,
                                       std::string("Named view set when --views is not given: ") +
                                           view_preset_names())
                            ->capture_default_str();
  CLI::Option* resolution =
      app.add_option("-r,--resolution", args->resolution, "Square image size in pixels")
          ->capture_default_str();
  app.add_option("--cameras", args->cameras,
                 "Render exactly these cameras: a cameras.json (of render or of a refine run "
                 "directory), a run's views.json, or the run directory itself");
  app.add_flag("--supersample", args->supersample, "2x2 supersampling of the colour image");
  app.add_flag("--all-layers", args->all_layers,
               "Also write position, normal, barycentric and face-id layers as EXR");
  CLI::Option* fill =
      app.add_option("--fill", args->fill,
                     "Fraction of half the image covered by the object's largest projected extent")
          ->capture_default_str();
  add_read_options(app, args->read);
  return [args, views, preset, resolution, fill] {
    args->framing_given =
        views->count() + preset->count() + resolution->count() + fill->count() > 0;
    run_render(*args);
  };
}

}  // namespace e3d::cli
