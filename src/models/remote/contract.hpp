#pragma once
// The tensor contract of the served models (issue 8), in one place: the names, datatypes and
// shapes of every model's inputs and outputs, shared by the C++ client (remote_backend.hpp), the
// C++ server of the built-in models (server.hpp) and the Python GPU worker (deploy/flux-worker).
// Tensors are NCHW like diffusers. Names are the defaults (RemoteModelNames changes them).
//
//   flux_vae_encode   in  image   FP32 [1,3,H,W] in [−1,1]
//                     out latent  FP32 [1,C,H/f,W/f] in diffusion space: (z − 0.1159)·0.3611 for
//                                 FLUX's VAE (the worker applies it; C = 16, f = 8). The built-in
//                                 PixelCodec: C = 3, f = its working downsample.
//   flux_vae_decode   in  latent  FP32 [1,C,h,w] (diffusion space) → out image FP32 [1,3,H,W]
//                                 in [−1,1].
//   flux_text_encode  in  prompt  BYTES [1] → out prompt_embeds FP32 [1,L,D] (T5; FLUX L = 512,
//                                 D = 4096) and pooled_prompt_embeds FP32 [1,P] (CLIP; P = 768);
//                                 optionally prompt_id BYTES [1]: the worker keeps the two
//                                 embeddings under that id for its velocity model (issue 14).
//   flux_velocity     in  hidden_states          FP32 [1,N,K]: the latent 2×2-packed into
//                                 N = (h/2)(w/2) tokens of 4C values (pack_latent below); for
//                                 FLUX.1-Depth-dev the packed control latent (the depth image
//                                 encoded by flux_vae_encode) follows on the last axis, K = 8C;
//                                 else K = 4C.
//                         timestep               FP32 [1] = σ ∈ (0,1] (×1000 inside the model)
//                         guidance               FP32 [1] (authors: 10)
//                         encoder_hidden_states  FP32 [1,L,D]
//                         pooled_projections     FP32 [1,P]
//                         prompt_id (optional)   BYTES [1]: instead of the two embeddings (and
//                                 txt_ids), the id flux_text_encode returned; a worker that no
//                                 longer holds it answers HTTP 410 (kPromptNotCachedStatus), and
//                                 the client encodes the prompt again
//                         img_ids                FP32 [N,3] = (0, i, j) per token (image_ids)
//                         txt_ids                FP32 [L,3] zeros
//                         exemplar (builtin, optional)      FP32 [B,3,He,We] in [0,1]: images
//                                 whose patches form the prior
//                         self_exemplar (builtin, optional) FP32 [1,3,Hs,Ws] in [0,1]: an image
//                                 whose ½, ¼, ⅛ downscales join the prior (registry.hpp)
//                     out velocity FP32 [1,N,4C], v = ε − x0 (velocity_model.hpp's convention).
//   normals           in  image FP32 [1,3,H,W] RGB in [0,1], foreground FP32 [1,1,H,W] (0/1)
//                     out normals FP32 [1,3,H,W], unit view-space normals (x right, y up, z toward
//                                 the camera; DESIGN.md section 2), background unspecified.
//
// The client sends a velocity input only when the model's metadata declares it; an input it
// declares as required that the client cannot produce is reported before the first call.
// Extension in the metadata (optional): "parameters": {"downsampling_factor": f} on codec models.

#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "core/image.hpp"
#include "models/latent.hpp"
#include "serving/protocol.hpp"

