#include "core/contact_sheet.hpp"

#include <algorithm>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"

namespace e3d {

namespace {

constexpr int kLabelHeight = 22;

// RGB over white, 8-bit-free float Mat of exactly the tile's fitted size.
cv::Mat fitted_rgb(const Image& image, int tile_size) {
  const Image rgba = convert_channels(image, 4);
  cv::Mat m = to_mat(rgba);
  cv::Mat rgb(m.rows, m.cols, CV_32FC3);
  for (int y = 0; y < m.rows; ++y) {
    const cv::Vec4f* src = m.ptr<cv::Vec4f>(y);
    cv::Vec3f* dst = rgb.ptr<cv::Vec3f>(y);
    for (int x = 0; x < m.cols; ++x) {
      const float a = std::clamp(src[x][3], 0.0f, 1.0f);
      for (int c = 0; c < 3; ++c) dst[x][c] = a * std::clamp(src[x][c], 0.0f, 1.0f) + (1.0f - a);
    }
  }
  const double scale = std::min(static_cast<double>(tile_size) / rgb.cols,
                                static_cast<double>(tile_size) / rgb.rows);
  const int w = std::max(1, static_cast<int>(rgb.cols * scale + 0.5));
  const int h = std::max(1, static_cast<int>(rgb.rows * scale + 0.5));
  cv::Mat out;
  cv::resize(rgb, out, cv::Size(w, h), 0, 0, scale < 1.0 ? cv::INTER_AREA : cv::INTER_LINEAR);
  return out;
}

}  // namespace

Image make_contact_sheet(const std::vector<ContactSheetTile>& tiles, int columns, int tile_size,
                         int gap) {
  if (tiles.empty()) throw InputError("a contact sheet needs at least one image");
  if (columns < 1 || tile_size < 8 || gap < 0) throw InputError("bad contact sheet layout");
  columns = std::min<int>(columns, static_cast<int>(tiles.size()));
  const int rows = (static_cast<int>(tiles.size()) + columns - 1) / columns;
  const int cell_w = tile_size;
  const int cell_h = tile_size + kLabelHeight;
  cv::Mat sheet(gap + rows * (cell_h + gap), gap + columns * (cell_w + gap), CV_32FC3,
                cv::Scalar(1, 1, 1));
  for (std::size_t i = 0; i < tiles.size(); ++i) {
    const int r = static_cast<int>(i) / columns;
    const int c = static_cast<int>(i) % columns;
    const int x0 = gap + c * (cell_w + gap);
    const int y0 = gap + r * (cell_h + gap);
    const cv::Mat tile = fitted_rgb(tiles[i].image, tile_size);
    const int ox = x0 + (cell_w - tile.cols) / 2;
    const int oy = y0 + (tile_size - tile.rows) / 2;
    tile.copyTo(sheet(cv::Rect(ox, oy, tile.cols, tile.rows)));
    cv::rectangle(sheet, cv::Rect(x0, y0, cell_w, tile_size), cv::Scalar(0.8, 0.8, 0.8), 1);
    if (!tiles[i].label.empty()) {
      cv::putText(sheet, tiles[i].label, cv::Point(x0 + 2, y0 + tile_size + 16),
                  cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0.1, 0.1, 0.1), 1, cv::LINE_AA);
    }
  }
  return from_mat(sheet);
}

}  // namespace e3d
