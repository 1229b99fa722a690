// elevate3d: command-line front end of the library. A thin client: parsing, logging set-up and the
// mapping of exceptions to exit codes live here, everything else in src/.

#include <algorithm>
#include <cstdio>
#include <exception>
#include <map>
#include <string>
#include <vector>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <CLI/CLI.hpp>

#include "apps/commands.hpp"
#include "core/atomic_write.hpp"
#include "core/error.hpp"
#include "elevate3d/version.hpp"

namespace e3d::cli {

std::size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t above = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = above;
    }
  }
  return row[b.size()];
}

std::string unknown_command(int argc, char** argv, const std::vector<std::string>& commands) {
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.empty() || arg[0] == '-') continue;  // the global options take no values
    return std::find(commands.begin(), commands.end(), arg) == commands.end() ? arg : "";
  }
  return "";
}

std::string unknown_command_message(const std::string& unknown,
                                    const std::vector<std::string>& commands) {
  std::string closest;
  std::size_t best = std::string::npos;
  for (const std::string& c : commands) {
    // A prefix ("rep") is the likeliest intent, then the fewest edits.
    const std::size_t d = c.rfind(unknown, 0) == 0 ? 0 : edit_distance(unknown, c);
    if (d < best) best = d, closest = c;
  }
  std::string s = "error: unknown command '" + unknown + "'";
  if (!closest.empty()) s += "; did you mean '" + closest + "'?";
  s += "\ncommands:";
  for (const std::string& c : commands) s += " " + c;
  return s + "\n(`elevate3d COMMAND --help` describes one)\n";
}

void refuse_overwriting_input(const std::string& input, const std::string& output) {
  if (same_file(input, output)) {
    throw InputError("output '" + output + "' is the input file; choose another output path " +
                     "(inputs are never overwritten)");
  }
}

}  // namespace e3d::cli

int main(int argc, char** argv) {
  // Log to stderr so that stdout carries only results (e.g. `info --json`).
  auto logger = spdlog::stderr_color_mt("elevate3d");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("%^%l%$: %v");

  CLI::App app{"elevate3d: refine low-quality textured 3D models (Elevate3D, SIGGRAPH 2025)",
               "elevate3d"};
  app.set_version_flag("--version", std::string("elevate3d ") + e3d::kVersion);
  app.require_subcommand(1);
  bool verbose = false;
  bool quiet = false;
  app.add_flag("-v,--verbose", verbose, "Log debug messages");
  app.add_flag("-q,--quiet", quiet, "Log errors only");

  std::map<CLI::App*, e3d::cli::Command> commands;
  auto add = [&](const char* name, const char* help, auto registrar) {
    CLI::App* sub = app.add_subcommand(name, help);
    commands[sub] = registrar(*sub);
  };
  add("info", "Print counts, bounds, materials, textures, UV range and problems of a model",
      e3d::cli::add_info);
  add("render", "Render G-buffer images and a contact sheet of a model from a set of views",
      e3d::cli::add_render);
  add("degrade", "Make a low-quality copy: simplify (UV seams kept) and blur the textures",
      e3d::cli::add_degrade);
  add("enhance", "Refine a 2D image with HFS-SDEdit, SDEdit or NC-SDEdit", e3d::cli::add_enhance);
  add("integrate", "Integrate a view-space normal map into a depth map and surface (BiNI)",
      e3d::cli::add_integrate);
  add("refine", "Refine a textured model view by view (Elevate3D): texture and geometry",
      e3d::cli::add_refine);
  add("eval", "Measure a refinement: texture and geometry metrics of LQ and refined against HQ",
      e3d::cli::add_eval);
  const std::vector<std::string> args(argv, argv + argc);
  add("benchmark", "Degrade, refine (several variants) and evaluate every model of a folder",
      [&](CLI::App& sub) { return e3d::cli::add_benchmark(sub, args); });
  add("batch",
      "Refine a collection (a folder or a list), one shard of it per run (Slurm array task, "
      "Kubernetes Indexed Job), or merge the shards' records into one table",
      [&](CLI::App& sub) { return e3d::cli::add_batch(sub, args); });
  add("serve", "Serve the built-in models over the Open Inference Protocol (KServe v2 REST)",
      e3d::cli::add_serve);
  add("doctor",
      "Check a model server (GPU worker, serve, Triton) before a long job: contract, "
      "calls, latency, normals frame",
      e3d::cli::add_doctor);
  add("report",
      "Write a web page of a refine run, an eval or a benchmark: 3D viewers, views, metrics",
      e3d::cli::add_report);
  add("unwrap", "New UV atlas for a textured model (optionally decimated), its look baked onto it",
      e3d::cli::add_unwrap);

  // CLI11 answers a mistyped command with "A subcommand is required": name it, suggest the
  // closest command and list them all instead.
  std::vector<std::string> names;
  for (const CLI::App* sub : app.get_subcommands({})) names.push_back(sub->get_name());
  if (const std::string unknown = e3d::cli::unknown_command(argc, argv, names); !unknown.empty()) {
    std::fprintf(stderr, "%s", e3d::cli::unknown_command_message(unknown, names).c_str());
    return 1;
  }

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);  // prints help / version / the usage error
    return code == 0 ? 0 : 1;
  }
  spdlog::set_level(quiet ? spdlog::level::err
                          : (verbose ? spdlog::level::debug : spdlog::level::info));

  try {
    for (const auto& [sub, run] : commands) {
      if (sub->parsed()) run();
    }
  } catch (const e3d::InputError& e) {
    spdlog::error("{}", e.what());
    return 1;
  } catch (const e3d::IoError& e) {
    spdlog::error("{}", e.what());
    return 1;
  } catch (const e3d::BackendError& e) {
    // A model server that is down, slow or breaks the contract: the message names the endpoint
    // and the model; the user can start it, point --endpoint elsewhere, or resume later.
    spdlog::error("{}", e.what());
    return 1;
  } catch (const e3d::SolverError& e) {
    // A solver that does not converge on the user's data is a property of that data and the
    // options (e.g. --max-iterations), which the user can change: not an internal error.
    spdlog::error("{}", e.what());
    return 1;
  } catch (const std::exception& e) {
    spdlog::error("internal error: {}", e.what());
    return 2;
  } catch (...) {
    spdlog::error("internal error of unknown type");
    return 2;
  }
  return 0;
}
