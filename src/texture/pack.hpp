#pragma once
// Chart packing for the UV atlas (texture/atlas.hpp): charts scaled to one texel density, each
// rotated to its minimum-area bounding rectangle, placed without overlap with a gutter into one
// square atlas, at the largest density for which everything fits.
//
// Footprint of a chart: the set of texels its triangles (and vertices) touch, as closed sets —
// a triangle that only touches a texel's edge counts for that texel too. Guarantees of
// pack_charts, at PackOptions::resolution:
//   - every footprint texel (x, y) has gutter <= x, y < resolution - gutter;
//   - two charts' footprints are more than `gutter` texels apart in the Chebyshev (8-neighbour)
//     metric, so that no texel is shared even with gutter 0 and an 8-neighbour dilation of
//     `gutter` / 2 passes (bake padding) never crosses into another chart;
//   - these hold for the float32 UVs returned (a margin of ~1e-3 texel absorbs the rounding).

#include <vector>

#include <Eigen/Core>

namespace e3d {

// One parameterized chart: 2D positions (any scale, any orientation) and triangles into them.
struct PackChart {
  std::vector<Eigen::Vector2d> uv;
  std::vector<Eigen::Vector3i> triangles;
  double surface_area = 0.0;  // 3D area of the chart's faces (sets its share of the atlas)
};

// How a chart's footprint is described while packing.
enum class PackShape {
  // Per column the lowest and highest texel row of the rasterized chart (conservative): charts
  // rest on the outline of those below them (a skyline at texel resolution), so that concave
  // borders interlock, and the gaps left under an outline become pockets that smaller charts
  // (tried first) fill. 3 to 18 points of efficiency over kRectangle on the charts measured.
  kOutline,
  // The chart's bounding rectangle (skyline rectangle packing, same pockets); for comparison.
  kRectangle,
};

struct PackOptions {
  int resolution = 4096;  // square atlas, texels, in [1, 65536]
  int gutter = 4;         // texels between charts and to the atlas border, >= 0
  int threads = 0;        // OpenMP threads for the per-chart work (0: all)
  PackShape shape = PackShape::kOutline;
};

struct PackResult {
  // Per chart, the chart's vertices in atlas coordinates [0, 1]² (u right, v down; texel (x, y)
  // covers [x, x+1]/resolution × [y, y+1]/resolution), same order as PackChart::uv.
  std::vector<std::vector<Eigen::Vector2f>> uv;
  double texels_per_unit = 0.0;     // common texel density (texels per unit of 3D length)
  double packing_efficiency = 0.0;  // Σ chart UV area / atlas area
  int passes = 0;                   // packings tried by the density search
};

// Scales every chart so that its UV area is proportional to its surface area (one density for
// all: UV area in texels = texels_per_unit² × surface_area), rotates it to its minimum-area
// bounding rectangle, and packs the charts (largest first, four rotations by 90° tried for each)
// with `gutter` texels around each; chooses the largest density that fits (search over densities,
// to about 0.1%). Never returns overlapping charts (see the guarantees above).
//
// Degenerate charts — no triangles, zero UV area (collinear or coincident points) or zero surface
// area — get all their vertices on one point at a texel centre (one texel of the atlas). A chart
// without vertices gets an empty UV list. Mirroring is never used, so triangle orientation is kept.
//
// Cost: a few packings of all charts (the search extrapolates the height each one needed), each
// O(N) on average; 100k charts take a few seconds on one core.
//
// Throws InputError for a chart with non-finite coordinates, a triangle index out of range, a
// negative or non-finite surface area, sizes that overflow double precision, options out of
// range, or more charts than the atlas can hold at one texel each with the gutter (the message
// says how many fit).
[[nodiscard]] PackResult pack_charts(const std::vector<PackChart>& charts,
                                     const PackOptions& options = {});

// Minimum-area rectangle enclosing `points` (rotating calipers over the convex hull; Freeman &
// Shapira 1975: one side of the optimal rectangle lies on a hull edge). `angle` (radians) is the
// direction of the side of length `width`; `height` is the other side. For fewer than three
// non-collinear points the rectangle degenerates (height 0, or both 0).
struct OrientedRect {
  double angle = 0.0;
  double width = 0.0;
  double height = 0.0;
};
[[nodiscard]] OrientedRect min_area_rectangle(const std::vector<Eigen::Vector2d>& points);

}  // namespace e3d
