// `elevate3d refine`: the Elevate3D loop on one model (pipeline/refine.hpp) with the run
// configuration of pipeline/config.hpp.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "apps/commands.hpp"
#include "apps/progress.hpp"
#include "backends/registry.hpp"
#include "core/error.hpp"
#include "io/mesh_io.hpp"
#include "pipeline/config.hpp"
#include "pipeline/refine.hpp"
#include "pipeline/run_directory.hpp"
#include "pipeline/run_state.hpp"
#include "views/presets.hpp"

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
  std::optional<std::string> endpoint;
  std::optional<std::string> reference;
  std::optional<int> resolution;
  std::optional<std::string> device;
  std::optional<std::string> method;
  std::optional<int> max_views;
  std::optional<int> threads;
  std::optional<std::int64_t> export_faces;
  bool texture_only = false;
  bool geometry_only = false;
  bool no_depth_prior = false;
  bool quiet = false;
  bool log_json = false;
  bool print_config = false;
  bool resume = false;
  ReadOptions read;

  // Whether any option sets a config value (a resume without any reuses the stored config).
  [[nodiscard]] bool sets_config() const {
    return !config.empty() || !sets.empty() || seed || prompt || backend || endpoint || reference ||
           resolution || device || method || max_views || threads || export_faces || texture_only ||
           geometry_only || no_depth_prior;
  }
};

// Progress on stderr. On a terminal: two bars redrawn in place with \r (views: the main schedule's
// position and an ETA for its remaining views from the mean seconds per refined view, then
// "greedy", whose count is not known ahead; steps: the sampler's steps inside the view with an ETA
// from their mean) and a summary line per finished view above them. Elsewhere: one line when a
// view starts and one when it finishes.
class Progress {
 public:
  Progress(bool tty, int max_views)
      : status_(tty),
        max_views_(max_views),
        main_total_(static_cast<int>(main_schedule().size())),
        t0_(Clock::now()) {}

  void resumed(const std::vector<RefineViewRecord>& done) {
    for (const RefineViewRecord& r : done) count(r);
    status_.line(fmt::format("resuming after view {} ({} refined)", done.size(), refined_));
  }

  void view_started(int order, const PlannedView& v) {
    order_ = order;
    main_ = v.source == PlannedView::Source::kMainSchedule;
    main_index_ = v.index;
    step_ = steps_ = 0;
    view_t0_ = Clock::now();
    if (!status_.tty()) {
      status_.line(fmt::format(
          "view {} ({}, yaw {:.0f}, pitch {:.0f})", order + 1,
          main_ ? fmt::format("main {}/{}", main_index_ + 1, main_total_) : std::string("greedy"),
          v.angles.yaw_deg, v.angles.pitch_deg));
      return;
    }
    draw();
  }

  void sampler_step(int step, int steps) {
    // SDEdit starts part-way into the schedule: the ETA counts from the first step reported.
    if (step_ == 0) {
      step_t0_ = Clock::now();
      first_step_ = step;
    }
    step_ = step;
    steps_ = steps;
    if (status_.tty()) draw();
  }

  void view_finished(const RefineViewRecord& r) {
    count(r);
    std::string stages;
    for (const auto& [name, s] : r.seconds) stages += " " + name + " " + fmt::format("{:.1f}", s);
    status_.line(fmt::format("view {} {:<11} score {:.3f} |{} s | {:.0f} s elapsed", r.order + 1,
                             to_string(r.type), r.score, stages,
                             seconds_between(t0_, Clock::now())));
  }

  // Before the export: no bars left behind.
  void done() { status_.clear(); }

 private:
  void count(const RefineViewRecord& r) {
    if (r.type == RefineType::kSkip) return;
    ++refined_;
    double total = 0.0;
    for (const auto& [name, s] : r.seconds) total += s;
    refined_seconds_ += total;
  }

  // Main views still to run after the current one, within --max-views.
  [[nodiscard]] int main_views_left() const {
    int left = main_ ? main_total_ - (main_index_ + 1) : 0;
    if (max_views_ > 0) left = std::min(left, std::max(0, max_views_ - refined_ - 1));
    return left;
  }

