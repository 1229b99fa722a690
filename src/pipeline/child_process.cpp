#include "pipeline/child_process.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <thread>

#include "core/error.hpp"

namespace e3d {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Only async-signal-safe calls between fork and exec (the parent has threads).
[[noreturn]] void exec_child(pid_t parent, int log_fd, const char* path, char* const* argv) {
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::getppid() != parent) ::_exit(1);  // the parent died before prctl took effect
  const int null_fd = ::open("/dev/null", O_RDONLY);
  if (null_fd >= 0) ::dup2(null_fd, 0);
  ::dup2(log_fd, 1);
  ::dup2(log_fd, 2);
  ::execv(path, argv);
  const char msg[] = "elevate3d: could not start the child process (execv failed)\n";
  (void)!::write(2, msg, sizeof msg - 1);
  ::_exit(127);
}

}  // namespace

ChildOutcome run_child(const std::vector<std::string>& argv, const std::filesystem::path& log,
                       double timeout_s, const std::function<void()>& poll) {
  if (argv.empty()) throw IoError("child process: no command");
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const int log_fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (log_fd < 0) {
    throw IoError("cannot open the log file '" + log.string() + "': " + std::strerror(errno));
  }
  const pid_t parent = ::getpid();
  const auto t0 = Clock::now();
  const pid_t pid = ::fork();
  if (pid == 0) exec_child(parent, log_fd, args[0], args.data());
  ::close(log_fd);
  if (pid < 0) {
    throw IoError(std::string("cannot start a child process (fork): ") + std::strerror(errno));
  }
  ChildOutcome out;
  bool term_sent = false;
  Clock::time_point term_at;
  auto last_poll = t0;
  int status = 0;
  for (;;) {
    const pid_t r = ::waitpid(pid, &status, WNOHANG);
    if (r == pid) break;
    if (r < 0 && errno != EINTR) {
      throw IoError(std::string("waiting for a child process: ") + std::strerror(errno));
    }
    const double elapsed = seconds_since(t0);
    if (timeout_s > 0.0 && elapsed > timeout_s && !term_sent) {
      ::kill(pid, SIGTERM);
      term_sent = true;
      term_at = Clock::now();
      out.timed_out = true;
    }
    if (term_sent && seconds_since(term_at) > 5.0) ::kill(pid, SIGKILL);
    if (poll && seconds_since(last_poll) >= 0.2) {
      poll();
      last_poll = Clock::now();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  out.seconds = seconds_since(t0);
  if (WIFEXITED(status)) {
    out.exited = true;
    out.exit_code = WEXITSTATUS(status);
  } else if (WIFSIGNALED(status)) {
    out.signal = WTERMSIG(status);
  }
  return out;
}

std::string describe(const ChildOutcome& o) {
  char buf[160];
  if (o.timed_out) {
    std::snprintf(buf, sizeof buf, "stopped after %.0f s, past its time limit", o.seconds);
  } else if (o.exited) {
    std::snprintf(buf, sizeof buf, "exit code %d", o.exit_code);
  } else {
    std::snprintf(buf, sizeof buf, "killed by signal %d (%s)", o.signal, ::strsignal(o.signal));
  }
  return buf;
}

std::filesystem::path current_executable() {
  std::error_code ec;
  const std::filesystem::path p = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) throw IoError("cannot find this program's own file (/proc/self/exe): " + ec.message());
  return p;
}

}  // namespace e3d
