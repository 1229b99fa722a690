#pragma once
// The options `elevate3d batch` and `elevate3d benchmark` share (apps/batch.cpp,
// apps/benchmark.cpp): both run pipeline/batch.hpp, benchmark with the evaluation on.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "pipeline/batch.hpp"
#include "pipeline/benchmark.hpp"

namespace e3d::cli {

struct BatchArgs {
  std::string manifest;  // benchmark: the assets folder
  std::string output;
  std::string variants;
  std::string config;
  std::vector<std::string> sets;
  std::string shard;   // "i/N"; empty: from the environment
  std::string object;  // internal: run this object in this process (what a child runs)
  double timeout_per_object = 0.0;
  bool in_process = false;
  std::optional<std::uint64_t> seed;
  std::optional<int> resolution;
  std::optional<int> max_views;
  bool evaluate = false;
  std::optional<int> eval_views;
  std::optional<int> eval_resolution;
  std::optional<int> samples;
  bool no_eval_reports = false;
  bool no_refine = false;
  std::string merge;              // batch --merge OUT
  std::string report;             // batch --merge: also write the report page here
  std::vector<std::string> argv;  // the whole command line, for the child processes
};

// Registers the options both commands have (the manifest / assets positional, -o, variants,
// settings, shard, timeout, evaluation options). `benchmark`: the evaluation is always on and the
// help texts say assets.
void add_batch_options(CLI::App& app, BatchArgs& args, bool benchmark);

// Runs the command: one object (--object), or a shard with its objects in child processes (or in
// this process with --in-process), printing the tables of the merged output for benchmark.
// Throws InputError when any object failed (after everything else has run).
void run_batch_command(const BatchArgs& args, bool benchmark);

}  // namespace e3d::cli
