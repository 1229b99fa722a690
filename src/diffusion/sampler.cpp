#include "diffusion/sampler.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"
#include "core/image_ops.hpp"
#include "diffusion/frequency_filter.hpp"
#include "diffusion/schedule.hpp"

namespace e3d {

namespace {

// Standard normals by Box–Muller from 53-bit uniforms: reproducible across standard libraries.
class NormalSource {
 public:
  explicit NormalSource(std::uint64_t seed) : engine_(seed) {}

  Latent draw(int height, int width, int channels) {
    Latent out(height, width, channels);
    auto d = out.data();
    std::size_t i = 0;
    while (i < d.size()) {
      const double u1 = (static_cast<double>(engine_() >> 11) + 1.0) * 0x1.0p-53;  // (0, 1]
      const double u2 = static_cast<double>(engine_() >> 11) * 0x1.0p-53;          // [0, 1)
      const double r = std::sqrt(-2.0 * std::log(u1));
      const double a = 2.0 * std::numbers::pi * u2;
      d[i++] = static_cast<float>(r * std::cos(a));
      if (i < d.size()) d[i++] = static_cast<float>(r * std::sin(a));
    }
    return out;
  }

 private:
  std::mt19937_64 engine_;
};

std::string size_text(const Image& im) {
  return std::to_string(im.width()) + "x" + std::to_string(im.height()) + "x" +
         std::to_string(im.channels());
}

void require_size(const Image& im, const Image& like, int channels, const char* what) {
  if (im.height() != like.height() || im.width() != like.width() || im.channels() != channels) {
    throw InputError(std::string(what) + " is " + size_text(im) + "; it must be " +
                     std::to_string(like.width()) + "x" + std::to_string(like.height()) + "x" +
                     std::to_string(channels) + " to match the image");
  }
}

// The refinement mask over the model's input, area-resized to the latent, values in [0, 1].
Latent mask_to_latent(const Image& mask, int height, int width) {
  cv::Mat small;
  cv::resize(to_mat(mask), small, cv::Size(width, height), 0, 0, cv::INTER_AREA);
  Latent out = latent_from_image(from_mat(small));
  for (float& v : out.data()) v = std::isfinite(v) ? std::clamp(v, 0.0f, 1.0f) : 0.0f;
  return out;
}

void validate(const LatentCodec& codec, const SamplerInput& in, const SamplerOptions& o) {
  if (o.steps < 1) throw InputError("steps must be at least 1, got " + std::to_string(o.steps));
  if (!(o.strength > 0.0 && o.strength <= 1.0)) {
    throw InputError("strength must be in (0, 1], got " + std::to_string(o.strength));
  }
  if (!(o.filter_sigma > 0.0)) {
    throw InputError("filter sigma must be positive, got " + std::to_string(o.filter_sigma));
  }
  if (!(o.color_fix_sigma >= 0.0) || !std::isfinite(o.color_fix_sigma)) {
    throw InputError("colour-fix sigma must be 0 (off) or positive, got " +
                     std::to_string(o.color_fix_sigma));
  }
  if (o.filter_reference_height < 1) throw InputError("filter reference height must be positive");
  if (in.image.empty() || in.image.channels() != 3) {
    throw InputError("the image to refine must be H×W×3 RGB, got " + size_text(in.image));
  }
  const int f = codec.downsampling_factor();
  if (in.image.height() % f != 0 || in.image.width() % f != 0) {
    throw InputError("image size " + std::to_string(in.image.width()) + "x" +
                     std::to_string(in.image.height()) +
                     " is not a multiple of the codec's downsampling factor " + std::to_string(f));
  }
  if (in.mask) require_size(*in.mask, in.image, 1, "the mask");
  if (in.reference) require_size(*in.reference, in.image, 3, "the reference view");
  if (in.depth) require_size(*in.depth, in.image, 1, "the depth image");
  if (in.reference_depth) {
    if (!in.reference) throw InputError("a reference depth was given without a reference view");
    require_size(*in.reference_depth, in.image, 1, "the reference depth image");
  }
  if (in.reference && in.depth.has_value() != in.reference_depth.has_value()) {
    throw InputError("with a reference view, give depth for both views or for neither");
  }
}

}  // namespace

std::string_view method_name(SamplingMethod method) {
  switch (method) {
    case SamplingMethod::sdedit:
      return "sdedit";
    case SamplingMethod::hfs:
      return "hfs";
    case SamplingMethod::nc_sdedit:
      return "nc-sdedit";
  }
  return "unknown";
}

SamplingMethod parse_method(std::string_view name) {
  if (name == "sdedit") return SamplingMethod::sdedit;
  if (name == "hfs" || name == "hfs-sdedit") return SamplingMethod::hfs;
  if (name == "nc-sdedit" || name == "nc_sdedit") return SamplingMethod::nc_sdedit;
  throw InputError("unknown sampling method '" + std::string(name) +
                   "'; use hfs, sdedit or nc-sdedit");
}

int swap_until_for_share(int steps, double strength, double share) {
  const int start = start_index(steps, strength);
  const int swaps = static_cast<int>(std::lround(share * (steps - start)));
  return steps - (start + swaps);
}

namespace {

// The grid's reference half (columns < left_w) of v ← (z − z_ref)/σ: the exact velocity toward
// the known reference (header).
void reference_velocity(const Latent& z, const Latent& z_ref, double sigma, int left_w, Latent& v) {
  const double inv = 1.0 / sigma;
  for (int y = 0; y < z.height(); ++y) {
    for (int x = 0; x < left_w; ++x) {
      const float* a = z.pixel(y, x);
      const float* b = z_ref.pixel(y, x);
      float* o = v.pixel(y, x);
      for (int k = 0; k < z.channels(); ++k) {
        o[k] = static_cast<float>((static_cast<double>(a[k]) - static_cast<double>(b[k])) * inv);
      }
    }
  }
}

// The colour fix (SamplerOptions::color_fix_sigma): z ← G_σ * z_ref + (δ − G_σ) * z, the low
// frequencies of the noise-free reference under the sampled high frequencies. It is NC-SDEdit's
// swap taken once at σ = 0; as a last step it is the colour correction of diffusion super-
// resolution (StableSR, Wang et al. 2023, there with a wavelet split rather than a Gaussian).
Latent restore_low_frequencies(const Latent& z, const Latent& z_ref, double sigma) {
  const GaussianFilter filter(z.height(), z.width(), z.channels(), sigma);
  return filter.lowpass(z_ref) + filter.highpass(z);
}

}  // namespace

SampleResult sample(const LatentCodec& codec, const VelocityModel& model, const SamplerInput& input,
                    const SamplerOptions& options, const StepCallback& on_step) {
  validate(codec, input, options);
  const bool grid = input.reference.has_value();
  const int view_w = input.image.width();

  // The model's input: the view, or the grid [reference | view].
  const Image model_image = grid ? hconcat(*input.reference, input.image) : input.image;
  Conditioning cond;
  cond.prompt = input.prompt;
  cond.layout.columns = grid ? 2 : 1;
  if (input.depth) cond.depth = grid ? hconcat(*input.reference_depth, *input.depth) : *input.depth;

  const Latent z_ref = codec.encode(model_image);
  const int lh = z_ref.height();
  const int lw = z_ref.width();
  const int lc = z_ref.channels();
  const int left_w = grid ? lw / 2 : 0;

  std::optional<Latent> mask;
  if (input.mask) {
    // The reference half is reset every step anyway; the mask covers the view only.
    const Image m =
        grid ? hconcat(Image(input.image.height(), view_w, 1, 0.0f), *input.mask) : *input.mask;
    mask = mask_to_latent(m, lh, lw);
  }

  const FluxSchedule schedule(model_image.height(), model_image.width(),
                              {.steps = options.steps, .time_shift = options.time_shift});
  const int n = schedule.steps();
  const int start = start_index(n, options.strength);
  const int swap_limit = n - options.swap_until;  // swap after step i iff i < N − t_stop
  const bool swapping = options.method != SamplingMethod::sdedit && start < swap_limit;
  std::optional<GaussianFilter> filter;
  if (swapping) {
    // σ follows the height of one view's latent, which the grid does not change.
    filter.emplace(
        lh, lw, lc,
        scale_sigma_to_latent(options.filter_sigma, lh, options.filter_reference_height));
  }

  NormalSource noise(options.seed);
  const Latent eps0 = noise.draw(lh, lw, lc);
  Latent z = noised(z_ref, eps0, schedule.sigma(start));

  SampleResult result;
  Latent x0_hat;
  for (int i = start; i < n; ++i) {
    const double sigma = schedule.sigma(i);
    const double sigma_next = schedule.sigma(i + 1);
    Latent v = model.velocity(z, sigma, cond);
    if (!same_shape(v, z)) {
      throw BackendError("the velocity model returned a " + std::to_string(v.height()) + "x" +
                         std::to_string(v.width()) + "x" + std::to_string(v.channels()) +
                         " latent for a " + std::to_string(lh) + "x" + std::to_string(lw) + "x" +
                         std::to_string(lc) + " input");
    }
    if (grid) reference_velocity(z, z_ref, sigma, left_w, v);
    x0_hat = z;
    axpy(-sigma, v, x0_hat);
    axpy(sigma_next - sigma, v, z);  // Euler step of the rectified-flow ODE

    const bool swap_now = swapping && i < swap_limit;
    const bool blend_now = mask.has_value() && i <= options.blend_until_step;
    if (swap_now || blend_now || grid) {
      const Latent eps = options.fresh_noise ? noise.draw(lh, lw, lc) : eps0;
      const Latent z_tilde = noised(z_ref, eps, sigma_next);
      if (swap_now && options.method == SamplingMethod::hfs) {
        z = filter->lowpass(z) + filter->highpass(z_tilde);  // paper eq. 2
      } else if (swap_now) {
        z = filter->lowpass(z_tilde) + filter->highpass(z);  // NC-SDEdit
      }
      if (blend_now) z = masked_blend(*mask, z, z_tilde);  // paper eq. 4
      if (grid) paste_columns(crop_columns(z_tilde, 0, left_w), 0, z);
    }
    ++result.steps_run;

    if (on_step && !on_step(StepInfo{i, n, sigma, sigma_next, z, x0_hat})) {
      result.cancelled = true;
      break;
    }
  }

  if (!result.cancelled && options.color_fix_sigma > 0.0) {
    z = restore_low_frequencies(
        z, z_ref,
        scale_sigma_to_latent(options.color_fix_sigma, lh, options.filter_reference_height));
  }
  const Latent& final_latent = result.cancelled ? x0_hat : z;
  const Image decoded = codec.decode(final_latent);
  if (decoded.height() != model_image.height() || decoded.width() != model_image.width()) {
    throw BackendError("the codec decoded a " + size_text(decoded) + " image for a " +
                       size_text(model_image) + " input");
  }
  result.image = grid ? crop_columns(decoded, view_w, view_w) : decoded;
  result.latent = std::move(z);
  return result;
}

}  // namespace e3d
