#pragma once
// Image: an H×W×C float32 raster, C ∈ {1, 3, 4}, stored row-major and interleaved
// (index ((y · W) + x) · C + c). Conventions (DESIGN.md section 2): row 0 is the top, x grows to
// the right, colour is in [0, 1] with channels in RGB(A) order, alpha is straight (not
// premultiplied). Values are not clamped: depth maps hold +inf on the background, normals hold [−1,
// 1].
//
// Image is a value type: copying copies the pixels. Storage and access are Raster's
// (core/raster.hpp), shared with the latents of the models.

#include "core/raster.hpp"

namespace cv {
class Mat;
}

namespace e3d {

class Image : public Raster {
 public:
  Image() = default;
  // Throws InputError when a dimension is not positive, the channel count is not 1, 3 or 4, or the
  // image would exceed kMaxPixels.
  Image(int height, int width, int channels, float fill = 0.0f);

  // Upper bound on width × height accepted anywhere (16384², 268M pixels): a larger request is
  // almost always a corrupt header, and refusing it keeps a hostile file from exhausting memory.
  static constexpr std::size_t kMaxPixels = std::size_t{16384} * 16384;

  friend bool operator==(const Image&, const Image&) = default;
};

// Copies an Image into a new cv::Mat of type CV_32FC(C), channels kept in RGB(A) order.
cv::Mat to_mat(const Image& image);

// Copies a cv::Mat into an Image. Accepts 1, 3 or 4 channels of depth CV_8U (scaled by 1/255),
// CV_16U (scaled by 1/65535) or CV_32F (copied). The channel order is taken as it is: callers that
// hold OpenCV's BGR order convert first. Throws InputError on any other type.
Image from_mat(const cv::Mat& mat);

// Returns a copy with `channels` channels: 1 → 3 replicates, 3 → 4 adds alpha 1, 4 → 3 drops
// alpha, 3/4 → 1 takes Rec. 709 luma of RGB. Same count returns a copy.
Image convert_channels(const Image& image, int channels);

}  // namespace e3d
