#pragma once
// The HTTP server of the Open Inference Protocol, on cpp-httplib, under load (issue 19): it knows
// requests, connections and the bounded queue (admission.hpp), not models; `elevate3d serve`
// (models/remote/server.hpp) gives it the handler that answers each request.
//
// Per connection (one request each; the client opens one per call, client.hpp):
//   1. the request line and headers are read (within io_timeout_s per read);
//   2. from the headers alone, before any body byte is read:
//        Content-Length above max_request_bytes          → 413
//        Transfer-Encoding: chunked (no length to check)  → 411
//        POST …/infer when slots + queue requests are in  → 503 with Retry-After (admission.hpp)
//      then the connection is closed gracefully: the answer is sent, the write side shut, and
//      what the client still sends of its body is read and dropped (at most 64 MiB or 2 s), so
//      that a client that writes its whole body before reading sees the answer rather than a
//      reset connection;
//   3. an admitted inference's body is read, then it waits for a slot until request_timeout_s
//      after its arrival (else 503 with Retry-After), runs, and frees its slot before its answer
//      is written (a slow reader holds no model slot).
// Other requests (health, metadata) are not queued: they are cheap and must answer while the
// models are busy. Connections are handled by slots + queue + 4 I/O threads, so that refusals and
// health checks are answered while every slot and queue place is taken.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

namespace e3d {

struct TransportOptions {
  std::string host = "127.0.0.1";  // loopback by default: put a proxy in front to expose it
  int port = 8000;                 // 0: a free port (bind() returns it)
  std::size_t max_request_bytes = std::size_t{512} << 20;
  int threads = 4;     // inference calls run at once (each uses OpenMP inside)
  int max_queue = 16;  // inference calls that may wait for one of them; more are answered 503
  double request_timeout_s = 120.0;  // the longest a call waits for a slot (then 503)
  double io_timeout_s = 30.0;        // a read or write on a connection without progress
  // Testing: called in an inference request's thread once it holds its slot, before the model
  // runs (a test blocks here to fill the queue deterministically).
  std::function<void(std::string_view path)> on_call_start;
};

// What the HTTP side has done since bind(), for logs and tests.
struct ServeStats {
  std::int64_t calls = 0;         // inference calls that ran a model
  std::int64_t refused_busy = 0;  // 503: slots and queue full
  std::int64_t timed_out = 0;     // 503: no slot within request_timeout_s
  std::int64_t too_large = 0;     // 413 from the Content-Length
  double mean_call_seconds = 0.0;
};

// An answer without HTTP: what the server sends for a request (status is the HTTP status the
// protocol gives it).
struct ServeReply {
  int status = 200;
  std::string body;
  std::optional<std::size_t> json_size;  // Inference-Header-Content-Length
};

class ServeTransport {
 public:
  // The protocol's answer to one request (for `serve`, ModelServer::handle).
  using Handler = std::function<ServeReply(
      std::string_view method, std::string_view path, std::string_view body,
      std::optional<std::size_t> json_size, std::string_view authorization)>;

  // Throws InputError for bad options (threads, max_queue, timeouts).
  ServeTransport(const TransportOptions& options, Handler handler);
  ~ServeTransport();
  ServeTransport(const ServeTransport&) = delete;
  ServeTransport& operator=(const ServeTransport&) = delete;

  // Binds host:port and returns the bound port (IoError when it cannot be bound); serves until
  // stop(); stop() is thread-safe (for a signal-watching thread).
  int bind();
  void run();
  void stop();

  [[nodiscard]] ServeStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace e3d
