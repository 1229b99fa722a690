// `elevate3d benchmark ASSETS_DIR -o OUT_DIR`: the paper's evaluation protocol over a folder of
// models (pipeline/benchmark.hpp): degrade, refine with each variant, evaluate, aggregate.
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>

#include "apps/commands.hpp"
#include "apps/progress.hpp"
#include "core/error.hpp"
#include "pipeline/benchmark.hpp"
#include "pipeline/config.hpp"

namespace e3d::cli {
namespace {

struct BenchmarkArgs {
  std::string assets;
  std::string output;
  std::string variants;
  std::string config;
  std::vector<std::string> sets;
  std::optional<std::uint64_t> seed;
  std::optional<int> resolution;
  std::optional<int> max_views;
  std::optional<int> eval_views;
  std::optional<int> eval_resolution;
  std::optional<int> samples;
  bool no_eval_reports = false;
  bool no_refine = false;
  ReadOptions read;
};

void run_benchmark_command(const BenchmarkArgs& args) {
  BenchmarkOptions options;
  RefineConfig& config = options.config;
  if (!args.config.empty()) load_config(config, args.config);
  for (const std::string& s : args.sets) apply_override(config, s);
  if (args.seed) {
    config.run.seed = *args.seed;
    options.eval.seed = *args.seed;
  }
  if (args.resolution) set_config_value(config, "run.resolution", std::to_string(*args.resolution));
  if (args.max_views) set_config_value(config, "run.max_views", std::to_string(*args.max_views));
  if (args.eval_views) options.eval.views = *args.eval_views;
  if (args.eval_resolution) options.eval.resolution = *args.eval_resolution;
  if (args.samples) options.eval.surface_samples = *args.samples;
  options.write_eval_reports = !args.no_eval_reports;
  options.refine_missing = !args.no_refine;
  options.read = args.read;
  if (!args.variants.empty()) options.variants = parse_variants(args.variants);

  // On a terminal: a bar (asset k of N, variant, stage, ETA) under the step lines; elsewhere
  // the step lines alone, one per step, as the log has them.
  ProgressBar bar(stderr_is_terminal());
  BenchmarkCallbacks cb;
  cb.log = [&](const std::string& line) {
    if (bar.tty()) {
      bar.line(line);
    } else {
      spdlog::info("{}", line);
    }
  };
  cb.progress = [&](const BenchmarkProgress& p) {
    std::string text = fmt::format("asset {}/{} {}", p.asset + 1, p.assets, p.asset_name);
    if (p.stage.rfind("refine", 0) == 0) {
      text += fmt::format(" · variant {}/{} {}", p.variant + 1, p.variants, p.variant_name);
    }
    bar.update(p.fraction, text + " · " + p.stage);
  };
  BenchmarkResult result;
  try {
    result = run_benchmark(args.assets, args.output, options, cb);
  } catch (...) {
    bar.done();
    throw;
  }
  bar.done();
  std::fputs(benchmark_markdown(result).c_str(), stdout);
  std::fflush(stdout);
  if (!result.failures.empty()) {
    for (const BenchmarkFailure& f : result.failures) {
      spdlog::error("failed: {}{} ({}): {}", f.asset, f.model.empty() ? "" : " / " + f.model,
                    f.stage, f.message);
    }
    throw InputError("benchmark: " + std::to_string(result.failures.size()) +
                     " failure(s), listed above and in '" + args.output +
                     "/benchmark.md'; the tables hold everything that succeeded, and a rerun "
                     "redoes only what is missing");
  }
  spdlog::info("benchmark: {} asset(s) in {:.0f} s; tables in {}/benchmark.md and benchmark.json",
               result.assets.size(), result.seconds_total, args.output);
}

}  // namespace

Command add_benchmark(CLI::App& app) {
  auto args = std::make_shared<BenchmarkArgs>();
  app.add_option("assets", args->assets,
                 "Folder of high-quality models (.obj .gltf .glb .ply, also one subfolder deep)")
      ->required();
  app.add_option("-o,--output", args->output,
                 "Output folder (created; rerunning with the same folder skips finished work)")
      ->required();
  app.add_option("--variants", args->variants,
                 "Comma-separated: full, texture-only, geometry-only, sdedit-S (strength S), "
                 "nc-sdedit, and the loop's instruments identity (against the LQ), "
                 "reference-texture, reference-geometry, reference-full (the asset's HQ as the "
                 "oracle) (default: full,texture-only,geometry-only,sdedit-0.4,sdedit-0.8,"
                 "nc-sdedit)");
  app.add_option("--config", args->config,
                 "YAML run config (configs/default.yaml lists every key)");
  app.add_option("--set", args->sets, "Override one run config key: --set section.key=value")
      ->take_all();
  app.add_option("--seed", args->seed, "Seed of the refinement (run.seed) and the evaluation");
  app.add_option("--resolution", args->resolution, "Pixels per refined view (run.resolution)");
  app.add_option("--max-views", args->max_views, "Stop each refine after N views (run.max_views)");
  app.add_option("--views", args->eval_views, "Evaluation views (default 16)");
  app.add_option("--eval-resolution", args->eval_resolution,
                 "Evaluation render size in pixels (default 512)");
  app.add_option("--samples", args->samples, "Surface samples per model (default 200000)");
  app.add_flag("--no-eval-reports", args->no_eval_reports,
               "Skip the per-variant eval reports (contact sheet, RAPSD plot)");
  app.add_flag("--no-refine", args->no_refine,
               "Start no refine: tabulate (and evaluate) only the variants refined already");
  args->read.limits.max_faces = kSimplifyMaxFaces;
  add_read_options(app, args->read, "degrading an asset takes about 3.4 GB per million faces");
  return [args] { run_benchmark_command(*args); };
}

}  // namespace e3d::cli
