// `elevate3d benchmark ASSETS_DIR -o OUT_DIR`: the paper's evaluation protocol over a folder of
// models (pipeline/benchmark.hpp): a batch (apps/batch.cpp, pipeline/batch.hpp) with the
// evaluation step on, each asset in a child process, then the tables of every asset.
#include <memory>
#include <string>
#include <vector>

#include "apps/batch_args.hpp"
#include "apps/commands.hpp"

namespace e3d::cli {

Command add_benchmark(CLI::App& app, const std::vector<std::string>& argv) {
  auto args = std::make_shared<BatchArgs>();
  args->argv = argv;
  add_batch_options(app, *args, true);
  app.get_option("assets")->required();
  app.get_option("--output")->required();
  return [args] { run_batch_command(*args, true); };
}

}  // namespace e3d::cli
