#pragma once
// `elevate3d serve`: the Open Inference Protocol (KServe v2 REST) server of the built-in models
// (issue 8), under the tensor contract of contract.hpp, so that the remote backend can be tested
// against it and the CPU models can run on another machine.
//
//   flux_vae_encode / flux_vae_decode   PixelCodec at the working downsample (C = 3)
//   flux_velocity                       PatchPriorVelocity built as the builtin backend builds it
//                                       (models/builtin_prior.hpp), from the request's optional
//                                       `exemplar` [B,3,He,We] and `self_exemplar` [1,3,Hs,Ws]
//                                       images (at least one is required); inputs hidden_states
//                                       [1,N,12], timestep [1], img_ids [N,3] (gives the latent
//                                       size)
//   normals                             LuminanceReliefPredictor
// There is no text model: the built-in velocity ignores the prompt, and its metadata does not
// declare text inputs, so the client never asks for one.
//
// Routes: GET /v2 (server metadata), /v2/health/live, /v2/health/ready, /v2/models/{m}[/versions/
// {v}] (metadata), /v2/models/{m}[/versions/{v}]/ready; POST /v2/models/{m}[/versions/{v}]/infer.
// Every input is validated (name declared, datatype, shape against the metadata, finite values,
// model-specific sizes); anything malformed gets 400 and {"error": ...}; an unknown model or
// route 404; a body above max_request_bytes 413 (from its Content-Length, before the body is
// read); a model failure 500. A request never takes the server down.
//
// Under load (issue 19; the HTTP side is serving/transport.hpp): at most `threads` inference calls run
// at once and at most `max_queue` more wait; beyond that a call is answered 503 with Retry-After
// at once, as is one that waited longer than request_timeout_s for a slot. Reads and writes on a
// connection give up after io_timeout_s without progress.
//
// Concurrency: requests are served by a thread pool. The models are immutable once built
// (PatchPriorVelocity's index is built in its constructor and only read by velocity()), so
// concurrent calls share them without locks; the prior cache (keyed by a hash of the exemplar
// bytes and shapes, least recently used of `prior_cache` entries kept) is guarded by a mutex.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "models/builtin_prior.hpp"
#include "models/patch_prior.hpp"
#include "serving/transport.hpp"

namespace e3d {

// What `serve` runs: the HTTP side's options (serving/transport.hpp) and the built-in models'.
struct ServeOptions : TransportOptions {
  // The built-in models (the builtin backend's defaults, backends/backend.hpp).
  int working_downsample = 1;
  std::vector<int> self_exemplar_factors = {2, 4, 8};
  PatchPriorOptions patch = builtin_patch_defaults();
  int prior_cache = 4;
  std::string bearer_token;  // when set, every request must carry "Authorization: Bearer <it>"
};

class ModelServer {
 public:
  // Throws InputError for bad options.
  explicit ModelServer(ServeOptions options);
  ~ModelServer();
  ModelServer(const ModelServer&) = delete;
  ModelServer& operator=(const ModelServer&) = delete;

  // The protocol without the network: the reply to one request (authorization: the value of its
  // Authorization header, checked when options.bearer_token is set). Never throws.
  [[nodiscard]] ServeReply handle(std::string_view method, std::string_view path,
                                  std::string_view body, std::optional<std::size_t> json_size,
                                  std::string_view authorization = {}) const;

  // Binds host:port; returns the bound port. Throws IoError when the address cannot be bound.
  int bind();
  // Serves until stop(); bind() first.
  void run();
  // Thread-safe (for a signal-watching thread); run() returns soon after.
  void stop();

  [[nodiscard]] const ServeOptions& options() const { return options_; }
  // Thread-safe.
  [[nodiscard]] ServeStats stats() const;

 private:
  struct Impl;
  ServeOptions options_;
  std::unique_ptr<Impl> impl_;
  std::unique_ptr<ServeTransport> transport_;
};

}  // namespace e3d
