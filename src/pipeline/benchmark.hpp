#pragma once
// `elevate3d benchmark` (issue 7): the paper's evaluation protocol (section 5.2, Tables 1 and S3)
// over a folder of high-quality models. Per asset: degrade (eval/degrade.hpp: 20% of the faces,
// texture blur σ = 8), refine the low-quality copy with each variant (pipeline/refine.hpp),
// evaluate every refined model and the low-quality copy against the original
// (eval/evaluate.hpp), then aggregate one table of mean ± std over assets per variant, plus
// per-asset rows and the total time.
//
// Output folder (every file written atomically, so that existence means complete):
//   OUT/benchmark.md, OUT/benchmark.json     the tables (written at the end of every run)
//   OUT/assets/<asset>/lq.glb                the degraded model (read back, never kept in memory
//                                            only, so that a rerun sees the same LQ bytes)
//   OUT/assets/<asset>/LQ/metrics.json       the LQ's metrics against HQ
//   OUT/assets/<asset>/<variant>/run/        the refine run directory (run/refined.glb = done)
//   OUT/assets/<asset>/<variant>/refine.json the refine's seconds and view count
//   OUT/assets/<asset>/<variant>/metrics.json
//   OUT/assets/<asset>/<variant>/eval/       the eval report of LQ and this variant against HQ
//                                            (metrics.md, contact sheet, RAPSD plot)
// A rerun skips every step whose output exists: the degraded model, a variant's refined.glb, a
// metrics.json (the HQ model is not even loaded when every metrics.json exists). A metrics.json
// made with other evaluation settings (views, resolution, samples, seed, ...) is redone; a
// refined.glb made with another run config is kept, with a warning in the tables (refines are
// expensive; delete the variant's folder to redo it). A run directory without refined.glb is an
// interrupted refine: it resumes after its last finished view (refine_mesh's resume), or starts
// over when the resume is refused.
//
// Failures (an asset that does not load or degrade, a refine or an evaluation that throws) are
// recorded and the benchmark goes on with the next variant or asset; the tables list them.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "eval/degrade.hpp"
#include "eval/evaluate.hpp"
#include "pipeline/config.hpp"

