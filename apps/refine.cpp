// `elevate3d refine`: the Elevate3D loop on one model (pipeline/refine.hpp) with the run
// configuration of pipeline/config.hpp.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "apps/commands.hpp"
#include "core/error.hpp"
#include "io/mesh_io.hpp"
#include "pipeline/config.hpp"
#include "pipeline/refine.hpp"

namespace e3d::cli {
namespace {

namespace fs = std::filesystem;

struct RefineArgs {
  std::string input;
  std::string output;
  std::string run_dir;
  std::string config;
  std::vector<std::string> sets;
  std::optional<std::uint64_t> seed;
  std::optional<std::string> prompt;
  std::optional<std::string> backend;
  std::optional<int> resolution;
  std::optional<std::string> device;
  std::optional<std::string> method;
  std::optional<int> max_views;
  std::optional<std::int64_t> export_faces;
  bool texture_only = false;
  bool geometry_only = false;
  bool no_depth_prior = false;
  bool quiet = false;
  bool log_json = false;
  bool print_config = false;
};

std::string default_run_dir(const std::string& output) {
  fs::path p(output);
  return (p.parent_path() / (p.stem().string() + "_run")).string();
}

void run_refine(const RefineArgs& args) {
  RefineConfig config;
  if (!args.config.empty()) load_config(config, args.config);
  for (const std::string& s : args.sets) apply_override(config, s);
  if (args.seed) config.run.seed = *args.seed;
  if (args.prompt) config.run.prompt = *args.prompt;
  if (args.backend) set_config_value(config, "run.backend", *args.backend);
  if (args.resolution) set_config_value(config, "run.resolution", std::to_string(*args.resolution));
  if (args.device) config.run.device = *args.device;
  if (args.method) set_config_value(config, "run.method", *args.method);
  if (args.max_views) set_config_value(config, "run.max_views", std::to_string(*args.max_views));
  if (args.export_faces) {
    set_config_value(config, "export.faces", std::to_string(*args.export_faces));
  }
  if (args.texture_only) config.run.texture_only = true;
  if (args.geometry_only) config.run.geometry_only = true;
  if (args.no_depth_prior) config.run.depth_prior = false;
  validate_config(config);
  if (args.print_config) {
    std::fputs(config_to_yaml(config).c_str(), stdout);
    return;
  }
  if (args.input.empty() || args.output.empty()) {
    throw InputError("refine needs an input model and -o OUTPUT (.glb or .obj)");
  }
  refuse_overwriting_input(args.input, args.output);
  const std::string ext = fs::path(args.output).extension().string();
  if (ext != ".glb" && ext != ".obj") {
    throw InputError("-o '" + args.output + "': the output must be .glb or .obj");
  }
  const std::string run_dir = args.run_dir.empty() ? default_run_dir(args.output) : args.run_dir;

  ReadReport report;
  Mesh mesh = read_mesh(args.input, &report);
  for (const auto& w : report.warnings) spdlog::warn("{}", w);

  const auto t0 = std::chrono::steady_clock::now();
  const bool tty = isatty(STDERR_FILENO) != 0;
  RefineCallbacks cb;
  int views_done = 0;
  cb.view_started = [&](int order, const PlannedView& v) {
    if (args.quiet) return;
    std::fprintf(stderr, "view %d (%s, yaw %.0f, pitch %.0f)%s", order + 1,
                 v.source == PlannedView::Source::kMainSchedule ? "main" : "greedy",
                 v.angles.yaw_deg, v.angles.pitch_deg, tty ? "" : "\n");
    std::fflush(stderr);
  };
  cb.sampler_step = [&](int step, int steps) {
    if (args.quiet || !tty) return;
    std::fprintf(stderr, "\r\033[Kview %d  sampler step %d/%d", views_done + 1, step, steps);
    std::fflush(stderr);
  };
  cb.view_finished = [&](const RefineViewRecord& r) {
    ++views_done;
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (args.log_json) {
      nlohmann::json j{{"view", r.order}, {"yaw", r.angles.yaw_deg}, {"pitch", r.angles.pitch_deg},
                       {"type", to_string(r.type)}, {"score", r.score}, {"seconds", r.seconds},
                       {"elapsed", elapsed}};
      std::printf("%s\n", j.dump().c_str());
      std::fflush(stdout);
    }
    if (args.quiet) return;
    std::string stages;
    for (const auto& [name, s] : r.seconds) stages += " " + name + " " + fmt::format("{:.1f}", s);
    std::fprintf(stderr, "%sview %d %-11s score %.3f |%s s | %.0f s elapsed\n",
                 tty ? "\r\033[K" : "", r.order + 1, to_string(r.type), r.score, stages.c_str(),
                 elapsed);
  };
  const RefineResult result = refine_mesh(mesh, config, run_dir, cb);
  write_mesh(args.output, result.mesh);
  if (!args.quiet) {
    spdlog::info("refined {} in {:.0f} s ({} views); wrote {}; run directory {} (summary.png)",
                 args.input, result.seconds_total, result.views.size(), args.output, run_dir);
  }
}

}  // namespace

Command add_refine(CLI::App& app) {
  auto args = std::make_shared<RefineArgs>();
  app.add_option("input", args->input, "Model to refine (.glb .gltf .obj .ply)");
  app.add_option("-o,--output", args->output, "Refined model (.glb or .obj)");
  app.add_option("--run-dir", args->run_dir,
                 "Run directory (default: OUTPUT's name + _run); must be new or empty");
  app.add_option("--config", args->config, "YAML config (configs/default.yaml lists every key)");
  app.add_option("--set", args->sets, "Override one config key: --set section.key=value")
      ->take_all();
  app.add_option("--seed", args->seed, "Seed of every random draw (run.seed)");
  app.add_option("--prompt", args->prompt, "Object description (run.prompt)");
  app.add_option("--backend", args->backend, "Model backend (run.backend): builtin");
  app.add_option("--resolution", args->resolution,
                 "Pixels per view (run.resolution; builtin default 512, the paper 1024)");
  app.add_option("--device", args->device, "Reserved for served backends (run.device)");
  app.add_option("--method", args->method, "hfs | sdedit | nc-sdedit (run.method)");
  app.add_option("--max-views", args->max_views, "Stop after N refined views (run.max_views)");
  app.add_option("--export-faces", args->export_faces, "Faces of the exported mesh (export.faces)");
  app.add_flag("--texture-only", args->texture_only,
               "No geometry step; keep the input's UVs, topology and materials");
  app.add_flag("--geometry-only", args->geometry_only, "Refine geometry from the renders only");
  app.add_flag("--no-depth-prior", args->no_depth_prior, "BiNI without the depth prior");
  app.add_flag("--quiet", args->quiet, "No progress output");
  app.add_flag("--log-json", args->log_json, "One JSON line per view on stdout");
  app.add_flag("--print-config", args->print_config,
               "Print the resolved configuration as YAML and exit");
  return [args] { run_refine(*args); };
}

}  // namespace e3d::cli