  void draw() {
    const auto now = Clock::now();
    std::string views;
    if (main_) {
      // With --max-views below the schedule, the bar counts towards that limit.
      const bool capped = max_views_ > 0 && max_views_ < main_total_;
      const double fraction =
          capped ? double(refined_) / max_views_ : double(main_index_) / main_total_;
      views = fmt::format("views {} view {} (main {}/{}{})", progress_bar(fraction), order_ + 1,
                          main_index_ + 1, main_total_,
                          capped ? fmt::format(", max {}", max_views_) : std::string());
      if (refined_ > 0) {
        const double mean = refined_seconds_ / refined_;
        const double eta =
            std::max(0.0, mean - seconds_between(view_t0_, now)) + mean * main_views_left();
        views += "  ETA " + format_duration(eta);
      }
    } else {
      views = fmt::format("views {} view {} (greedy)", progress_bar(1.0), order_ + 1);
    }
    std::string steps = "steps " + progress_bar(steps_ > 0 ? double(step_) / steps_ : 0.0);
    if (steps_ > 0) {
      steps += fmt::format(" sampler {}/{}", step_, steps_);
      if (step_ < steps_ && step_ > first_step_) {
        const double per = seconds_between(step_t0_, now) / (step_ - first_step_);
        steps += "  ETA " + format_duration(per * (steps_ - step_));
      } else if (step_ == steps_) {
        steps += "  geometry and projection";
      }
    } else {
      steps += " planning and rendering";
    }
    status_.show({views, steps});
  }

  StatusLines status_;
  int max_views_;
  int main_total_;
  Clock::time_point t0_, view_t0_, step_t0_;
  int order_ = 0;
  bool main_ = true;
  int main_index_ = 0;
  int step_ = 0, steps_ = 0, first_step_ = 0;
  int refined_ = 0;
  double refined_seconds_ = 0.0;
};

// The folder `path` will be written in must exist and take a file: checked before the long run.
void check_output_folder(const std::string& output) {
  const fs::path dir =
      fs::path(output).parent_path().empty() ? fs::path(".") : fs::path(output).parent_path();
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    throw IoError("cannot write '" + output + "': its folder '" + dir.string() +
                  "' does not exist (or is not a folder)");
  }
  check_writable_directory(dir, "the output's folder");
}

RefineConfig resolve_config(const RefineArgs& args, const RunDirectory& run) {
  RefineConfig config;
  const fs::path stored = run.config_yaml();
  if (args.resume && !args.sets_config() && fs::is_regular_file(stored)) {
    // A resume without config options continues with the run's own config.
    load_config(config, stored);
    return config;
  }
  if (!args.config.empty()) load_config(config, args.config);
  for (const std::string& s : args.sets) apply_override(config, s);
  if (args.seed) config.run.seed = *args.seed;
  if (args.prompt) config.run.prompt = *args.prompt;
  if (args.backend) set_config_value(config, "run.backend", *args.backend);
  if (args.endpoint) set_config_value(config, "run.endpoint", *args.endpoint);
  if (args.reference) set_config_value(config, "run.reference", *args.reference);
  if (args.resolution) set_config_value(config, "run.resolution", std::to_string(*args.resolution));
  if (args.device) config.run.device = *args.device;
  if (args.method) set_config_value(config, "run.method", *args.method);
  if (args.max_views) set_config_value(config, "run.max_views", std::to_string(*args.max_views));
  if (args.threads) set_config_value(config, "run.threads", std::to_string(*args.threads));
  if (args.export_faces) {
    set_config_value(config, "export.faces", std::to_string(*args.export_faces));
  }
  if (args.texture_only) config.run.texture_only = true;
  if (args.geometry_only) config.run.geometry_only = true;
  if (args.no_depth_prior) config.run.depth_prior = false;
  return config;
}

