// The builtin backend (backends/backend.hpp): no weights, CPU only.
//   codec     PixelCodec (the image itself in [−1, 1]) at 1/working_downsample resolution;
//   velocity  PatchPriorVelocity, the exact posterior mean of the empirical 7×7 patch
//             distribution of the exemplars (models/patch_prior.hpp; a real diffusion denoiser of
//             a smoothed empirical prior, not a learned model and not a filter), built per view
//             from the user's exemplars (encoded once) and the view image's self-exemplars (its
//             ½, ¼, ⅛ downscales, whose patches are sharper versions of its own structures);
//   normals   LuminanceReliefPredictor (models/luminance_relief.hpp): band-pass luminance read as
//             relief, a heuristic stand-in for a learned predictor;
//   defaults  builtin_prior_sampler_defaults() (registry.hpp).

#include <utility>

#include "backends/registry.hpp"
#include "core/error.hpp"
#include "models/pixel_codec.hpp"

namespace e3d {

namespace {

class BuiltinBackend final : public Backend {
 public:
  explicit BuiltinBackend(const BackendConfig& config)
      : codec_(PixelCodecOptions{config.working_downsample}),
        exemplars_(encode_exemplars(codec_, config.exemplars)),
        self_exemplars_(config.self_exemplars),
        factors_(config.self_exemplar_factors),
        patch_(config.patch),
        relief_(config.relief) {
    if (exemplars_.empty() && !self_exemplars_) {
      throw InputError(
          "the builtin backend needs exemplar images or self-exemplars (the image being "
          "refined)");
    }
  }

  const std::string& name() const override { return name_; }
  const LatentCodec& codec() const override { return codec_; }
  SamplerOptions sampler_defaults() const override { return builtin_prior_sampler_defaults(); }

  std::unique_ptr<VelocityModel> velocity_for(const ViewContext& view) const override {
    std::optional<Image> self;
    if (self_exemplars_) self = view.image;
    return make_builtin_prior(codec_, exemplars_, self, factors_, patch_);
  }

  Image predict_normals(const Image& rgb, const Image& foreground,
                        const ViewContext& /*view*/) const override {
    return relief_.predict(rgb, foreground);
  }
  // Luminance relief is detail around (0, 0, 1) (models/luminance_relief.hpp).
  NormalsKind normals_kind() const override { return NormalsKind::kDetail; }

 private:
  std::string name_ = "builtin";
  PixelCodec codec_;
  std::vector<Latent> exemplars_;
  bool self_exemplars_;
  std::vector<int> factors_;
  PatchPriorOptions patch_;
  LuminanceReliefPredictor relief_;
};

}  // namespace

std::unique_ptr<Backend> make_builtin_backend(const BackendConfig& config) {
  if (config.working_downsample < 1) throw InputError("working downsample must be ≥ 1");
  return std::make_unique<BuiltinBackend>(config);
}

}  // namespace e3d
