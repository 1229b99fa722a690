#pragma once
// `elevate3d report` (issue 18): a static web page of a refine run, an evaluation or a benchmark,
// that opens from file:// with no server and no network.
//
// A page shows
//   - three 3D viewers side by side, degraded | refined | original, sharing one camera (orbit,
//     zoom or pan one and the others follow); three.js, bundled into viewer.js beside the page
//     (report/viewer_assets.hpp). A model that is not available leaves its viewer as a box that
//     says why (and what option supplies it);
//   - per refined view, a strip: render → refined image → predicted normals → refinement mask →
//     reliability filter mask → the fused mesh after the view (its normals rendered from the
//     view's camera); skipped views as one line;
//   - the metrics table: every number of the eval's metrics.json, one row per model, a column per
//     numeric field (nested objects of numbers, such as gap-closed fields, flattened as
//     "group.key"), each cell holding the JSON's value in data-value; the RAPSD plot drawn from
//     the same file (rapsd_frequency, each model's and the HQ's rapsd_power), and the eval's
//     contact sheet.
//
// Sources (detect_report_source):
//   refine run directory  run.json; views.json and the view folders give the strips, refined.glb
//                         the refined model, run.json's input the degraded one. The original and
//                         the metrics come from options (original, eval_dir).
//   eval folder           metrics.json of `elevate3d eval`; its inputs.json names the models
//                         (HQ → original, LQ → degraded, refined); the strips come from the
//                         refined model's run directory when there is one (refined.glb inside a
//                         run directory, or the refine's default run directory NAME_run beside
//                         NAME.glb) or options.run_dir.
//   benchmark folder      benchmark.json: an index page with the summary table (mean ± std per
//                         model) and one row per asset and model, linking to a page per asset and
//                         variant (assets/ASSET/VARIANT/index.html: its LQ | refined | HQ, the
//                         run's strips, the asset's rows and the variant's eval RAPSD plot).
//
// Files written into `out` (a new folder, or one an earlier report wrote):
//   index.html, viewer.js (three.js and the viewer code), THREE_LICENSE.txt, report.json (what
//   was shown and what was missing), models/*.js (each model as GLB bytes in base64: pages from
//   file:// cannot fetch() files), views/<view folder>/*.png, eval/*.png; for a benchmark the
//   same per asset and variant under assets/.

#include <filesystem>
#include <string>
#include <vector>

namespace e3d {

enum class ReportSource { kRefineRun, kEval, kBenchmark };

[[nodiscard]] const char* to_string(ReportSource source);

// The kind of folder `dir` is: benchmark.json → benchmark, run.json → refine run, metrics.json
// with a "models" array → eval. Throws InputError when `dir` does not exist, is not a folder, or
// is none of the three (naming the file each kind has), and for a damaged metrics.json.
[[nodiscard]] ReportSource detect_report_source(const std::filesystem::path& dir);

struct ReportOptions {
  // Model files for the viewers; each, when given, replaces what the folder names.
  std::filesystem::path original;
  std::filesystem::path degraded;
  std::filesystem::path refined;
  std::filesystem::path run_dir;   // the refine run whose views the strips show
  std::filesystem::path eval_dir;  // the eval folder whose metrics a run directory's page shows
  // Base-colour textures of the viewers' copies are downscaled (area filter) to at most this many
  // pixels a side, to keep the pages light; 16..16384.
  int viewer_texture_size = 2048;
  std::string title;  // page title (default: the folder's name)
};

struct ReportSummary {
  ReportSource source = ReportSource::kRefineRun;
  int pages = 0;                     // index.html files written
  int models = 0;                    // model scripts written
  int views = 0;                     // view strips (refined views) over all pages
  bool complete = true;              // nothing was missing
  std::vector<std::string> missing;  // one line per thing not shown, with why
};

// Writes the report of `dir` into `out`. Everything is written into a temporary folder beside
// `out` and renamed into place at the end (core/atomic_write.hpp), so `out` is either the
// complete new report, or, after an error, as it was.
//
// What is missing (a model file that is not there, a refine that has not finished: no
// refined.glb, an eval folder without models) is marked on the page and listed in
// ReportSummary::missing. Throws InputError for a `dir` detect_report_source refuses, a refine
// run without any finished view, an `out` that is `dir` or contains it, an existing `out` that is
// not an earlier report (it would be replaced), a model file that cannot be loaded, damaged JSON,
// and options out of range; IoError when `out` cannot be written.
ReportSummary write_report(const std::filesystem::path& dir, const std::filesystem::path& out,
                           const ReportOptions& options = {});

}  // namespace e3d