void run_refine(const RefineArgs& args) {
  const RunDirectory run = args.run_dir.empty() && !args.output.empty()
                               ? RunDirectory::beside_output(args.output)
                               : RunDirectory(args.run_dir);
  const std::string run_dir = run.root().string();
  const RefineConfig config = resolve_config(args, run);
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
  check_output_folder(args.output);

  ReadReport report;
  Mesh mesh = read_mesh(args.input, &report, args.read);
  for (const auto& w : report.warnings) spdlog::warn("{}", w);

  const auto t0 = Clock::now();
  const bool tty = stderr_is_terminal();
  Progress progress(tty, config.run.max_views);
  RefineCallbacks cb;
  if (!args.quiet) {
    cb.resumed = [&](const std::vector<RefineViewRecord>& done) { progress.resumed(done); };
    cb.view_started = [&](int order, const PlannedView& v) { progress.view_started(order, v); };
    cb.sampler_step = [&](int step, int steps) { progress.sampler_step(step, steps); };
  }
  cb.view_finished = [&](const RefineViewRecord& r) {
    if (args.log_json) {
      nlohmann::json j{{"view", r.order},
                       {"yaw", r.angles.yaw_deg},
                       {"pitch", r.angles.pitch_deg},
                       {"type", to_string(r.type)},
                       {"score", r.score},
                       {"seconds", r.seconds},
                       {"elapsed", seconds_between(t0, Clock::now())}};
      std::printf("%s\n", j.dump().c_str());
      std::fflush(stdout);
    }
    if (!args.quiet) progress.view_finished(r);
  };
  RefineOptions options;
  options.resume = args.resume;
  options.input_name = args.input;
  RefineResult result;
  try {
    result = refine_mesh(mesh, config, run.root(), cb, options);
  } catch (...) {
    if (!args.quiet) progress.done();
    throw;
  }
  if (!args.quiet) progress.done();
  with_write_reason([&] { write_mesh(args.output, result.mesh); });
  if (!args.quiet) {
    if (result.was_complete) {
      spdlog::info("the run in {} had already finished; exported it again", run_dir);
    }
    spdlog::info("refined {} in {:.0f} s ({} views); wrote {}; run directory {} ({})", args.input,
                 result.seconds_total, result.views.size(), args.output, run_dir,
                 run.summary().filename().string());
  }
}

}  // namespace

Command add_refine(CLI::App& app) {
  auto args = std::make_shared<RefineArgs>();
  app.add_option("input", args->input, "Model to refine (.glb .gltf .obj .ply)");
  app.add_option("-o,--output", args->output, "Refined model (.glb or .obj)");
  app.add_option("--run-dir", args->run_dir,
                 "Run directory (default: OUTPUT's name + _run); new or empty, or with --resume "
                 "the directory of an earlier run");
  app.add_option("--config", args->config, "YAML config (configs/default.yaml lists every key)");
  app.add_option("--set", args->sets, "Override one config key: --set section.key=value")
      ->take_all();
  app.add_option("--seed", args->seed, "Seed of every random draw (run.seed)");
  app.add_option("--prompt", args->prompt, "Object description (run.prompt)");
  app.add_option("--backend", args->backend,
                 "Model backend (run.backend): " + backend_choices() +
                     " (identity and reference measure the loop itself)");
  app.add_option("--endpoint", args->endpoint,
                 "Server of the remote backend, e.g. http://127.0.0.1:8000 (run.endpoint)");
  app.add_option("--reference", args->reference,
                 "The high-quality model the reference backend targets (run.reference)");
  app.add_option("--resolution", args->resolution,
                 "Pixels per view (run.resolution; builtin default 512, the paper 1024)");
  app.add_option("--device", args->device, "Reserved for served backends (run.device)");
  app.add_option("--method", args->method, "hfs | sdedit | nc-sdedit (run.method)");
  app.add_option("--max-views", args->max_views, "Stop after N refined views (run.max_views)");
  app.add_option("--threads", args->threads,
                 "Threads for the whole run (run.threads; 0: all cores); the result is the same "
                 "for any count");
  app.add_option("--export-faces", args->export_faces, "Faces of the exported mesh (export.faces)");
  app.add_flag("--texture-only", args->texture_only,
               "No geometry step; keep the input's UVs, topology and materials");
  app.add_flag("--geometry-only", args->geometry_only, "Refine geometry from the renders only");
  app.add_flag("--no-depth-prior", args->no_depth_prior, "BiNI without the depth prior");
  app.add_flag("--resume", args->resume,
               "Continue the run in the run directory after its last complete view (same result "
               "as an uninterrupted run); without config options it reuses the run's config.yaml");
  app.add_flag("--quiet", args->quiet, "No progress output");
  app.add_flag("--log-json", args->log_json, "One JSON line per view on stdout");
  app.add_flag("--print-config", args->print_config,
               "Print the resolved configuration as YAML and exit");
  app.footer(config_keys_help());
  args->read.limits.max_faces = kRefineMaxFaces;
  add_read_options(app, args->read,
                   "a 5M-face input took 2.7 GB and 5 min per view at 128 px, mostly in fusion");
  return [args] { run_refine(*args); };
}

}  // namespace e3d::cli
