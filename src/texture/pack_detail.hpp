#pragma once
// Internal to the chart packer (texture/pack.hpp): the types shared by its two halves, the
// packer itself (pack.cpp: chart preparation, outlines, the density search, the final UVs) and
// its free-space search (pack_free_space.cpp: one skyline-and-pockets pass at one density).

#include <limits>
#include <vector>

#include <Eigen/Core>

#include "texture/pack.hpp"

namespace e3d::pack_detail {

using Eigen::Vector2d;

// Empty column of a chart outline (a chart made of pieces can leave one).
constexpr int kNoRow = std::numeric_limits<int>::max() / 4;

// A chart ready for packing, independent of the density: its vertices in a frame where the
// minimum-area rectangle is axis-aligned and starts at the origin, in units of 3D length (the
// chart's UVs scaled by sqrt(surface area / UV area)).
struct Prepared {
  std::size_t first = 0, count = 0;  // range in Packer::local_
  double ex = 0.0, ey = 0.0;         // rectangle extents (3D length)
  bool present = false;              // has vertices (takes space in the atlas)
};

// Placement of one chart at one density: its texel box, where the chart sits inside it, and the
// box's rotation and position in the atlas.
struct Placement {
  int w = 1, h = 1;           // box in texels before rotation
  double dx = 0.5, dy = 0.5;  // chart offset inside the box (centred: a margin on all sides)
  int rot = 0;                // quarter turns counter-clockwise
  int x = 0, y = 0;           // atlas texel of the rotated box's corner
};

struct PassResult {
  bool fits = false;
  int used_height = 0;  // rows used above the bottom gutter (may exceed the atlas)
  std::vector<Placement> placements;
};

class Packer {
 public:
  Packer(const std::vector<PackChart>& charts, const PackOptions& options);

  PackResult run();

 private:
  void prepare();
  PassResult pack(double density) const;
  void outlines(double density, std::vector<Placement>& place, std::vector<int>& offsets,
                std::vector<int>& col_lo, std::vector<int>& col_hi, std::vector<int>& row_lo,
                std::vector<int>& row_hi) const;
  PackResult finish(double density, const PassResult& pass) const;

  const std::vector<PackChart>& charts_;
  PackOptions options_;
  double eps_ = 1e-3;
  int threads_ = 1;
  std::vector<Prepared> prep_;
  std::vector<Vector2d> local_;
  std::vector<int> order_;  // packing order: largest first
  double total_area_ = 0.0;
  double max_extent_ = 0.0;
};

}  // namespace e3d::pack_detail
