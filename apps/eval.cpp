// `elevate3d eval`: the evaluation protocol of issue 7 (src/eval/evaluate.hpp) on model files.
#include <cstdio>
#include <filesystem>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "apps/commands.hpp"
#include "core/error.hpp"
#include "eval/evaluate.hpp"
#include "io/mesh_io.hpp"
#include "pipeline/run_state.hpp"

namespace e3d::cli {

namespace {

struct EvalArgs {
  std::string hq;
  std::string lq;
  std::string refined;
  std::string output;
  double lq_seconds = std::numeric_limits<double>::quiet_NaN();
  double refined_seconds = std::numeric_limits<double>::quiet_NaN();
  EvalOptions options;
  ReadOptions read;
};

// Reads a model named by a command-line option, with the option in the message.
Mesh read_model(const std::string& option, const std::string& path, const ReadOptions& read) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    throw InputError("eval: " + option + " '" + path + "' does not exist");
  }
  if (std::filesystem::is_directory(path, ec)) {
    throw InputError("eval: " + option + " '" + path + "' is a folder, not a model file");
  }
  try {
    return read_mesh(path, nullptr, read);
  } catch (const InputError& e) {
    throw InputError("eval: cannot load " + option + " '" + path + "': " + e.what());
  } catch (const IoError& e) {
    throw IoError("eval: cannot read " + option + " '" + path + "': " + e.what());
  }
}

void run_eval(const EvalArgs& args) {
  if (args.lq.empty() && args.refined.empty()) {
    throw InputError("eval: give at least one model to compare with the HQ: --lq and/or --refined");
  }
  std::error_code ec;
  if (std::filesystem::exists(args.output, ec) && !std::filesystem::is_directory(args.output, ec)) {
    throw InputError("eval: -o '" + args.output + "' is a file; the report is a folder");
  }
  for (const std::string* input : {&args.hq, &args.lq, &args.refined}) {
    if (!input->empty()) refuse_overwriting_input(*input, args.output);
  }
  const Mesh hq = read_model("--hq", args.hq, args.read);
  std::vector<EvalModel> models;
  if (!args.lq.empty())
    models.push_back({"LQ", read_model("--lq", args.lq, args.read), args.lq_seconds});
  if (!args.refined.empty()) {
    models.push_back(
        {"refined", read_model("--refined", args.refined, args.read), args.refined_seconds});
  }
  spdlog::info("evaluating {} model(s) against {} from {} views at {}px, {} surface samples",
               models.size(), args.hq, args.options.views, args.options.resolution,
               args.options.surface_samples);
  const EvalReport report = evaluate_models(hq, models, args.options);
  write_eval_report(report, hq, models, args.output);
  // The models' files, for `elevate3d report` (its viewers show them).
  nlohmann::json inputs{{"hq", std::filesystem::absolute(args.hq).string()}};
  if (!args.lq.empty()) inputs["lq"] = std::filesystem::absolute(args.lq).string();
  if (!args.refined.empty()) inputs["refined"] = std::filesystem::absolute(args.refined).string();
  const std::string text = inputs.dump(2) + "\n";
  write_file_atomically(std::filesystem::path(args.output) / "inputs.json",
                        std::span<const char>(text.data(), text.size()));
  std::fputs(format_table(report).c_str(), stdout);
  std::fflush(stdout);
  spdlog::info(
      "wrote metrics.json, metrics.md, inputs.json, contact_sheet.png and rapsd.png to {} ({:.1f} "
      "s)",
      args.output, report.seconds);
}

}  // namespace

Command add_eval(CLI::App& app) {
  auto args = std::make_shared<EvalArgs>();
  app.add_option("--hq", args->hq, "High-quality reference model (.glb .gltf .obj .ply)")
      ->required();
  app.add_option("--lq", args->lq, "Low-quality model (e.g. from `elevate3d degrade`)");
  app.add_option("--refined", args->refined, "Refined model (e.g. from `elevate3d refine`)");
  app.add_option("-o,--output", args->output, "Report folder (created; files replaced)")
      ->required();
  app.add_option("--views", args->options.views, "Evaluation views, evenly on the sphere")
      ->capture_default_str();
  app.add_option("--resolution", args->options.resolution, "Render size in pixels (square)")
      ->capture_default_str();
  app.add_option("--samples", args->options.surface_samples, "Surface samples per model")
      ->capture_default_str();
  app.add_option("--seed", args->options.seed, "Seed of the surface sampling")
      ->capture_default_str();
  app.add_option("--fscore-fraction", args->options.fscore_fraction,
                 "F-score threshold as a fraction of the HQ bounding-box diagonal")
      ->capture_default_str();
  app.add_option("--lq-seconds", args->lq_seconds, "Time it took to make the LQ model (table)");
  app.add_option("--refined-seconds", args->refined_seconds,
                 "Time the refinement took (table's time column)");
  add_read_options(app, args->read);
  return [args] { run_eval(*args); };
}

}  // namespace e3d::cli
