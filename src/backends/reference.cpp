// The reference backend (backends/backend.hpp; issue 15): the oracle. Its velocity points at the
// reference (high-quality) model's render from the view's camera — the right half of the grid;
// the left half at the grid's own reference image, which the sampler resets every step anyway —
// and its normals are the reference's rendered view normals. The reference mesh arrives in the
// frame of the mesh being refined (BackendConfig::reference_mesh), so a degraded copy and its
// source line up pixel for pixel. This is the best any model could do: what the loop delivers of
// it is the loop's transfer efficiency.

#include <mutex>
#include <utility>

#include "backends/registry.hpp"
#include "backends/target_velocity.hpp"
#include "core/error.hpp"
#include "core/image_ops.hpp"
#include "models/pixel_codec.hpp"

namespace e3d {

namespace {

bool same_camera(const Camera& a, const Camera& b) {
  return a.yaw_deg == b.yaw_deg && a.pitch_deg == b.pitch_deg && a.distance == b.distance &&
         a.half_extent == b.half_extent && a.width == b.width && a.height == b.height;
}

class ReferenceBackend final : public Backend {
 public:
  explicit ReferenceBackend(const BackendConfig& config)
      : codec_(PixelCodecOptions{config.working_downsample}), renderer_(*config.reference_mesh) {}

  const std::string& name() const override { return name_; }
  const LatentCodec& codec() const override { return codec_; }
  SamplerOptions sampler_defaults() const override { return builtin_sampler_defaults(); }

  std::unique_ptr<VelocityModel> velocity_for(const ViewContext& view) const override {
    const GBuffer& g = reference_render(view);
    const Image target = over_white(g.color);
    const Image input = view.reference ? hconcat(*view.reference, target) : target;
    return std::make_unique<TargetVelocity>(codec_.encode(input));
  }

  Image predict_normals(const Image& rgb, const Image& /*foreground*/,
                        const ViewContext& view) const override {
    const GBuffer& g = reference_render(view);
    if (g.normal.height() != rgb.height() || g.normal.width() != rgb.width()) {
      throw InputError("reference backend: the refined image is not the size of the view");
    }
    Image n = g.normal;
    for (std::size_t i = 0; i < g.foreground.data().size(); ++i) {
      if (g.foreground.data()[i] <= 0.5f) n.data()[3 * i + 2] = 1.0f;  // background: facing
    }
    return n;
  }

 private:
  // The reference's G-buffer at the view's camera, supersampled like the loop's renders; the last
  // one is kept (a view asks for the velocity, then for the normals).
  const GBuffer& reference_render(const ViewContext& view) const {
    if (!view.camera) {
      throw InputError(
          "the reference backend refines views of a model (refine, benchmark); it has no target "
          "for a 2D image");
    }
    std::lock_guard lock(mutex_);
    if (!last_ || !same_camera(last_->camera, *view.camera)) {
      RenderOptions ro;
      ro.supersample = true;
      last_ = renderer_.render(*view.camera, ro);
    }
    return *last_;
  }

  std::string name_ = "reference";
  PixelCodec codec_;
  MeshRenderer renderer_;
  mutable std::mutex mutex_;
  mutable std::optional<GBuffer> last_;
};

}  // namespace

std::unique_ptr<Backend> make_reference_backend(const BackendConfig& config) {
  if (config.working_downsample < 1) throw InputError("working downsample must be ≥ 1");
  if (!config.reference_mesh || config.reference_mesh->faces.empty()) {
    throw InputError(
        "the reference backend needs the reference (high-quality) model: --reference HQ_MODEL "
        "(run.reference)");
  }
  return std::make_unique<ReferenceBackend>(config);
}

}  // namespace e3d
