// The remote backend (backends/backend.hpp): the models served over the Open Inference Protocol
// (models/remote/remote_backend.hpp) at config.remote.client.endpoint — FLUX.1-Depth-dev and
// Marigold-E2E on a GPU worker, or the built-in models served by `elevate3d serve`. One
// connection per run: the metadata is fetched and checked once, the prompt id, the depth-control
// latent and the served prior are cached for the whole run.
//
// The exemplars and the view image (the self-exemplar source) are sent to a served velocity that
// declares them (the built-in one, which builds its prior with the server's own patch options and
// self-exemplar factors: `patch` and `self_exemplar_factors` do not travel). Sampler defaults:
// builtin_sampler_defaults() when the server says it serves the built-in models (platform
// "elevate3d_builtin"), else the paper's SamplerOptions{}. With the built-in server,
// working_downsample must equal the server's --downsample (checked).

#include <utility>

#include "backends/registry.hpp"
#include "core/error.hpp"

namespace e3d {

namespace {

class RemoteBackend final : public Backend {
 public:
  explicit RemoteBackend(const BackendConfig& config)
      : models_(config.remote), exemplars_(config.exemplars), self_(config.self_exemplars) {
    builtin_ = models_.velocity_platform() == kBuiltinPlatform;
    if (builtin_ && models_.codec().downsampling_factor() != config.working_downsample) {
      throw InputError("the built-in server at " + config.remote.client.endpoint +
                       " works at downsample " +
                       std::to_string(models_.codec().downsampling_factor()) +
                       ", this run asks for " + std::to_string(config.working_downsample) +
                       "; start `elevate3d serve` with the same --downsample");
    }
  }

  const std::string& name() const override { return name_; }
  const LatentCodec& codec() const override { return models_.codec(); }
  SamplerOptions sampler_defaults() const override {
    return builtin_ ? builtin_prior_sampler_defaults() : SamplerOptions{};
  }

  std::unique_ptr<VelocityModel> velocity_for(const ViewContext& view) const override {
    RemoteExemplars ex;
    for (const Image& e : exemplars_) {
      if (!e.empty()) ex.exemplars.push_back(e);
    }
    if (self_) ex.self_exemplar_source = view.image;
    return models_.velocity(ex);
  }

  Image predict_normals(const Image& rgb, const Image& foreground,
                        const ViewContext& /*view*/) const override {
    const NormalPredictor* n = models_.normals();
    if (n == nullptr) {
      throw InputError("the remote backend at " + models_.options().client.endpoint +
                       " has no normal predictor configured (remote.normals is empty), but "
                       "the geometry step needs one; name the served normals model or run "
                       "--texture-only");
    }
    return n->predict(rgb, foreground);
  }

  // `elevate3d serve` serves the built-in luminance relief (detail normals); a Marigold-class
  // worker returns the normals of the surface (models/remote/contract.hpp).
  NormalsKind normals_kind() const override {
    return builtin_ ? NormalsKind::kDetail : NormalsKind::kSurface;
  }
  bool takes_depth_control() const override { return models_.takes_depth_control(); }

 private:
  std::string name_ = "remote";
  RemoteModels models_;
  std::vector<Image> exemplars_;
  bool self_;
  bool builtin_ = false;
};

}  // namespace

std::unique_ptr<Backend> make_remote_backend(const BackendConfig& config) {
  if (config.working_downsample < 1) throw InputError("working downsample must be ≥ 1");
  return std::make_unique<RemoteBackend>(config);
}

}  // namespace e3d
