#pragma once
// The HTTP side of `elevate3d serve` (models/remote/server.hpp), on cpp-httplib, under load
// (issue 19). Internal to the serve library.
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

#include <functional>
#include <memory>
#include <optional>
#include <string_view>

#include "models/remote/admission.hpp"
#include "models/remote/server.hpp"

namespace e3d {

class ServeTransport {
 public:
  // The protocol's answer to one request (ModelServer::handle).
  using Handler = std::function<ServeReply(
      std::string_view method, std::string_view path, std::string_view body,
      std::optional<std::size_t> json_size, std::string_view authorization)>;

  // Throws InputError for bad options (threads, max_queue, timeouts).
  ServeTransport(const ServeOptions& options, Handler handler);
  ~ServeTransport();
  ServeTransport(const ServeTransport&) = delete;
  ServeTransport& operator=(const ServeTransport&) = delete;

  // As ModelServer::bind / run / stop.
  int bind();
  void run();
  void stop();

  [[nodiscard]] ServeStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace e3d
