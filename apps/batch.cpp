// `elevate3d batch MANIFEST -o OUT [--shard i/N]` and `elevate3d batch --merge OUT`: one shard of
// a collection, each object in a child process, and the merged table (pipeline/batch.hpp). The
// options shared with `benchmark` are registered and run here too (apps/batch_args.hpp).
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>

#include "apps/batch_args.hpp"
#include "apps/commands.hpp"
#include "apps/progress.hpp"
#include "core/error.hpp"
#include "pipeline/child_process.hpp"
#include "pipeline/config.hpp"
#include "report/report.hpp"

namespace e3d::cli {
namespace {

namespace fs = std::filesystem;

BatchOptions batch_options(const BatchArgs& args, bool benchmark) {
  BatchOptions options;
  RefineConfig& config = options.config;
  if (!args.config.empty()) load_config(config, args.config);
  for (const std::string& s : args.sets) apply_override(config, s);
  if (args.seed) {
    config.run.seed = *args.seed;
    options.eval.seed = *args.seed;
  }
  if (args.resolution) set_config_value(config, "run.resolution", std::to_string(*args.resolution));
  if (args.max_views) set_config_value(config, "run.max_views", std::to_string(*args.max_views));
  options.evaluate = benchmark || args.evaluate;
  if (args.eval_views) options.eval.views = *args.eval_views;
  if (args.eval_resolution) options.eval.resolution = *args.eval_resolution;
  if (args.samples) options.eval.surface_samples = *args.samples;
  options.write_eval_reports = !args.no_eval_reports;
  options.refine_missing = !args.no_refine;
  options.timeout_per_object_s = args.timeout_per_object;
  if (!args.variants.empty()) options.variants = parse_variants(args.variants);
  return options;
}

std::optional<std::string> environment(const std::string& name) {
  const char* v = std::getenv(name.c_str());
  return v == nullptr ? std::nullopt : std::optional<std::string>(v);
}

void log_failures(const std::vector<BenchmarkFailure>& failures) {
  for (const BenchmarkFailure& f : failures) {
    spdlog::error("failed: {}{} ({}{}): {}", f.asset, f.model.empty() ? "" : " / " + f.model,
                  f.stage, f.view.empty() ? "" : ", " + f.view, f.message);
  }
}

void run_merge(const BatchArgs& args) {
  const BenchmarkResult result = merge_batch(args.merge);
  write_result_tables(result, args.merge, "batch");
  std::fputs(benchmark_markdown(result).c_str(), stdout);
  std::fflush(stdout);
  int unfinished = 0;
  for (const std::string& n : result.not_run) unfinished += n.find(": not ") != std::string::npos;
  spdlog::info(
      "batch --merge: {} object(s), {} row(s); tables in {}/batch.md, batch.json and "
      "batch.csv",
      result.assets.size(), result.rows.size(), args.merge);
  if (!args.report.empty()) {
    const ReportSummary s = write_report(args.merge, args.report, {});
    spdlog::info("report: {} page(s); open file://{}", s.pages,
                 fs::absolute(fs::path(args.report) / "index.html").lexically_normal().string());
  }
  log_failures(result.failures);
  if (!result.failures.empty() || unfinished > 0) {
    throw InputError("batch --merge: " + std::to_string(result.failures.size()) +
                     " failure(s) and " + std::to_string(unfinished) +
                     " object(s) not finished (listed in the tables); the tables hold everything "
                     "that finished");
  }
}

}  // namespace

void run_batch_command(const BatchArgs& args, bool benchmark) {
  const char* command = benchmark ? "benchmark" : "batch";
  if (!benchmark && !args.merge.empty()) {
    if (!args.manifest.empty() || !args.output.empty()) {
      throw InputError("batch: --merge OUT takes no manifest and no -o (it merges OUT itself)");
    }
    run_merge(args);
    return;
  }
  if (args.manifest.empty() || args.output.empty()) {
    throw InputError(std::string(command) +
                     ": give the manifest and -o OUT (or, for batch, --merge OUT)");
  }
  BatchOptions options = batch_options(args, benchmark);
  if (benchmark && !fs::is_directory(args.manifest)) {
    (void)find_benchmark_assets(args.manifest);  // its message names the problem
  }
  const BatchManifest manifest = read_batch_manifest(args.manifest, args.output);

  // On a terminal: a bar (object k of N, variant, stage, ETA) under the step lines; elsewhere
  // the step lines alone, one per step, as the log has them.
  ProgressBar bar(stderr_is_terminal() && args.object.empty());
  BenchmarkCallbacks cb;
  cb.log = [&](const std::string& line) {
    if (bar.tty()) {
      bar.line(line);
    } else {
      spdlog::info("{}", line);
    }
  };
  cb.progress = [&](const BenchmarkProgress& p) {
    std::string text = fmt::format("{} {}/{} {}", benchmark ? "asset" : "object", p.asset + 1,
                                   p.assets, p.asset_name);
    if (p.stage.rfind("refine", 0) == 0) {
      text += fmt::format(" · variant {}/{} {}", p.variant + 1, p.variants, p.variant_name);
    }
    bar.update(p.fraction, text + " · " + p.stage);
  };

  if (!args.object.empty()) {
    // A child process of a shard (or a user redoing one object): this object, here.
    const bool ok = run_batch_object(manifest, args.object, args.output, options, cb);
    if (!ok) {
      throw InputError(std::string(command) + ": object '" + args.object +
                       "' did not finish; its record: " + args.output + "/assets/" + args.object +
                       "/record.json");
    }
    return;
  }
  if (!args.in_process) {
    options.child_command = {current_executable().string()};
    options.child_command.insert(options.child_command.end(), args.argv.begin() + 1,
                                 args.argv.end());
  }
  const BatchShard shard = resolve_shard(args.shard, environment);
  spdlog::info("{}: shard {} of {} ({})", command, shard.index, shard.count, shard.source);
  BatchShardResult result;
  try {
    result = run_batch_shard(manifest, args.output, options, shard, cb);
  } catch (...) {
    bar.done();
    throw;
  }
  bar.done();
  if (benchmark) {
    BenchmarkResult tables = merge_batch(args.output);
    tables.work = result.work;
    tables.seconds_total = result.seconds;
    write_benchmark_tables(tables, args.output);
    std::fputs(benchmark_markdown(tables).c_str(), stdout);
    std::fflush(stdout);
  }
  log_failures(result.failures);
  spdlog::info(
      "{}: shard {} of {}: {} object(s), {} done, {} already done, {} failed, {} "
      "incomplete in {:.0f} s{}",
      command, shard.index, shard.count, result.objects.size(), result.done, result.skipped,
      result.failed, result.incomplete, result.seconds,
      benchmark ? "; tables in " + args.output + "/benchmark.md and benchmark.json"
                : "; merge with `elevate3d batch --merge " + args.output + "`");
  if (!result.failures.empty()) {
    throw InputError(std::string(command) + ": " + std::to_string(result.failures.size()) +
                     " failure(s), listed above and in each object's record.json" +
                     (benchmark ? " and '" + args.output + "/benchmark.md'" : "") +
                     "; everything else finished, and a rerun redoes only what is missing");
  }
}

void add_batch_options(CLI::App& app, BatchArgs& args, bool benchmark) {
  if (benchmark) {
    app.add_option("assets", args.manifest,
                   "Folder of high-quality models (.obj .gltf .glb .ply, also one subfolder deep)");
  } else {
    app.add_option(
        "manifest", args.manifest,
        "A folder of models, a .csv with a header (path, id, prompt, settings, config "
        "keys), or a text file: one 'PATH [id=ID] [prompt=TEXT] [key=value ...]' a line");
  }
  app.add_option("-o,--output", args.output,
                 "Output folder, shared by every shard (rerunning skips the finished objects)");
  app.add_option("--shard", args.shard,
                 "INDEX/COUNT: do the objects whose id hashes to INDEX (default: "
                 "SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT, or JOB_COMPLETION_INDEX with " +
                     std::string(kShardCountEnv) + ", or every object)");
  app.add_option("--timeout-per-object", args.timeout_per_object,
                 "Stop an object's process after this many seconds and record it as failed "
                 "(0: no limit)")
      ->capture_default_str();
  app.add_option("--variants", args.variants,
                 benchmark
                     ? "Comma-separated: full, texture-only, geometry-only, sdedit-S "
                       "(strength S), nc-sdedit, and the loop's instruments identity (against "
                       "the LQ), reference-texture, reference-geometry, reference-full (the "
                       "asset's HQ as the oracle) (default: full,texture-only,geometry-only,"
                       "sdedit-0.4,sdedit-0.8,nc-sdedit)"
                     : "Comma-separated refine variants, as benchmark's (default: full)");
  app.add_option("--config", args.config, "YAML run config (configs/default.yaml lists every key)");
  app.add_option("--set", args.sets, "Override one run config key: --set section.key=value")
      ->take_all();
  app.add_option("--seed", args.seed, "Seed of the refinement (run.seed) and the evaluation");
  app.add_option("--resolution", args.resolution, "Pixels per refined view (run.resolution)");
  app.add_option("--max-views", args.max_views, "Stop each refine after N views (run.max_views)");
  if (!benchmark) {
    app.add_flag("--evaluate", args.evaluate,
                 "Benchmark each object: degrade it, refine the degraded copy, evaluate against "
                 "the object");
  }
  app.add_option("--views", args.eval_views, "Evaluation views (default 16)");
  app.add_option("--eval-resolution", args.eval_resolution,
                 "Evaluation render size in pixels (default 512)");
  app.add_option("--samples", args.samples, "Surface samples per model (default 200000)");
  app.add_flag("--no-eval-reports", args.no_eval_reports,
               "Skip the per-variant eval reports (contact sheet, RAPSD plot)");
  app.add_flag("--no-refine", args.no_refine,
               "Start no refine: tabulate (and evaluate) only the variants refined already");
  app.add_flag("--in-process", args.in_process,
               "Run the objects in this process (no isolation, no time limit)");
  app.add_option("--object", args.object,
                 "Do this one object (by id), in this process: what each object's child "
                 "process runs");
}

Command add_batch(CLI::App& app, const std::vector<std::string>& argv) {
  auto args = std::make_shared<BatchArgs>();
  args->argv = argv;
  add_batch_options(app, *args, false);
  app.add_option("--merge", args->merge,
                 "Tabulate every shard's records in this output folder (batch.md, batch.json, "
                 "batch.csv) instead of running");
  app.add_option("--report", args->report,
                 "With --merge: also write the report page of the table into this folder");
  return [args] { run_batch_command(*args, false); };
}

}  // namespace e3d::cli
