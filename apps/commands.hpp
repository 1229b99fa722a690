#pragma once
// Subcommands of the `elevate3d` tool. Each registers its options on the CLI11 app and returns
// the function that runs it; the functions throw e3d::Error subclasses, which main() maps to exit
// codes (0 ok; 1 bad input or usage: InputError, IoError, BackendError, SolverError; 2 internal
// error).

#include <functional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace e3d::cli {

using Command = std::function<void()>;

Command add_info(CLI::App& app);
Command add_render(CLI::App& app);
Command add_degrade(CLI::App& app);
Command add_enhance(CLI::App& app);
Command add_integrate(CLI::App& app);
Command add_refine(CLI::App& app);
Command add_eval(CLI::App& app);
// The whole command line (argv) is given to the commands that start child processes of this
// binary with the same arguments.
Command add_benchmark(CLI::App& app, const std::vector<std::string>& argv);
Command add_batch(CLI::App& app, const std::vector<std::string>& argv);
Command add_serve(CLI::App& app);
Command add_doctor(CLI::App& app);
Command add_report(CLI::App& app);
Command add_unwrap(CLI::App& app);

// The first argument that is not an option when it names none of `commands` (a mistyped
// command), else "".
std::string unknown_command(int argc, char** argv, const std::vector<std::string>& commands);
// "error: unknown command 'repor'; did you mean 'report'?", then the list of commands.
std::string unknown_command_message(const std::string& unknown,
                                    const std::vector<std::string>& commands);

// Refuses an output path that names the input file (inputs are never overwritten).
void refuse_overwriting_input(const std::string& input, const std::string& output);

}  // namespace e3d::cli
