#include "eval/degrade.hpp"

#include <cmath>
#include <map>
#include <memory>
#include <string>
#include <tuple>
#include <utility>

#include <spdlog/spdlog.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"
#include "geometry/simplify.hpp"

namespace e3d {

namespace {

// OpenCV's border mode that extends an axis the way the wrap mode samples it. OpenCV's
// borderInterpolate keeps wrapping or reflecting when the pad is wider than the image.
int border_of(WrapMode mode) {
  switch (mode) {
    case WrapMode::kRepeat:
      return cv::BORDER_WRAP;
    case WrapMode::kMirror:
      return cv::BORDER_REFLECT;  // edge texel repeated: glTF mirror
    case WrapMode::kClamp:
      return cv::BORDER_REPLICATE;
  }
  return cv::BORDER_REPLICATE;
}

void check_sigma(double sigma, const char* where) {
  if (!std::isfinite(sigma) || sigma < 0.0) {
    throw InputError(std::string(where) + ": blur sigma " + std::to_string(sigma) +
                     " must be finite and non-negative (texels; 0 disables the blur)");
  }
}

}  // namespace

Image blur_texture(const Image& texture, double sigma, WrapMode wrap_u, WrapMode wrap_v) {
  check_sigma(sigma, "blur_texture");
  if (texture.empty()) throw InputError("blur_texture: the texture is empty");
  if (sigma == 0.0) return texture;

  const int r = static_cast<int>(std::ceil(4.0 * sigma));
  const int h = texture.height();
  const int w = texture.width();
  const int type = CV_32FC(texture.channels());
  // GaussianBlur has no BORDER_WRAP, and one border mode for both axes: pad each axis by r with
  // its own mode (x first, then y over the padded rows, so the corners are wrapped on both axes),
  // then filter the centre as an ROI of the padded image. OpenCV filters read an ROI's
  // neighbourhood from the parent matrix (BORDER_ISOLATED is not set), so the kernel only ever
  // sees padded texels and the result lands straight in the output image.
  // NOLINTNEXTLINE: OpenCV takes a non-const pointer for a header; the source is only read.
  const cv::Mat src(h, w, type, const_cast<float*>(texture.data().data()));
  cv::Mat padded_x;
  cv::copyMakeBorder(src, padded_x, 0, 0, r, r, border_of(wrap_u));
  cv::Mat padded;
  cv::copyMakeBorder(padded_x, padded, r, r, 0, 0, border_of(wrap_v));
  padded_x.release();

  const cv::Mat kernel = cv::getGaussianKernel(2 * r + 1, sigma, CV_32F);
  Image out(h, w, texture.channels());
  cv::Mat dst(h, w, type, out.data().data());
  cv::sepFilter2D(padded(cv::Rect(r, r, w, h)), dst, CV_32F, kernel, kernel, cv::Point(-1, -1), 0.0,
                  cv::BORDER_REPLICATE);
  return out;
}

Mesh degrade(const Mesh& mesh, const DegradeOptions& options, DegradeReport* report) {
  if (!std::isfinite(options.face_fraction) || options.face_fraction <= 0.0 ||
      options.face_fraction > 1.0) {
    throw InputError("degrade: face fraction " + std::to_string(options.face_fraction) +
                     " is outside (0, 1]; the paper keeps 0.2");
  }
  check_sigma(options.blur_sigma, "degrade");

  SimplifyReport simplified;
  Mesh out =
      simplify_mesh(mesh, SimplifyOptions{.face_fraction = options.face_fraction}, &simplified);

  std::size_t blurred = 0;
  if (options.blur_sigma > 0.0) {
    // Keyed by texture and wrap modes: a texture shared by materials is blurred once. The key
    // holds the original texture, so its address cannot be reused while the map lives.
    using Key = std::tuple<std::shared_ptr<const Image>, WrapMode, WrapMode>;
    std::map<Key, std::shared_ptr<const Image>> done;
    for (Material& m : out.materials) {
      if (!m.base_color_texture) continue;
      const Key key{m.base_color_texture, m.wrap_u, m.wrap_v};
      auto it = done.find(key);
      if (it == done.end()) {
        auto result = std::make_shared<const Image>(
            blur_texture(*m.base_color_texture, options.blur_sigma, m.wrap_u, m.wrap_v));
        it = done.emplace(key, std::move(result)).first;
        ++blurred;
      }
      m.base_color_texture = it->second;
    }
  }

  spdlog::debug("degrade: {} -> {} faces (error {:.4g}), {} texture(s) blurred with sigma {}",
                simplified.faces_before, simplified.faces_after, simplified.error, blurred,
                options.blur_sigma);
  if (report != nullptr) {
    report->faces_before = simplified.faces_before;
    report->faces_after = simplified.faces_after;
    report->textures_blurred = blurred;
    report->simplify_error = simplified.error;
  }
  return out;
}

}  // namespace e3d
