// `elevate3d report DIR -o REPORT/`: a static page of a refine run directory, an eval folder or a
// benchmark folder (report/report.hpp).
#include <filesystem>
#include <memory>
#include <string>

#include <spdlog/spdlog.h>

#include "apps/commands.hpp"
#include "report/report.hpp"

namespace e3d::cli {
namespace {

struct ReportArgs {
  std::string dir;
  std::string output;
  ReportOptions options;
};

void run_report(const ReportArgs& args) {
  const ReportSummary s = write_report(args.dir, args.output, args.options);
  const std::filesystem::path index =
      std::filesystem::absolute(std::filesystem::path(args.output) / "index.html");
  spdlog::info("report of the {} '{}': {} page(s), {} model(s), {} view strip(s)",
               to_string(s.source), args.dir, s.pages, s.models, s.views);
  for (const std::string& m : s.missing) spdlog::warn("not shown: {}", m);
  spdlog::info("open file://{}", index.lexically_normal().string());
}

}  // namespace

Command add_report(CLI::App& app) {
  auto args = std::make_shared<ReportArgs>();
  ReportOptions& o = args->options;
  app.add_option("dir", args->dir,
                 "A refine run directory (run.json), an eval folder (metrics.json) or a "
                 "benchmark folder (benchmark.json)")
      ->required();
  app.add_option("-o,--output", args->output,
                 "Report folder (new, or an earlier report's, which is replaced); open its "
                 "index.html")
      ->required();
  app.add_option("--original", o.original, "The original model (before degrading) to show");
  app.add_option("--degraded", o.degraded,
                 "The degraded model to show (default: what the folder records)");
  app.add_option("--refined", o.refined,
                 "The refined model to show (default: what the folder records)");
  app.add_option("--run-dir", o.run_dir,
                 "For an eval folder: the refine run directory whose views to show");
  app.add_option("--eval", o.eval_dir,
                 "For a run directory: the eval folder whose metrics to show (its inputs.json "
                 "also names the original)");
  app.add_option("--viewer-texture", o.viewer_texture_size,
                 "Largest texture side of the viewers' copies of the models")
      ->capture_default_str();
  app.add_option("--title", o.title, "Page title");
  return [args] { run_report(*args); };
}

}  // namespace e3d::cli
