// `elevate3d serve` under load over loopback (issue 19): C concurrent clients (1, 4, 16) call one
// server's `normals` model (the built-in one, on a small image: milliseconds of model time), each
// client in its own thread with its own OipClient (a connection per call, as the remote backend
// makes them). Per configuration: calls, p50 and p99 latency per call (retry waits included),
// throughput, the 503s the server answered (each one retried by the client after its
// Retry-After) and the calls that failed after their retries (must be 0).
//
// Bounded in count and time: each client stops after `calls` calls or once `seconds` have
// passed, whichever is first.
//
// Usage: bench_serve_load [calls per client = 50] [seconds per configuration = 20]
//                         [image size = 64] [server threads = 4]
// The last configurations rerun 16 clients against a queue of 4 (--max-queue 4): more clients
// than slots + queue places, so that the 503 / Retry-After path carries load.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "serving/client.hpp"
#include "serving/protocol.hpp"
#include "models/remote/server.hpp"

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t i = std::min(v.size() - 1, static_cast<std::size_t>(p * (v.size() - 1) + 0.5));
  return v[i];
}

e3d::oip::InferRequest normals_request(int size) {
  e3d::oip::InferRequest r;
  const std::vector<float> image(static_cast<std::size_t>(3 * size * size), 0.5f);
  const std::vector<float> fg(static_cast<std::size_t>(size * size), 1.0f);
  r.inputs.push_back(e3d::oip::fp32_tensor("image", {1, 3, size, size}, image));
  r.inputs.push_back(e3d::oip::fp32_tensor("foreground", {1, 1, size, size}, fg));
  return r;
}

struct Row {
  int clients = 0, threads = 0, queue = 0;
  int calls = 0, errors = 0;
  long refused = 0;  // 503s the server sent (busy or timed out in the queue)
  double p50 = 0, p99 = 0, seconds = 0;
};

Row run(int clients, int threads, int queue, int calls, double seconds, int size) {
  e3d::ServeOptions so;
  so.host = "127.0.0.1";
  so.port = 0;
  so.threads = threads;
  so.max_queue = queue;
  e3d::ModelServer server(so);
  const int port = server.bind();
  std::thread serving([&] { server.run(); });

  e3d::RemoteClientOptions co;
  co.endpoint = "http://127.0.0.1:" + std::to_string(port);
  co.retries = 20;  // a busy server is waited for, not given up on
  co.backoff_s = 0.05;
  co.call_timeout_s = 120;
  const e3d::oip::InferRequest request = normals_request(size);
  std::vector<std::vector<double>> latencies(static_cast<std::size_t>(clients));
  std::atomic<int> errors{0};
  const auto t0 = Clock::now();
  std::vector<std::thread> pool;
  for (int c = 0; c < clients; ++c) {
    pool.emplace_back([&, c] {
      const e3d::OipClient client(co);
      for (int k = 0; k < calls && seconds_since(t0) < seconds; ++k) {
        const auto t = Clock::now();
        try {
          (void)client.infer("normals", request);
          latencies[static_cast<std::size_t>(c)].push_back(seconds_since(t));
        } catch (const std::exception& e) {
          if (errors.fetch_add(1) < 3) std::fprintf(stderr, "call failed: %s\n", e.what());
        }
      }
    });
  }
  for (std::thread& t : pool) t.join();
  Row r;
  r.seconds = seconds_since(t0);
  server.stop();
  serving.join();
  std::vector<double> all;
  for (const auto& v : latencies) all.insert(all.end(), v.begin(), v.end());
  const e3d::ServeStats st = server.stats();
  r.clients = clients;
  r.threads = threads;
  r.queue = queue;
  r.calls = static_cast<int>(all.size());
  r.errors = errors.load();
  r.refused = static_cast<long>(st.refused_busy + st.timed_out);
  r.p50 = percentile(all, 0.50);
  r.p99 = percentile(all, 0.99);
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  const int calls = argc > 1 ? std::atoi(argv[1]) : 50;
  const double seconds = argc > 2 ? std::atof(argv[2]) : 20.0;
  const int size = argc > 3 ? std::atoi(argv[3]) : 64;
  const int threads = argc > 4 ? std::atoi(argv[4]) : 4;
  std::printf("normals %d×%d, built-in model; at most %d calls per client or %.0f s\n\n", size,
              size, calls, seconds);
  std::printf(
      "| clients | --threads | --max-queue | calls | p50 (ms) | p99 (ms) | calls/s | "
      "503 retried | failed |\n|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  struct Config {
    int clients, queue;
  };
  for (const Config cfg : {Config{1, 16}, Config{4, 16}, Config{16, 16}, Config{16, 4}}) {
    const Row r = run(cfg.clients, threads, cfg.queue, calls, seconds, size);
    std::printf("| %d | %d | %d | %d | %.1f | %.1f | %.1f | %ld | %d |\n", r.clients, r.threads,
                r.queue, r.calls, r.p50 * 1e3, r.p99 * 1e3, r.calls / r.seconds, r.refused,
                r.errors);
    std::fflush(stdout);
  }
  return 0;
}
