#pragma once
// The served models (issue 8): a LatentCodec, VelocityModel and NormalPredictor that call models
// served over the Open Inference Protocol (client.hpp) under the tensor contract of contract.hpp —
// FLUX.1-Depth-dev and Marigold-E2E on a GPU worker, or the built-in models served by
// `elevate3d serve` (server.hpp). The sampler stays in this process and calls the velocity model
// once per step. backends/ wraps this as the "remote" backend.
//
// RemoteModels is one connection for a whole run: construction fetches every model's metadata and
// checks it against the contract, so a wrong server fails before any work (BackendError naming
// the endpoint, model and mismatch); the caches below live as long as it does and are shared by
// every velocity model it makes.
//
// Velocity call (contract.hpp, flux_velocity): the latent is 2×2-packed; when the model's
// hidden_states declare K = 8C (FLUX.1-Depth-dev) the conditioning depth is turned into the
// control image (disparity replicated to RGB), encoded with the remote codec (once per depth
// image: cached by content) and its packed latent appended per token; such a model refuses a call
// without a depth image (InputError). A model with K = 4C or −1 gets no control.
// Text: only when the velocity declares encoder_hidden_states. When it also declares prompt_id
// and the text model returns one, the prompt is encoded once and every call names it by id
// (the embeddings, 8 MiB for FLUX, stay on the worker); a worker that answers 410 (it no longer
// holds the id) gets the prompt encoded again, transparently, and when it still does not know the
// id (a text model on another worker) the embeddings are sent with every call, as before.
// guidance, img_ids and txt_ids are sent when declared. The exemplar images (built-in served
// velocity) are sent when declared: the server caches the prior it builds from them by content.
//
// Answers are checked: every output the client reads must be FP32 (FP16 accepted and converted)
// of the expected shape and finite, else BackendError naming the endpoint, model and problem.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/image.hpp"
#include "models/latent_codec.hpp"
#include "models/normal_predictor.hpp"
#include "serving/client.hpp"
#include "models/remote/contract.hpp"
#include "models/velocity_model.hpp"

namespace e3d {

struct RemoteOptions {
  RemoteClientOptions client;
  RemoteModelNames names;  // an empty normals name: no normal predictor
  double guidance = kFluxGuidance;
  // Codec factor when the encode model's metadata does not state one (FLUX's VAE: 8).
  int default_downsample = 8;
  // Send the prompt embeddings with every velocity call even when the worker takes a prompt id
  // (the protocol before issue 14; for measurements).
  bool inline_prompt_embeddings = false;
};

// What the served velocity's prior is built from, for models that declare `exemplar` /
// `self_exemplar` (the built-in one); ignored by the others.
struct RemoteExemplars {
  std::vector<Image> exemplars;               // all of one size (contract: [B,3,He,We])
  std::optional<Image> self_exemplar_source;  // its downscales join the prior server-side
};

// Counters of the calls a RemoteModels made (for `doctor`, the benches and the tests).
struct RemoteCallStats {
  std::int64_t velocity_calls = 0;
  std::int64_t text_calls = 0;
  std::int64_t prompt_reencodes = 0;    // 410 answers handled by encoding the prompt again
  std::int64_t request_bytes_last = 0;  // body size of the last velocity request
};

class RemoteModels {
 public:
  // Connects, checks the metadata of every model used. Throws InputError for bad options;
  // BackendError when the server is down, a model is missing or breaks the contract.
  explicit RemoteModels(const RemoteOptions& options);
  ~RemoteModels();
  RemoteModels(const RemoteModels&) = delete;
  RemoteModels& operator=(const RemoteModels&) = delete;

  [[nodiscard]] const LatentCodec& codec() const;
  // A velocity model for one image (the exemplars of a built-in served velocity); cheap: it shares
  // this connection and its caches. Throws InputError for exemplars of different sizes when the
  // velocity declares `exemplar`.
  [[nodiscard]] std::unique_ptr<VelocityModel> velocity(const RemoteExemplars& exemplars) const;
  // Null when options.names.normals is empty.
  [[nodiscard]] const NormalPredictor* normals() const;

  // The velocity model's metadata "platform" (kBuiltinPlatform for `elevate3d serve`).
  [[nodiscard]] const std::string& velocity_platform() const;
  // The velocity takes a depth-control latent (K = 8C: FLUX.1-Depth-dev).
  [[nodiscard]] bool takes_depth_control() const;
  // The velocity call names the prompt by id (the worker keeps the embeddings).
  [[nodiscard]] bool uses_prompt_id() const;
  // The checked metadata of a role's model; null for a role not used (text, normals).
  [[nodiscard]] const oip::ModelMetadata* metadata(ModelRole role) const;
  [[nodiscard]] const OipClient& client() const;
  [[nodiscard]] const RemoteOptions& options() const;
  [[nodiscard]] RemoteCallStats stats() const;

  struct Session;  // the connection, metadata and caches (remote_backend.cpp)

 private:
  std::shared_ptr<Session> s_;
  std::unique_ptr<LatentCodec> codec_;
  std::unique_ptr<NormalPredictor> normals_;
};

}  // namespace e3d
