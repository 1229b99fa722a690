#pragma once
// Line plots drawn with OpenCV (gnuplot is not installed on these machines): the RAPSD plot of
// `elevate3d eval`.

#include <array>
#include <string>
#include <vector>

#include "core/image.hpp"

namespace e3d {

struct PlotSeries {
  std::string label;  // legend entry
  std::vector<double> x;
  std::vector<double> y;                // same length as x
  std::array<float, 3> color{0, 0, 0};  // RGB in [0, 1]
};

struct LogLogPlot {
  std::string title;
  std::string x_label;
  std::string y_label;
  int width = 800;
  int height = 560;
};

// Draws the series as polylines on log10–log10 axes fitted to their positive finite points (other
// points are skipped and break the line), with a grid and labels at the powers of ten (and at 2
// and 5 times them when the axis spans less than two decades), the axis labels, the title and a
// legend. Returns an RGB image of plot.width × plot.height. Throws InputError when there is no
// series, a series' x and y differ in length, no series has a positive finite point, or the size
// is below 200 × 150.
Image plot_loglog(const std::vector<PlotSeries>& series, const LogLogPlot& plot);

}  // namespace e3d
