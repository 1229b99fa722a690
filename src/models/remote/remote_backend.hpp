#pragma once
// The "remote" model backend (issue 8): a LatentCodec, a VelocityModel and a NormalPredictor that
// call models served over the Open Inference Protocol (client.hpp) under the tensor contract of
// contract.hpp — FLUX.1-Depth-dev and Marigold-E2E on a GPU worker, or the built-in models
// served by `elevate3d serve` (server.hpp). The sampler stays in this process and calls the
// velocity model once per step.
//
// Construction fetches every model's metadata and checks it against the contract, so a wrong
// server fails before any work (BackendError naming the endpoint, model and mismatch).
//
// Velocity call (contract.hpp, flux_velocity): the latent is 2×2-packed; when the model's
// hidden_states declare K = 8C (FLUX.1-Depth-dev) the conditioning depth is turned into the
// control image (disparity replicated to RGB), encoded with the remote codec (once per depth
// image: cached by content) and its packed latent appended per token; a model with K = 4C or −1
// gets no control. The prompt is encoded with the text model once per distinct prompt, only when
// the velocity model declares encoder_hidden_states. guidance, img_ids and txt_ids are sent when
// declared. The exemplar images (built-in served velocity) are sent when declared: the server
// caches the prior it builds from them by content, so that repeating them every step is cheap.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/image.hpp"
#include "models/latent_codec.hpp"
#include "models/normal_predictor.hpp"
#include "models/remote/client.hpp"
#include "models/remote/contract.hpp"
#include "models/velocity_model.hpp"

namespace e3d {

struct RemoteOptions {
  RemoteClientOptions client;
  RemoteModelNames names;  // an empty normals name: no normal predictor
  double guidance = kFluxGuidance;
  // Codec factor when the encode model's metadata does not state one (FLUX's VAE: 8).
  int default_downsample = 8;
};

// What the served velocity's prior is built from, for models that declare `exemplar` /
// `self_exemplar` (the built-in one); ignored by the others.
struct RemoteExemplars {
  std::vector<Image> exemplars;               // all of one size (contract: [B,3,He,We])
  std::optional<Image> self_exemplar_source;  // its downscales join the prior server-side
};

struct RemoteParts {
  std::unique_ptr<LatentCodec> codec;
  std::unique_ptr<VelocityModel> velocity;
  std::unique_ptr<NormalPredictor> normals;  // null when options.names.normals is empty
  std::string velocity_platform;             // the velocity model's metadata "platform"
};

// Connects, checks the metadata of every model used, and returns the three models. Throws
// InputError for bad options or exemplars of different sizes when the velocity declares
// `exemplar`; BackendError when the server is down, a model is missing or breaks the contract.
[[nodiscard]] RemoteParts make_remote_parts(const RemoteOptions& options,
                                            const RemoteExemplars& exemplars);

}  // namespace e3d