namespace e3d {

// One refinement variant: a name and the config overrides ("key=value", config.hpp) that make it
// from the benchmark's base configuration. In an override, "{hq}" stands for the asset's HQ model
// file (the reference backend's target). A variant evaluated against the LQ measures how much of
// its input the loop returns (identity), and gets no gap-closed values.
struct BenchmarkVariant {
  std::string name;
  std::vector<std::string> overrides;
  bool against_lq = false;
};

// The stand-in for the HQ path in a variant's overrides.
inline constexpr const char* kHqPlaceholder = "{hq}";

// "full,texture-only,geometry-only,sdedit-0.4,sdedit-0.8,nc-sdedit": the variants of the paper's
// Tables S3 (texture / geometry ablation) and 3 (sampler baselines), in that order.
[[nodiscard]] const std::vector<std::string>& default_variant_names();

// The variant called `name`:
//   full           the defaults (HFS-SDEdit, texture and geometry)
//   texture-only   run.texture_only = true
//   geometry-only  run.geometry_only = true
//   sdedit-S       run.method = sdedit, sampler.strength = S (S in (0, 1], e.g. 0.4 or 0.8)
//   nc-sdedit      run.method = nc-sdedit
// and the instruments of issue 15, which measure the loop itself (backends/backend.hpp):
//   identity            run.backend = identity: the models say "no change"; evaluated against the
//                       LQ it was given (a faithful loop returns it)
//   reference-texture   run.backend = reference with the asset's HQ as run.reference, texture only
//   reference-geometry  the same, geometry only
//   reference-full      the same, texture and geometry
// Throws InputError for any other name, listing the valid ones.
[[nodiscard]] BenchmarkVariant benchmark_variant(const std::string& name);

// A comma-separated list of variant names (spaces around names ignored). Throws InputError for an
// empty list, an unknown name (listing the valid ones) or a name given twice.
[[nodiscard]] std::vector<BenchmarkVariant> parse_variants(const std::string& list);

// `base` with the variant's overrides applied ("{hq}" replaced by `hq`) and validated
// (validate_config). Throws InputError when the combination is invalid (e.g. --set
// run.texture_only=true with geometry-only).
[[nodiscard]] RefineConfig variant_config(const RefineConfig& base, const BenchmarkVariant& variant,
                                          const std::filesystem::path& hq = "HQ");

struct BenchmarkAsset {
  std::string name;            // unique, usable as a folder name: "spot", "fuze", "BoxTextured"
  std::filesystem::path path;  // the model file
};

// Every model file (.obj .gltf .glb .ply, any case) directly in `dir` or in one of its
// subfolders (one level), sorted by path; files under `exclude` (the benchmark's own output
// folder when it lies inside `dir`) are left out. Names: the file's stem; a stem met twice gets
// its subfolder and then its extension added ("a-b", "a-b-glb"). Throws InputError when `dir`
// does not exist or is not a folder, or when it holds no model file (naming the extensions).
[[nodiscard]] std::vector<BenchmarkAsset> find_benchmark_assets(
    const std::filesystem::path& dir, const std::filesystem::path& exclude = {});

// Everything a batch run (pipeline/batch.hpp) needs besides the manifest; a benchmark's options
// are the same (BenchmarkOptions), with the evaluation on.
struct BatchOptions {
  RefineConfig config;                     // base run configuration; objects and variants add
  std::vector<BenchmarkVariant> variants;  // empty: {full} (benchmark: every default variant)
  // Degrade each object, refine the degraded copy and evaluate the results against the object.
  bool evaluate = false;
  DegradeOptions degrade;  // the paper's protocol by default
  EvalOptions eval;
  bool write_eval_reports = true;  // <variant>/eval/ (contact sheet, plot, metrics.md)
  // false: start no refine; variants not refined yet are left out of the tables (listed in
  // BenchmarkResult::not_run), e.g. to tabulate a benchmark that is still running elsewhere.
  bool refine_missing = true;
  // Per object, in seconds (0: no limit). Needs child_command: only a process can be stopped.
  double timeout_per_object_s = 0.0;
  // The command that runs one object (argv; "--object ID" is appended), e.g. this binary with
  // the batch command's own arguments; empty: every object in this process.
  std::vector<std::string> child_command;
  // The file an object run in this process reports its progress to (what a child writes and its
  // parent reads, to show and to record where a stopped child was); empty: none.
  std::filesystem::path progress_file;
};

using BenchmarkOptions = BatchOptions;

// The metrics of one model (LQ or a variant) on one asset, keyed as in benchmark_metric_columns().
// NaN where the evaluation gave none (e.g. the refine time of LQ).
struct BenchmarkRow {
  std::string asset;
  std::string model;  // "LQ" or a variant name
  std::map<std::string, double> metrics;
  std::string against = "HQ";  // the model the metrics compare with: "HQ", or "LQ" (identity)
};

struct BenchmarkFailure {
  std::string asset;
  std::string model;  // "LQ", a variant name, or empty when the whole asset failed
  std::string stage;  // "load", "degrade", "refine", "evaluate", "timeout", "process"
  std::string message;
  std::string view;  // the view a refine had reached ("view 3 (yaw 90, pitch 45)"), or empty
};

// Mean and sample standard deviation (n − 1; NaN for n < 2) over the assets on which a model
// succeeded; `count` assets contributed, and per metric only its finite values.
struct BenchmarkAggregate {
  std::string model;
  int count = 0;
  std::map<std::string, double> mean;
  std::map<std::string, double> stddev;
};

// What one run did: how many steps ran and how many were skipped because their outputs existed.
struct BenchmarkWork {
  int objects_skipped = 0;  // objects whose completion record matched (batch.hpp): no step ran
  int degraded = 0, degrade_skipped = 0;
  int refined = 0, refine_skipped = 0;
  int evaluated = 0, evaluate_skipped = 0;
};

struct BenchmarkResult {
  std::vector<BenchmarkAsset> assets;
  std::vector<BenchmarkVariant> variants;
  std::vector<std::string> models;          // "LQ", the variants, "HQ" (BRISQUE only)
  std::vector<BenchmarkRow> rows;           // per asset, in `models` order
  std::vector<BenchmarkAggregate> summary;  // one per model in `models` order
  std::vector<BenchmarkFailure> failures;
  std::vector<std::string> warnings;  // e.g. a kept refine made with other settings
  std::vector<std::string> not_run;   // "asset / variant" left out (refine_missing false)
  BenchmarkWork work;
  double seconds_total = 0.0;   // wall time of this run
  double seconds_refine = 0.0;  // sum of the refine times in the rows (runs skipped included)
  std::map<std::string, std::string> settings;  // the run's main settings, for the report
  bool evaluate = true;  // false: a batch without evaluation (rows hold the refine time only)
};

// A metric column of the tables.
struct BenchmarkColumn {
  std::string key;    // key in BenchmarkRow::metrics and in the JSON
  std::string label;  // Markdown header, with ↑ / ↓
  std::string group;  // "Full-reference", "No-reference", "Geometry", "Time"
  int decimals = 3;
  bool scientific = false;  // printed as 1.23e-04 (distances of very different scales)
};

// PSNR, SSIM, texture MSE | BRISQUE, RAPSD gap | Chamfer-L2, normal consistency, F-score, normal
// angle | gap closed on texture MSE, Chamfer-L2 and normal angle | refine seconds: the paper's
// Table 1 / S3 layout with this project's metrics (eval/evaluate.hpp) and issue 15's gap closed.
[[nodiscard]] const std::vector<BenchmarkColumn>& benchmark_metric_columns();

// Where a benchmark run is, for progress bars: the asset (of the assets found), the variant and
// the stage now running.
struct BenchmarkProgress {
  int asset = 0, assets = 0;  // 0-based index of the asset, and how many there are
  std::string asset_name;
  int variant = 0, variants = 0;  // 0-based index of the variant being refined, and how many
  std::string variant_name;
  std::string stage;  // "degrade", "refine", "refine: view 3 done", "evaluate", "done"
  // Fraction of the whole run done: per asset, degrading counts 1, each variant's refine 4 and the
  // evaluation 1 (refines are what takes time); skipped steps count as done.
  double fraction = 0.0;
};

struct BenchmarkCallbacks {
  std::function<void(const std::string& message)> log;  // one line per step (ran or skipped)
  std::function<void(const BenchmarkProgress& progress)> progress;  // at every stage
};

// Runs the benchmark over find_benchmark_assets(assets_dir, out_dir), writing into `out_dir`
// (created), and writes the tables (write_benchmark_tables) before returning. Throws InputError
// for a bad assets folder or bad variants/config (before any work), IoError when `out_dir` cannot
// be created or the tables cannot be written; failures of single assets or variants are recorded
// in the result instead.
BenchmarkResult run_benchmark(const std::filesystem::path& assets_dir,
                              const std::filesystem::path& out_dir, const BenchmarkOptions& options,
                              const BenchmarkCallbacks& callbacks = {});

// Adds the gap closed (eval/gap_closed.hpp) LQ → HQ of every row compared with HQ to its metrics:
// closed_texture_mse, closed_chamfer_l2, closed_normal_angle, from the asset's LQ row (HQ's own
// values are 0). Rows without an LQ row on their asset, and rows against LQ, get none.
void add_gap_closed(std::vector<BenchmarkRow>& rows);

// Mean ± std per model over the rows (sets result.summary from result.rows).
[[nodiscard]] std::vector<BenchmarkAggregate> aggregate_rows(
    const std::vector<BenchmarkRow>& rows, const std::vector<std::string>& models);

// The Markdown report: the summary table (rows: models; cells "mean ± std"), the per-asset
// table, the work done and skipped, the total time and the failures.
[[nodiscard]] std::string benchmark_markdown(const BenchmarkResult& result);
// The same as JSON text (NaN and ±inf written as null).
[[nodiscard]] std::string benchmark_json(const BenchmarkResult& result);
// The per-asset rows as CSV: asset, model, against, then one column per metric
// (benchmark_metric_columns' keys; empty where there is no value).
[[nodiscard]] std::string benchmark_csv(const BenchmarkResult& result);
// Writes OUT/benchmark.md, OUT/benchmark.json and OUT/benchmark.csv atomically. Throws IoError.
void write_benchmark_tables(const BenchmarkResult& result, const std::filesystem::path& out_dir);

}  // namespace e3d
