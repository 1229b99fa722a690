#include "models/pixel_codec.hpp"

#include <algorithm>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"

namespace e3d {

PixelCodec::PixelCodec(PixelCodecOptions options) : options_(options) {
  if (options_.downsample < 1) {
    throw InputError("PixelCodec: downsample must be at least 1, got " +
                     std::to_string(options_.downsample));
  }
}

Latent PixelCodec::encode(const Image& rgb) const {
  if (rgb.empty() || rgb.channels() != 3) {
    throw InputError("PixelCodec::encode: expected an H×W×3 RGB image, got " +
                     std::to_string(rgb.channels()) + " channels");
  }
  const int f = options_.downsample;
  if (rgb.height() % f != 0 || rgb.width() % f != 0) {
    throw InputError("PixelCodec::encode: image size " + std::to_string(rgb.width()) + "x" +
                     std::to_string(rgb.height()) +
                     " is not a multiple of the downsampling factor " + std::to_string(f));
  }
  Image work = rgb;
  if (f > 1) {
    cv::Mat small;
    cv::resize(to_mat(rgb), small, cv::Size(rgb.width() / f, rgb.height() / f), 0, 0,
               cv::INTER_AREA);
    work = from_mat(small);
  }
  Latent z = latent_from_image(work);
  for (float& v : z.data()) v = 2.0f * v - 1.0f;
  return z;
}

Image PixelCodec::decode(const Latent& latent) const {
  if (latent.empty() || latent.channels() != 3) {
    throw InputError("PixelCodec::decode: expected a 3-channel latent, got " +
                     std::to_string(latent.channels()));
  }
  Latent z = latent;
  for (float& v : z.data()) v = std::clamp(0.5f * (v + 1.0f), 0.0f, 1.0f);
  Image img = image_from_latent(z);
  const int f = options_.downsample;
  if (f == 1) return img;
  cv::Mat big;
  cv::resize(to_mat(img), big, cv::Size(img.width() * f, img.height() * f), 0, 0, cv::INTER_LINEAR);
  return from_mat(big);
}

}  // namespace e3d
