// `elevate3d serve`: the built-in models over the Open Inference Protocol (models/remote/
// server.hpp), for `--backend remote` clients and for running the CPU models on another machine.

#include <pthread.h>
#include <signal.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <thread>

#include <spdlog/spdlog.h>

#include "apps/commands.hpp"
#include "core/error.hpp"
#include "models/remote/server.hpp"

namespace e3d::cli {

namespace {

struct ServeArgs {
  std::string backend = "builtin";
  std::string host = "127.0.0.1";
  int port = 8000;
  int downsample = 1;
  double max_request_mb = 512.0;
  int threads = 4;
  int max_queue = 16;
  double request_timeout = 120.0;
  double io_timeout = 30.0;
  int prior_cache = 4;
  std::string token_env;
};

void run_serve(const ServeArgs& a) {
  if (a.backend != "builtin") {
    throw InputError("serve: --backend '" + a.backend +
                     "' cannot be served; only 'builtin' (the GPU models are served by "
                     "deploy/flux-worker or Triton)");
  }
  if (!(a.max_request_mb >= 0.001)) throw InputError("serve: --max-request-mb must be > 0");
  ServeOptions o;
  o.host = a.host;
  o.port = a.port;
  o.working_downsample = a.downsample;
  o.max_request_bytes = static_cast<std::size_t>(a.max_request_mb * 1024.0 * 1024.0);
  o.threads = a.threads;
  o.max_queue = a.max_queue;
  o.request_timeout_s = a.request_timeout;
  o.io_timeout_s = a.io_timeout;
  o.prior_cache = a.prior_cache;
  if (!a.token_env.empty()) {
    const char* t = std::getenv(a.token_env.c_str());
    if (t == nullptr || *t == '\0') {
      throw InputError("serve: --token-env " + a.token_env +
                       " names an unset environment variable");
    }
    o.bearer_token = t;
  }
  ModelServer server(o);

  // SIGINT/SIGTERM are blocked in every thread (the server's pool inherits the mask) and taken
  // by one watcher thread with sigwait, which may call stop(): nothing runs in a signal handler.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  const int port = server.bind();
  std::atomic<bool> done{false};
  std::thread watcher([&] {
    int sig = 0;
    sigwait(&set, &sig);
    if (!done) spdlog::info("serve: signal {}, stopping", sig);
    server.stop();
  });
  std::printf("listening on http://%s:%d\n", o.host.c_str(), port);
  std::fflush(stdout);
  spdlog::info(
      "serve: built-in models at downsample {}, request limit {} bytes, {} call(s) at once, "
      "{} waiting at most (then 503), {} s request timeout",
      o.working_downsample, o.max_request_bytes, o.threads, o.max_queue, o.request_timeout_s);
  server.run();
  done = true;
  pthread_kill(watcher.native_handle(), SIGTERM);  // wakes the watcher when run() ended otherwise
  watcher.join();
  const ServeStats st = server.stats();
  spdlog::info(
      "serve: stopped after {} call(s) (mean {:.3f} s); refused: {} busy, {} timed out, "
      "{} too large",
      st.calls, st.mean_call_seconds, st.refused_busy, st.timed_out, st.too_large);
}

}  // namespace

Command add_serve(CLI::App& app) {
  auto a = std::make_shared<ServeArgs>();
  app.add_option("--backend", a->backend, "Models to serve (builtin)")->capture_default_str();
  app.add_option("--host", a->host, "Address to bind (loopback by default)")->capture_default_str();
  app.add_option("--port", a->port, "Port; 0 picks a free one (printed)")->capture_default_str();
  app.add_option("--downsample", a->downsample,
                 "Built-in codec working downsample (clients must use the same)")
      ->capture_default_str();
  app.add_option("--max-request-mb", a->max_request_mb,
                 "Largest accepted request body (MiB); a larger Content-Length is answered 413 "
                 "before the body is read")
      ->capture_default_str();
  app.add_option("--threads", a->threads, "Inference calls run at once")->capture_default_str();
  app.add_option("--max-queue", a->max_queue,
                 "Inference calls that may wait for a free thread; more are answered 503 with "
                 "Retry-After, before their body is read")
      ->capture_default_str();
  app.add_option("--request-timeout", a->request_timeout,
                 "Seconds a call may wait for a free thread (then 503 with Retry-After)")
      ->capture_default_str();
  app.add_option("--io-timeout", a->io_timeout,
                 "Seconds a read or write on a connection may make no progress (then the "
                 "connection is dropped)")
      ->capture_default_str();
  app.add_option("--prior-cache", a->prior_cache,
                 "Patch priors kept (by exemplar content) between velocity calls")
      ->capture_default_str();
  app.add_option("--token-env", a->token_env,
                 "Environment variable holding a bearer token every request must carry");
  return [a] { run_serve(*a); };
}

}  // namespace e3d::cli
