#pragma once
// A model backend (DESIGN.md section 8): the latent codec, the velocity model and the normal
// predictor of a run, with the sampler defaults that suit them. One Backend is built from the
// configuration when a run starts (backends/registry.hpp) and passed through the loop; nothing
// outside src/backends/ knows which one it holds (no code branches on a backend's name).
//
// Per view, the caller describes the view in a ViewContext: the image the sampler refines, the
// grid's reference half and, for a view of a mesh, its camera and G-buffer. velocity_for() returns
// the velocity model for that view (the built-in prior is built from the view's own image; the
// identity and reference backends point at a target that depends on the view) and
// predict_normals() the view-space normals of the refined image. The codec, the connection of a
// served backend, its caches and the reference model's renderer live as long as the Backend.
//
// The backends (registry.cpp lists them):
//   builtin    no weights, CPU: pixel-space codec, the exact posterior mean of a patch prior
//              (models/patch_prior.hpp; exemplars + the view image's self-exemplars), luminance
//              relief normals (models/luminance_relief.hpp). Ignores depth control.
//   remote     the models served over the Open Inference Protocol (models/remote/): FLUX.1-
//              Depth-dev and Marigold-E2E on a GPU worker, or `elevate3d serve`.
//   identity   the instrument of issue 15: velocity v = (x_t − x0)/σ toward the encoded image
//              being refined (so every sampler run returns its input), normals = the view's
//              rendered normals. A faithful loop given it returns the model it was given.
//   reference  the oracle of issue 15: velocity toward the reference (HQ) model's render from the
//              same camera, normals = its rendered view normals; the best any model could do.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/camera.hpp"
#include "core/image.hpp"
#include "core/mesh.hpp"
#include "diffusion/sampler.hpp"
#include "models/builtin_prior.hpp"
#include "models/latent_codec.hpp"
#include "models/luminance_relief.hpp"
#include "models/remote/remote_backend.hpp"
#include "models/velocity_model.hpp"
#include "render/gbuffer.hpp"

namespace e3d {

struct ViewContext {
  // The image the sampler refines: H×W×3 in [0, 1] (a view's render over white, or a 2D image).
  Image image;
  // The two-view grid's left half (the first refined view), H×W×3, when the sampler gets one.
  std::optional<Image> reference;
  // For a view of a mesh (refine): its camera, in the refined model's unit frame, and the current
  // mesh's G-buffer at that camera (not owned; must outlive the calls). Absent for a 2D image
  // (enhance); the backends that need a view (reference) refuse without one (InputError).
  std::optional<Camera> camera;
  const GBuffer* render = nullptr;
  // The current mesh's geometric (face) normals at that view (render/gbuffer.hpp
  // face_normal_image), when the loop measures changes against them (the displacement fusion);
  // the identity backend returns them, so that it asks for no change.
  const Image* geometric_normals = nullptr;
};

// Everything any backend is built from; each reads its part.
struct BackendConfig {
  // builtin: exemplar images, H×W×3 (1 or 4 channels are converted) in [0, 1], any size.
  std::vector<Image> exemplars;
  // builtin: the view image's downscales by self_exemplar_factors join the prior.
  bool self_exemplars = true;
  std::vector<int> self_exemplar_factors = {2, 4, 8};
  PatchPriorOptions patch = builtin_patch_defaults();
  // builtin: the pixel codec's working resolution = image size / working_downsample; for remote
  // with `elevate3d serve`, the server's --downsample (checked).
  int working_downsample = 1;
  LuminanceReliefOptions relief;  // builtin normals
  RemoteOptions remote;           // remote: endpoint, model names, timeouts, retries, token
  // reference: the high-quality model, already placed in the frame of the mesh being refined
  // (the caller applies the input's normalization to it, so a degraded copy and its source line
  // up). Must have faces.
  std::shared_ptr<const Mesh> reference_mesh;
};

// What predict_normals returns. kSurface: the normals of the surface the image shows (a learned
// estimator such as Marigold, the reference and identity backends): "no change" is the current
// mesh's own normals. kDetail: relief around the flat normal (0, 0, 1) to be added to the mesh's
// surface (the built-in luminance relief): "no change" is (0, 0, 1).
enum class NormalsKind { kSurface, kDetail };

class Backend {
 public:
  virtual ~Backend() = default;

  // The registry name ("builtin", "remote", ...), for logs and reports only.
  [[nodiscard]] virtual const std::string& name() const = 0;
  [[nodiscard]] virtual const LatentCodec& codec() const = 0;
  // The sampler options that suit the models (the caller sets seed and overrides).
  [[nodiscard]] virtual SamplerOptions sampler_defaults() const = 0;
  // The velocity model for one view. Throws InputError for a context the backend cannot use,
  // BackendError when a served model fails.
  [[nodiscard]] virtual std::unique_ptr<VelocityModel> velocity_for(
      const ViewContext& view) const = 0;
  // View-space normals (H×W×3, x right, y up, z toward the camera, unit; DESIGN.md section 2) of
  // the refined image `rgb` (H×W×3 in [0, 1]) of `view` with its foreground (H×W×1, > 0.5 is the
  // object). Background pixels are unspecified. Same throws.
  [[nodiscard]] virtual Image predict_normals(const Image& rgb, const Image& foreground,
                                              const ViewContext& view) const = 0;
  // What the normals above describe (see NormalsKind).
  [[nodiscard]] virtual NormalsKind normals_kind() const { return NormalsKind::kSurface; }
  // Whether the velocity model needs the depth-control image (Conditioning::depth).
  [[nodiscard]] virtual bool takes_depth_control() const { return false; }
};

}  // namespace e3d
