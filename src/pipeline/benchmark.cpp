// `elevate3d benchmark` (pipeline/benchmark.hpp): a batch (pipeline/batch.hpp) over a folder,
// with the evaluation step on, as one shard, then its merged tables.
#include "pipeline/benchmark.hpp"

#include <chrono>

#include "core/error.hpp"
#include "pipeline/batch.hpp"
#include "pipeline/batch_detail.hpp"

namespace e3d {

void write_benchmark_tables(const BenchmarkResult& result, const std::filesystem::path& out_dir) {
  write_result_tables(result, out_dir, "benchmark");
}

BenchmarkResult run_benchmark(const std::filesystem::path& assets_dir,
                              const std::filesystem::path& out_dir, const BenchmarkOptions& options,
                              const BenchmarkCallbacks& callbacks) {
  const auto t0 = std::chrono::steady_clock::now();
  BatchOptions o = options;
  o.evaluate = true;
  // Every check that does not need the assets comes before any work (and before the folder is
  // scanned, so that a bad option is named even for an empty folder).
  for (const BenchmarkVariant& v : batch_detail::run_variants(o)) {
    (void)variant_config(o.config, v);
  }
  batch_detail::check_eval_options(o.eval);
  if (!std::filesystem::is_directory(assets_dir))
    (void)find_benchmark_assets(assets_dir);  // throws
  const BatchManifest manifest = read_batch_manifest(assets_dir, out_dir);
  const BatchShardResult shard =
      run_batch_shard(manifest, out_dir, o, {0, 1, "benchmark"}, callbacks);
  BenchmarkResult result = merge_batch(out_dir);
  result.work = shard.work;
  result.seconds_total =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  write_benchmark_tables(result, out_dir);
  return result;
}

}  // namespace e3d
