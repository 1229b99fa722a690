#pragma once
// An Open Inference Protocol client over HTTP (cpp-httplib): readiness, model metadata and
// inference, with connect and per-call timeouts, retries with exponential backoff, and an
// optional bearer token. Every error names the endpoint, the model and the server's message.
//
// Retries. Every call this project makes is safe to repeat: GET requests, and inference on the
// contract's models, which are pure functions of their inputs (no server-side state a repeat
// could corrupt; the built-in server's prior cache only saves work). A call is retried on a
// transport failure (refused, reset, timed out) and on 429/502/503/504 (a busy server, a proxy or
// a server not yet ready); never on another 4xx or on 500, whose answer a repeat would not
// change. The wait before retry k (k = 1, 2, ...) is the server's Retry-After when it sent one
// (503 from a full queue, issue 19), else backoff_s × 2^(k−1); either is stretched by a random
// factor in [1, 1 + retry_jitter) so that clients refused together do not come back together,
// and capped at max_retry_wait_s. At most `retries` retries, whatever the server says.
//
// Thread safety: one OipClient may be used from several threads at once; each call makes its own
// cpp-httplib client (a new connection per call: ~0.1 ms on loopback, small against the tensors).

#include <optional>
#include <string>

#include "core/error.hpp"
#include "serving/protocol.hpp"

namespace e3d {

// A server's answer other than 200 to a metadata or inference call (after the retries), with its
// HTTP status, so that a caller can act on a status the contract gives a meaning (410: a prompt id
// the worker no longer holds, contract.hpp).
class RemoteStatusError : public BackendError {
 public:
  RemoteStatusError(int status, const std::string& message)
      : BackendError(message), status_(status) {}
  [[nodiscard]] int status() const { return status_; }

 private:
  int status_;
};

struct RemoteClientOptions {
  // "http://host:port" (a trailing slash and a path prefix are allowed: "http://h:8000/oip").
  std::string endpoint;
  double connect_timeout_s = 10.0;
  // Per call: reading the answer of one inference may take this long (a FLUX step on a GPU takes
  // about a second; on a busy server much longer).
  double call_timeout_s = 600.0;
  int retries = 2;               // extra attempts after the first
  double backoff_s = 0.5;        // wait before the first retry; doubled each time
  double retry_jitter = 0.5;     // waits are stretched by a random factor in [1, 1 + this)
  double max_retry_wait_s = 60;  // cap of one wait (a Retry-After beyond it included)
  std::string bearer_token;      // "Authorization: Bearer <token>" when not empty
  bool binary = true;            // binary tensor extension for inputs and outputs (else JSON)
};

// The wait before retry `retry` (1, 2, ...) of a call: the server's Retry-After in seconds when
// its last answer had one (retry_after_s ≥ 0), else backoff_s × 2^(retry − 1); stretched by
// (1 + retry_jitter × u) and capped at max_retry_wait_s. `u` is a uniform number in [0, 1) (the
// client draws one per wait; a test passes its own).
[[nodiscard]] double retry_wait_seconds(const RemoteClientOptions& options, int retry,
                                        double retry_after_s, double u);

class OipClient {
 public:
  // Throws InputError for an endpoint that is not http[s]://host[:port][/prefix].
  explicit OipClient(RemoteClientOptions options);

  // GET /v2/health/ready: true on 200. Never throws for a down server (returns false).
  [[nodiscard]] bool ready() const;
  // GET /v2/models/{name}. Throws RemoteStatusError for an answer other than 200 (unknown model:
  // the server's 404 message), BackendError when no answer came.
  [[nodiscard]] oip::ModelMetadata metadata(const std::string& model) const;
  // POST /v2/models/{name}/infer. Throws RemoteStatusError for an answer other than 200,
  // BackendError when no answer came or it cannot be decoded.
  // The request is taken by value (move it in): the binary flags are set on it without copying
  // its tensors.
  [[nodiscard]] oip::InferResponse infer(const std::string& model, oip::InferRequest request) const;

  [[nodiscard]] const RemoteClientOptions& options() const { return options_; }
  // "endpoint http://127.0.0.1:8000, model 'flux_velocity'" — the prefix of every message.
  [[nodiscard]] std::string where(const std::string& model) const;

 private:
  struct Reply {
    int status = 0;
    std::string body;
    std::optional<std::size_t> json_size;
  };
  Reply send(const std::string& method, const std::string& path, const std::string& model,
             const oip::WireMessage* body) const;

  RemoteClientOptions options_;
  std::string scheme_host_port_;
  std::string prefix_;
};

}  // namespace e3d
