#pragma once
// A child process with a hard time limit, for `elevate3d batch`'s failure isolation
// (pipeline/batch.hpp): a crash, an exhausted memory or a time limit ends the child alone.
// POSIX (fork, exec, waitpid) and Linux (PR_SET_PDEATHSIG: the child is killed when the thread
// that started it dies, so that killing a batch shard never leaves an object running behind it).

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace e3d {

struct ChildOutcome {
  bool exited = false;  // exited normally, with exit_code
  int exit_code = -1;
  int signal = 0;          // the signal that ended it, when it did not exit normally
  bool timed_out = false;  // stopped by run_child at its time limit
  double seconds = 0.0;
};

// Runs argv (argv[0]: the executable's path) with stdin from /dev/null and stdout and stderr
// written to `log` (created or truncated), and waits for it. With timeout_s > 0, a child that
// runs longer gets SIGTERM and, 5 s later, SIGKILL. `poll` (when set) is called about every
// 0.2 s while waiting. Throws IoError when the log cannot be opened or the process cannot be
// started (exec failing in the child shows as exit code 127 and a line in the log).
ChildOutcome run_child(const std::vector<std::string>& argv, const std::filesystem::path& log,
                       double timeout_s, const std::function<void()>& poll = {});

// "exit code 2", "killed by signal 9 (Killed)", "stopped after the time limit of 30 s".
[[nodiscard]] std::string describe(const ChildOutcome& outcome);

// This process's executable ("/proc/self/exe" resolved). Throws IoError when it cannot be found.
[[nodiscard]] std::filesystem::path current_executable();

}  // namespace e3d
