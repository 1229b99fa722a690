#pragma once
// The GPU worker (deploy/flux-worker/server.py) with its numpy stand-in models as a child process
// of a test, and the stand-ins' closed-form encoder recomputed in C++ (standin.py's docstring), for
// the tests of tests/deploy. Paths: the E3D_PYTHON3 and E3D_FLUX_WORKER definitions.

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/image.hpp"
#include "models/latent.hpp"

extern char** environ;

namespace e3d::testing_worker {

constexpr int kChannels = 16;
constexpr int kFactor = 8;

// A stand-in worker process on a free port; killed (SIGTERM, then reaped) on destruction.
class WorkerProcess {
 public:
  explicit WorkerProcess(std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {E3D_PYTHON3, "-B", E3D_FLUX_WORKER, "--stand-in",
                                     "--port",    "0",  "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    int fds[2];
    // Close-on-exec: a second worker must not inherit the first one's pipe (dup2 onto
    // stdout clears the flag for the child's own end).
    if (pipe2(fds, O_CLOEXEC) != 0) throw IoError("pipe failed");
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 1);
    posix_spawn_file_actions_addclose(&actions, fds[0]);
    posix_spawn_file_actions_addclose(&actions, fds[1]);
    const int rc = posix_spawn(&pid_, argv[0], &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    close(fds[1]);
    out_ = fds[0];
    if (rc != 0) {
      pid_ = -1;
      stop();
      throw IoError("could not start " + std::string(E3D_PYTHON3));
    }
    try {
      port_ = read_port();
    } catch (...) {
      stop();  // a throwing constructor runs no destructor
      throw;
    }
  }
  ~WorkerProcess() { stop(); }

  // SIGKILL (a worker killed mid-run), reaped. Returns the wait status.
  int kill_hard() {
    int status = 0;
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, &status, 0);
      pid_ = -1;
    }
    return status;
  }
  [[nodiscard]] int port() const { return port_; }
  WorkerProcess(const WorkerProcess&) = delete;
  WorkerProcess& operator=(const WorkerProcess&) = delete;

  [[nodiscard]] std::string endpoint() const { return "http://127.0.0.1:" + std::to_string(port_); }

 private:
  // The worker's first stdout line: "... listening on http://HOST:PORT (...)"; bounded wait.
  int read_port() {
    std::string line;
    while (line.find('\n') == std::string::npos) {
      pollfd p{out_, POLLIN, 0};
      if (poll(&p, 1, 30000) <= 0) throw IoError("the worker printed no address in 30 s");
      char buf[256];
      const ssize_t n = read(out_, buf, sizeof buf);
      if (n <= 0) throw IoError("the worker exited before listening: '" + line + "'");
      line.append(buf, static_cast<std::size_t>(n));
    }
    const std::string key = "listening on http://";
    const std::size_t at = line.find(key);
    const std::size_t colon = line.find(':', at + key.size());
    if (at == std::string::npos || colon == std::string::npos) {
      throw IoError("unexpected worker output: '" + line + "'");
    }
    return std::stoi(line.substr(colon + 1));
  }

  void stop() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status = 0;
      waitpid(pid_, &status, 0);
      pid_ = -1;
    }
    if (out_ >= 0) close(out_);
    out_ = -1;
  }

  pid_t pid_ = -1;
  int out_ = -1;
  int port_ = 0;
};

// standin.py: A[c][k] = cos(0.5 (c+1)(k+1)).
inline double mix(int c, int k) { return std::cos(0.5 * (c + 1) * (k + 1)); }

// The stand-in encoder on a [0,1] image (the client maps it to [−1,1]): latent(y, x, c).
inline Latent expected_latent(const Image& rgb) {
  Latent out(rgb.height() / kFactor, rgb.width() / kFactor, kChannels);
  for (int y = 0; y < out.height(); ++y) {
    for (int x = 0; x < out.width(); ++x) {
      std::array<double, 3> box{};
      for (int dy = 0; dy < kFactor; ++dy) {
        for (int dx = 0; dx < kFactor; ++dx) {
          for (int k = 0; k < 3; ++k) {
            box[k] += 2.0 * rgb.at(y * kFactor + dy, x * kFactor + dx, k) - 1.0;
          }
        }
      }
      for (int c = 0; c < kChannels; ++c) {
        double z = 0.0;
        for (int k = 0; k < 3; ++k) z += mix(c, k) * box[k] / (kFactor * kFactor);
        out.at(y, x, c) = static_cast<float>((z - 0.1159) * 0.3611);
      }
    }
  }
  return out;
}

}  // namespace e3d::testing_worker
