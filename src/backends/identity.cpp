// The identity backend (backends/backend.hpp; issue 15): the instrument that separates the loop
// from the models. Its velocity points at the encoded image being refined (the whole model input:
// the grid [reference | view] when there is a reference), v = (x_t − x0)/σ, so every sampler run
// returns its input up to the codec's round trip (the pixel codec at downsample 1: exact to float
// rounding); its normals are the view's rendered normals, the current mesh's own. The models say
// "no change": a faithful loop given this backend returns the model it was given.

#include <utility>

#include "backends/registry.hpp"
#include "backends/target_velocity.hpp"
#include "core/error.hpp"
#include "core/image_ops.hpp"
#include "models/pixel_codec.hpp"

namespace e3d {

namespace {

class IdentityBackend final : public Backend {
 public:
  explicit IdentityBackend(const BackendConfig& config)
      : codec_(PixelCodecOptions{config.working_downsample}) {}

  const std::string& name() const override { return name_; }
  const LatentCodec& codec() const override { return codec_; }
  SamplerOptions sampler_defaults() const override { return builtin_sampler_defaults(); }

  std::unique_ptr<VelocityModel> velocity_for(const ViewContext& view) const override {
    const Image input = view.reference ? hconcat(*view.reference, view.image) : view.image;
    return std::make_unique<TargetVelocity>(codec_.encode(input));
  }

  Image predict_normals(const Image& rgb, const Image& /*foreground*/,
                        const ViewContext& view) const override {
    if (view.render == nullptr) return Image(rgb.height(), rgb.width(), 3, 0.0f);
    if (view.render->normal.height() != rgb.height() ||
        view.render->normal.width() != rgb.width()) {
      throw InputError("identity backend: the refined image is not the size of the view's render");
    }
    Image n = view.geometric_normals ? *view.geometric_normals : view.render->normal;
    // The render leaves the background 0; a predictor's background is unspecified, but a unit
    // normal there keeps every consumer's normalization well defined.
    const Image& fg = view.render->foreground;
    for (std::size_t i = 0; i < fg.data().size(); ++i) {
      if (fg.data()[i] <= 0.5f) n.data()[3 * i + 2] = 1.0f;
    }
    return n;
  }

 private:
  std::string name_ = "identity";
  PixelCodec codec_;
};

}  // namespace

std::unique_ptr<Backend> make_identity_backend(const BackendConfig& config) {
  if (config.working_downsample < 1) throw InputError("working downsample must be ≥ 1");
  return std::make_unique<IdentityBackend>(config);
}

}  // namespace e3d
