#include <cctype>
#include <filesystem>
#include <string>

#include <spdlog/spdlog.h>

#include "apps/commands.hpp"
#include "core/error.hpp"
#include "eval/degrade.hpp"
#include "io/mesh_io.hpp"

namespace e3d::cli {

namespace {

struct DegradeArgs {
  std::string input;
  std::string output;
  DegradeOptions options;
  ReadOptions read;
};

void run_degrade(const DegradeArgs& args) {
  refuse_overwriting_input(args.input, args.output);
  std::string ext = std::filesystem::path(args.output).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext != ".glb" && ext != ".obj") {
    throw InputError("output '" + args.output + "': write .glb or .obj (got '" + ext + "')");
  }
  const Mesh mesh = read_mesh(args.input, nullptr, args.read);
  DegradeReport report;
  const Mesh degraded = degrade(mesh, args.options, &report);
  write_mesh(args.output, degraded);
  spdlog::info(
      "faces {} -> {} ({:.1f}%), {} texture(s) blurred with sigma {} texels; wrote {}",
      report.faces_before, report.faces_after,
      100.0 * static_cast<double>(report.faces_after) / static_cast<double>(report.faces_before),
      report.textures_blurred, args.options.blur_sigma, args.output);
}

}  // namespace

Command add_degrade(CLI::App& app) {
  auto args = std::make_shared<DegradeArgs>();
  app.add_option("input", args->input, "Model file")->required();
  app.add_option("-o,--output", args->output, "Output model (.glb or .obj)")->required();
  app.add_option("--faces", args->options.face_fraction,
                 "Fraction of the faces to keep (paper: 0.2)")
      ->capture_default_str();
  app.add_option("--blur", args->options.blur_sigma,
                 "Gaussian blur sigma in texels for every base-colour texture (paper: 8; 0: none)")
      ->capture_default_str();
  args->read.limits.max_faces = kSimplifyMaxFaces;
  add_read_options(app, args->read, "simplification takes about 3.4 GB per million faces");
  return [args] { run_degrade(*args); };
}

}  // namespace e3d::cli
