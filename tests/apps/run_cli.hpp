#pragma once
// Runs the elevate3d binary (path in the E3D_CLI definition) as a user would, and other command
// lines, for the end-to-end tests of tests/apps and tests/deploy.

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace e3d::testing_cli {

struct CliRun {
  int code = -1;    // exit code; −1 when the process did not exit normally
  std::string out;  // stdout and stderr together, or stdout alone
};

// Runs a shell command line as it is (its redirections included); `out` is what it writes to
// stdout.
inline CliRun run_command(const std::string& command) {
  CliRun r;
  FILE* pipe = ::popen(command.c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf{};
  std::size_t n = 0;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) r.out.append(buf.data(), n);
  const int status = ::pclose(pipe);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

// Runs a shell command line with its stderr merged into `out`.
inline CliRun run_shell(const std::string& command) { return run_command(command + " 2>&1"); }

// Runs `elevate3d ARGS` through the shell; stderr is merged into `out` unless stdout_only, in
// which case it is discarded (for machine-readable output such as `info --json`).
inline CliRun run_cli(const std::string& args, bool stdout_only = false) {
  return run_command(std::string(E3D_CLI) + " " + args + (stdout_only ? " 2>/dev/null" : " 2>&1"));
}

// Single-quotes a path for the shell.
inline std::string quoted(const std::filesystem::path& p) { return "'" + p.string() + "'"; }

// The short name the CLI tests build their command lines with.
inline std::string q(const std::filesystem::path& p) { return quoted(p); }

// A file's bytes ("" when it cannot be read).
inline std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {(std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>()};
}

// refine options for a run of a second or two: one 64² view, 4 sampler steps, a small export.
inline const std::string kTinyRefine =
    " --resolution 64 --max-views 1 --set run.backend=builtin --set views.candidates=20"
    " --set views.scoring_resolution=64 --set sampler.steps=4 --set fusion.points=20000"
    " --set fusion.octree_depth=5 --set export.faces=1000 --set export.resolution=128";

}  // namespace e3d::testing_cli
