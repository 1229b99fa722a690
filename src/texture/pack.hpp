#pragma once
// Chart packing for the UV atlas (texture/atlas.hpp): charts scaled to one texel density, each
// rotated to its tightest bounding box, placed without overlap with a gutter into one square atlas.

#include <vector>

#include <Eigen/Core>

namespace e3d {

// One parameterized chart: 2D positions (any scale, any orientation) and triangles into them.
struct PackChart {
  std::vector<Eigen::Vector2d> uv;
  std::vector<Eigen::Vector3i> triangles;
  double surface_area = 0.0;  // 3D area of the chart's faces (sets its share of the atlas)
};

struct PackOptions {
  int resolution = 4096;  // square atlas, texels
  int gutter = 4;         // texels between charts and to the atlas border
  int threads = 0;
};

struct PackResult {
  // Per chart, the chart's vertices in atlas coordinates [0, 1]² (u right, v down; texel (x, y)
  // covers [x, x+1]/resolution × [y, y+1]/resolution), same order as PackChart::uv.
  std::vector<std::vector<Eigen::Vector2f>> uv;
  double texels_per_unit = 0.0;     // common texel density (texels per unit of 3D length)
  double packing_efficiency = 0.0;  // Σ chart UV area / atlas area
};

// Scales every chart so that its UV area is proportional to its surface area (one density for
// all), rotates it to its minimum-area bounding rectangle, and packs the rectangles (largest
// first) with `gutter` texels around each; chooses the largest density that fits. Never returns
// overlapping charts. Throws InputError for a chart with non-finite coordinates or options out of
// range.
[[nodiscard]] PackResult pack_charts(const std::vector<PackChart>& charts,
                                     const PackOptions& options = {});

}  // namespace e3d
