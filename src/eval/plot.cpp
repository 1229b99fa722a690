#include "eval/plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"

namespace e3d {

namespace {

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

cv::Scalar bgr(const std::array<float, 3>& rgb) {
  const auto c = [](float v) { return std::clamp(static_cast<double>(v), 0.0, 1.0) * 255.0; };
  return {c(rgb[2]), c(rgb[1]), c(rgb[0])};
}

// "1e-3", "2e-3", "1" ...: short enough for tick labels.
std::string tick_label(double value) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%g", value);
  return buf;
}

// Tick values (powers of ten, with 2× and 5× for short axes) inside [lo, hi] (log10 units).
std::vector<double> ticks(double lo, double hi) {
  std::vector<double> out;
  const bool fine = hi - lo < 2.0;
  for (int e = static_cast<int>(std::floor(lo)); e <= static_cast<int>(std::ceil(hi)); ++e) {
    for (double m : {1.0, 2.0, 5.0}) {
      if (m != 1.0 && !fine) continue;
      const double t = std::log10(m) + e;
      if (t >= lo - 1e-9 && t <= hi + 1e-9) out.push_back(t);
    }
  }
  return out;
}

}  // namespace

Image plot_loglog(const std::vector<PlotSeries>& series, const LogLogPlot& plot) {
  if (series.empty()) throw InputError("plot: no series to draw");
  if (plot.width < 200 || plot.height < 150) {
    throw InputError("plot: the image must be at least 200×150 pixels");
  }
  double x_lo = std::numeric_limits<double>::infinity();
  double x_hi = -x_lo;
  double y_lo = x_lo;
  double y_hi = -x_lo;
  const auto usable = [](double x, double y) {
    return x > 0.0 && y > 0.0 && std::isfinite(x) && std::isfinite(y);
  };
  for (const PlotSeries& s : series) {
    if (s.x.size() != s.y.size()) {
      throw InputError("plot: series '" + s.label + "' has " + std::to_string(s.x.size()) +
                       " x values but " + std::to_string(s.y.size()) + " y values");
    }
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!usable(s.x[i], s.y[i])) continue;
      x_lo = std::min(x_lo, std::log10(s.x[i]));
      x_hi = std::max(x_hi, std::log10(s.x[i]));
      y_lo = std::min(y_lo, std::log10(s.y[i]));
      y_hi = std::max(y_hi, std::log10(s.y[i]));
    }
  }
  if (!(x_lo <= x_hi)) throw InputError("plot: no series has a positive finite point");
  // A little room around the data; a flat range gets half a decade either side.
  const auto pad = [](double& lo, double& hi) {
    const double span = hi - lo;
    if (span < 1e-9) {
      lo -= 0.5;
      hi += 0.5;
    } else {
      lo -= 0.03 * span;
      hi += 0.03 * span;
    }
  };
  pad(x_lo, x_hi);
  pad(y_lo, y_hi);

  cv::Mat canvas(plot.height, plot.width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 90;
  const int right = plot.width - 20;
  const int top = 40;
  const int bottom = plot.height - 60;
  const auto px = [&](double lx) {
    return static_cast<int>(std::lround(left + (lx - x_lo) / (x_hi - x_lo) * (right - left)));
  };
  const auto py = [&](double ly) {
    return static_cast<int>(std::lround(bottom - (ly - y_lo) / (y_hi - y_lo) * (bottom - top)));
  };
  const cv::Scalar grid(225, 225, 225);
  const cv::Scalar ink(0, 0, 0);
  for (double t : ticks(x_lo, x_hi)) {
    const int x = px(t);
    cv::line(canvas, {x, top}, {x, bottom}, grid, 1);
    const std::string label = tick_label(std::pow(10.0, t));
    int base = 0;
    const cv::Size size = cv::getTextSize(label, kFont, 0.4, 1, &base);
    cv::putText(canvas, label, {x - size.width / 2, bottom + 18}, kFont, 0.4, ink, 1, cv::LINE_AA);
  }
  for (double t : ticks(y_lo, y_hi)) {
    const int y = py(t);
    cv::line(canvas, {left, y}, {right, y}, grid, 1);
    const std::string label = tick_label(std::pow(10.0, t));
    int base = 0;
    const cv::Size size = cv::getTextSize(label, kFont, 0.4, 1, &base);
    cv::putText(canvas, label, {left - 6 - size.width, y + size.height / 2}, kFont, 0.4, ink, 1,
                cv::LINE_AA);
  }
  cv::rectangle(canvas, {left, top}, {right, bottom}, ink, 1);

  // Curves, clipped to the plot area.
  cv::Mat area = canvas(cv::Rect(left, top, right - left + 1, bottom - top + 1));
  for (const PlotSeries& s : series) {
    std::vector<cv::Point> run;
    const auto flush = [&] {
      if (run.size() >= 2) {
        cv::polylines(area, std::vector<std::vector<cv::Point>>{run}, false, bgr(s.color), 2,
                      cv::LINE_AA);
      }
      run.clear();
    };
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!usable(s.x[i], s.y[i])) {
        flush();
        continue;
      }
      run.emplace_back(px(std::log10(s.x[i])) - left, py(std::log10(s.y[i])) - top);
    }
    flush();
  }

  // Labels: title above, x label below, y label rotated along the left edge.
  int base = 0;
  const cv::Size title = cv::getTextSize(plot.title, kFont, 0.6, 1, &base);
  cv::putText(canvas, plot.title, {(plot.width - title.width) / 2, 26}, kFont, 0.6, ink, 1,
              cv::LINE_AA);
  const cv::Size xl = cv::getTextSize(plot.x_label, kFont, 0.5, 1, &base);
  cv::putText(canvas, plot.x_label, {(left + right - xl.width) / 2, plot.height - 18}, kFont, 0.5,
              ink, 1, cv::LINE_AA);
  if (!plot.y_label.empty()) {
    const cv::Size yl = cv::getTextSize(plot.y_label, kFont, 0.5, 1, &base);
    cv::Mat strip(yl.height + base + 6, yl.width + 6, CV_8UC3, cv::Scalar(255, 255, 255));
    cv::putText(strip, plot.y_label, {3, yl.height + 3}, kFont, 0.5, ink, 1, cv::LINE_AA);
    cv::Mat rotated;
    cv::rotate(strip, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
    const int h = std::min(rotated.rows, plot.height);
    const int y0 = std::max(0, (top + bottom - h) / 2);
    const int w = std::min(rotated.cols, 30);
    rotated(cv::Rect(0, 0, w, h)).copyTo(canvas(cv::Rect(4, y0, w, h)));
  }

  // Legend in the top-right corner of the plot area.
  int y = top + 18;
  for (const PlotSeries& s : series) {
    const cv::Size size = cv::getTextSize(s.label, kFont, 0.5, 1, &base);
    const int x = right - 12 - size.width - 34;
    cv::line(canvas, {x, y - 5}, {x + 26, y - 5}, bgr(s.color), 2, cv::LINE_AA);
    cv::putText(canvas, s.label, {x + 32, y}, kFont, 0.5, ink, 1, cv::LINE_AA);
    y += 20;
  }

  // BGR bytes → RGB float image.
  Image out(plot.height, plot.width, 3);
  for (int r = 0; r < plot.height; ++r) {
    for (int c = 0; c < plot.width; ++c) {
      const cv::Vec3b v = canvas.at<cv::Vec3b>(r, c);
      for (int k = 0; k < 3; ++k) out.at(r, c, k) = static_cast<float>(v[2 - k]) / 255.0f;
    }
  }
  return out;
}

}  // namespace e3d