namespace e3d {

struct RemoteModelNames {
  std::string vae_encode = "flux_vae_encode";
  std::string vae_decode = "flux_vae_decode";
  std::string text_encode = "flux_text_encode";
  std::string velocity = "flux_velocity";
  std::string normals = "normals";
};

// FLUX's VAE latent normalisation (diffusers' AutoencoderKL config of FLUX.1: scaling_factor
// 0.3611, shift_factor 0.1159): diffusion latent = (z − shift) · scale.
inline constexpr double kFluxVaeScale = 0.3611;
inline constexpr double kFluxVaeShift = 0.1159;
// The platform string the built-in server (`elevate3d serve`) publishes in every model's
// metadata; a client seeing it uses the built-in backend's sampler defaults.
inline constexpr const char* kBuiltinPlatform = "elevate3d_builtin";

// Guidance the authors pass to FLUX.1-Depth-dev.
inline constexpr double kFluxGuidance = 10.0;

// The contract's tensor names.
namespace contract {
inline constexpr const char* kImage = "image";
inline constexpr const char* kLatent = "latent";
inline constexpr const char* kPrompt = "prompt";
inline constexpr const char* kPromptEmbeds = "prompt_embeds";
inline constexpr const char* kPooledEmbeds = "pooled_prompt_embeds";
inline constexpr const char* kHiddenStates = "hidden_states";
inline constexpr const char* kTimestep = "timestep";
inline constexpr const char* kGuidance = "guidance";
inline constexpr const char* kEncoderHiddenStates = "encoder_hidden_states";
inline constexpr const char* kPooledProjections = "pooled_projections";
inline constexpr const char* kImgIds = "img_ids";
inline constexpr const char* kTxtIds = "txt_ids";
inline constexpr const char* kExemplar = "exemplar";
inline constexpr const char* kSelfExemplar = "self_exemplar";
inline constexpr const char* kVelocity = "velocity";
inline constexpr const char* kForeground = "foreground";
inline constexpr const char* kNormals = "normals";
inline constexpr const char* kPromptId = "prompt_id";
// The HTTP status of a velocity call naming a prompt id the worker does not hold (evicted from
// its cache, or never encoded there).
inline constexpr int kPromptNotCachedStatus = 410;
}  // namespace contract

// The roles of the five models.
enum class ModelRole { vae_encode, vae_decode, text_encode, velocity, normals };

// The contract's declared inputs and outputs of a role (−1 = variable; C, L, D, P, K variable),
// as the built-in server publishes them (the velocity with its optional exemplar inputs).
[[nodiscard]] std::vector<oip::TensorMetadata> contract_inputs(ModelRole role);
[[nodiscard]] std::vector<oip::TensorMetadata> contract_outputs(ModelRole role);

// Checks a served model's metadata against the contract of `role`: every output the client reads
// is declared with the contract's datatype and rank, and every input the model requires is one
// the client knows, with the contract's datatype and rank. Throws BackendError naming `where`
// (endpoint and model), the tensor and the mismatch.
void check_metadata(const oip::ModelMetadata& metadata, ModelRole role, const std::string& where);

// Layout helpers. Images are H×W×C interleaved (e3d::Image); NCHW is [1,C,H,W] planar.
// value_nchw = value · scale + offset (image_to_nchw) and its inverse (nchw_to_image).
[[nodiscard]] std::vector<float> image_to_nchw(const Image& image, float scale = 1.0f,
                                               float offset = 0.0f);
// Throws InputError when data.size() ≠ c·h·w or c ∉ {1, 3, 4}.
[[nodiscard]] Image nchw_to_image(std::span<const float> data, int height, int width, int channels,
                                  float scale = 1.0f, float offset = 0.0f);
[[nodiscard]] std::vector<float> latent_to_nchw(const Latent& latent);
[[nodiscard]] Latent nchw_to_latent(std::span<const float> data, int height, int width,
                                    int channels);

// FLUX's 2×2 packing (diffusers' FluxPipeline._pack_latents): token (i, j), i < h/2, j < w/2, is
// row i·(w/2) + j and holds the 4C values of latent rows 2i, 2i+1 and columns 2j, 2j+1 in the
// order c-major, then dy, then dx: element c·4 + dy·2 + dx. Returns N × 4C row-major values.
// Throws InputError when h or w is odd.
[[nodiscard]] std::vector<float> pack_latent(const Latent& latent);
// The inverse: N × 4C values back to an h×w×C latent. Throws InputError on a size mismatch.
[[nodiscard]] Latent unpack_latent(std::span<const float> tokens, int height, int width,
                                   int channels);

// img_ids for a packed h×w latent: N × 3 values, token (i, j) → (0, i, j) (diffusers'
// _prepare_latent_image_ids).
[[nodiscard]] std::vector<float> image_ids(int height, int width);
// txt_ids: L × 3 zeros.
[[nodiscard]] std::vector<float> text_ids(int length);
// The latent height and width that image_ids(h, w) describes: h = 2·(max i + 1), w = 2·(max j + 1).
// Throws InputError when the ids are not such a grid.
[[nodiscard]] std::pair<int, int> latent_size_from_ids(std::span<const float> ids,
                                                       std::size_t tokens);

// FLUX VAE scaling (contract: applied by the worker): (z − shift) · scale and its inverse.
[[nodiscard]] float vae_to_diffusion(float z);
[[nodiscard]] float diffusion_to_vae(float z);

// The depth control image of FLUX.1-Depth-dev from a disparity image (H×W×1 in [0, 1], background
// 0; DESIGN.md section 5): replicated to 3 channels, in [0, 1] (encode it like any image).
[[nodiscard]] Image depth_control_image(const Image& disparity);

}  // namespace e3d
