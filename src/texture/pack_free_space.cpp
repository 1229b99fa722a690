// The free-space search of the chart packer (texture/pack_detail.hpp): one pass at one density,
// placing every chart's outline on a skyline or into the pockets left under concave outlines.

#include <algorithm>
#include <cstddef>
#include <functional>
#include <limits>
#include <vector>

#include "texture/pack_detail.hpp"

namespace e3d::pack_detail {
namespace {

// Pockets kept at most (the roomiest), so that scanning them stays cheap.
constexpr std::size_t kMaxPockets = 1024;
// Pockets tried per chart before it goes onto the skyline: up to 32, fewer for very many charts
// (whose pockets are small and mostly useless), so that a pass makes at most ~400k tries.
int pocket_tries(std::size_t charts) {
  return static_cast<int>(
      std::clamp<std::size_t>(400000 / std::max<std::size_t>(charts, 1), 2, 32));
}

// Minimum over a range of the skyline, as a segment tree, to find quickly the columns that lie
// low enough to improve on the best placement found so far.
class MinTree {
 public:
  explicit MinTree(const std::vector<int>& values) {
    size_ = 1;
    while (size_ < static_cast<int>(values.size())) size_ *= 2;
    tree_.assign(2 * size_, std::numeric_limits<int>::max());
    for (std::size_t i = 0; i < values.size(); ++i) tree_[size_ + i] = values[i];
    for (int i = size_ - 1; i >= 1; --i) tree_[i] = std::min(tree_[2 * i], tree_[2 * i + 1]);
  }
  void set_range(const std::vector<int>& values, int from, int to) {  // [from, to)
    for (int i = from; i < to; ++i) tree_[size_ + i] = values[i];
    for (int lo = (size_ + from) / 2, hi = (size_ + to - 1) / 2; lo >= 1; lo /= 2, hi /= 2) {
      for (int i = lo; i <= hi; ++i) tree_[i] = std::min(tree_[2 * i], tree_[2 * i + 1]);
    }
  }
  [[nodiscard]] int min_in(int from, int to) const {  // [from, to]
    int m = std::numeric_limits<int>::max();
    for (int lo = size_ + from, hi = size_ + to + 1; lo < hi; lo /= 2, hi /= 2) {
      if (lo & 1) m = std::min(m, tree_[lo++]);
      if (hi & 1) m = std::min(m, tree_[--hi]);
    }
    return m;
  }
  // First index in [from, to] with value < threshold, or -1: up from the leaf until a right
  // sibling holds such a value, then down to its leftmost one (logarithmic in the distance).
  [[nodiscard]] int first_below(int from, int to, int threshold) const {
    if (from > to) return -1;
    int i = size_ + from;
    if (tree_[i] >= threshold) {
      for (;;) {
        if (i == 1) return -1;
        if (i % 2 == 0 && tree_[i + 1] < threshold) {
          ++i;
          break;
        }
        i /= 2;
      }
      while (i < size_) {
        i *= 2;
        if (tree_[i] >= threshold) ++i;
      }
    }
    const int index = i - size_;
    return index <= to ? index : -1;
  }

 private:
  int size_ = 1;
  std::vector<int> tree_;
};

// Outline of chart c's box after `rot` quarter turns counter-clockwise (texel (i, j) of the box
// goes to (h-1-j, i), (w-1-i, h-1-j) or (j, w-1-i)): per column the lowest and highest row, kNoRow
// and -1 for an empty column.
struct Outline {
  int w = 0, h = 0;
  std::vector<int> bottom, top;
};

void orient(const Placement& pl, const int* clo, const int* chi, const int* rlo, const int* rhi,
            int rot, Outline& o) {
  o.w = rot % 2 == 0 ? pl.w : pl.h;
  o.h = rot % 2 == 0 ? pl.h : pl.w;
  o.bottom.resize(o.w);
  o.top.resize(o.w);
  for (int k = 0; k < o.w; ++k) {
    int lo, hi;
    switch (rot) {
      case 0:
        lo = clo[k], hi = chi[k];
        break;
      case 1:
        lo = rlo[pl.h - 1 - k], hi = rhi[pl.h - 1 - k];
        break;
      case 2:
        lo = chi[pl.w - 1 - k] < 0 ? kNoRow : pl.h - 1 - chi[pl.w - 1 - k];
        hi = clo[pl.w - 1 - k] == kNoRow ? -1 : pl.h - 1 - clo[pl.w - 1 - k];
        break;
      default:
        lo = rhi[k] < 0 ? kNoRow : pl.w - 1 - rhi[k];
        hi = rlo[k] == kNoRow ? -1 : pl.w - 1 - rlo[k];
        break;
    }
    o.bottom[k] = lo;
    o.top[k] = hi;
  }
}

// Highest row of the outline's gutter-dilated footprint in column x0 + k' for k' in [-g, w + g):
// the highest top within g columns, plus g; -1 where nothing is within reach.
int dilated_top(const Outline& o, int k, int g) {
  int reach = -1;
  for (int j = std::max(0, k - g); j <= std::min(o.w - 1, k + g); ++j)
    reach = std::max(reach, o.top[j]);
  return reach < 0 ? -1 : reach + g;
}

// Free space left under a chart placed on the skyline, between the skyline it rested on (floor:
// first free row, gutter of the charts below included) and its own outline (ceiling: last row a
// footprint may use, the chart's gutter kept). Smaller charts fill pockets like a skyline of
// their own, under the ceiling; without them the gaps under concave outlines would be lost.
struct Pocket {
  int x0 = 0;                    // first atlas column
  std::vector<int> floor, ceil;  // per column
  int tallest = 0;               // max over columns of ceil - floor + 1
  long long room = 0;            // free texels
  void refresh() {
    tallest = 0;
    room = 0;
    for (std::size_t i = 0; i < floor.size(); ++i) {
      tallest = std::max(tallest, ceil[i] - floor[i] + 1);
      room += std::max(0, ceil[i] - floor[i] + 1);
    }
  }
};

// Lowest row below `limit` at which outline o fits into pocket p with its left column at atlas
// column x, or -1. `hint` is the column that rejected the previous x: neighbouring positions
// mostly fail at the same place, so it is tried first, and updated.
int fit_in_pocket(const Pocket& p, const Outline& o, int x, int limit, int& hint) {
  const int* floor = &p.floor[x - p.x0];
  const int* ceil = &p.ceil[x - p.x0];
  // Room in a column is needed whatever the row.
  if (o.bottom[hint] != kNoRow && ceil[hint] - floor[hint] < o.top[hint] - o.bottom[hint]) {
    return -1;
  }
  int y = 0;
  for (int k = 0; k < o.w; ++k) {
    if (o.bottom[k] == kNoRow) continue;
    if (ceil[k] - floor[k] < o.top[k] - o.bottom[k]) {
      hint = k;
      return -1;
    }
    y = std::max(y, floor[k] - o.bottom[k]);
  }
  if (y >= limit) return -1;
  for (int k = 0; k < o.w; ++k) {
    if (o.bottom[k] != kNoRow && y + o.top[k] > ceil[k]) {
      hint = k;
      return -1;
    }
  }
  return y;
}

}  // namespace

// Skyline packing of outlines (bottom-left: each chart where its top ends lowest, then leftmost)
// into a strip of the atlas width; sky[x] is the first row of column x that is free, with the
// gutter of every placed chart counted as taken. The strip is unbounded upwards so that a pass
// that does not fit still tells how much height it needed. Charts that fit into a pocket (see
// Pocket) go there first.
PassResult Packer::pack(double density) const {
  PassResult result;
  std::vector<int> offsets, col_lo, col_hi, row_lo, row_hi;
  outlines(density, result.placements, offsets, col_lo, col_hi, row_lo, row_hi);
  const int r = options_.resolution;
  const int g = options_.gutter;
  const int turns = options_.shape == PackShape::kRectangle ? 2 : 4;
  std::vector<int> sky(r, g);
  MinTree tree(sky);
  Outline o, chosen;
  int max_top = g;

  // Smallest box side and fewest texels among the charts still to come: pockets with less room
  // are dropped (the side test is a heuristic: an outline's columns can be shorter than its box).
  std::vector<long long> texels(charts_.size(), 0);
  for (const int c : order_) {
    for (int i = offsets[2 * c]; i < offsets[2 * c + 1]; ++i) {
      texels[c] += col_lo[i] == kNoRow ? 0 : col_hi[i] - col_lo[i] + 1;
    }
  }
  std::vector<int> smallest(order_.size() + 1, std::numeric_limits<int>::max());
  std::vector<long long> fewest(order_.size() + 1, std::numeric_limits<long long>::max());
  for (std::size_t i = order_.size(); i-- > 0;) {
    const Placement& pl = result.placements[order_[i]];
    smallest[i] = std::min(smallest[i + 1], std::min(pl.w, pl.h));
    fewest[i] = std::min(fewest[i + 1], texels[order_[i]]);
  }
  std::vector<Pocket> pockets;
  const int max_tries = pocket_tries(order_.size());
  auto useful = [&](const Pocket& p, std::size_t next) {
    return p.tallest >= smallest[next] && static_cast<int>(p.floor.size()) >= smallest[next] &&
           p.room >= fewest[next];
  };

  for (std::size_t n = 0; n < order_.size(); ++n) {
    const int c = order_[n];
    Placement& pl = result.placements[c];
    const int* clo = &col_lo[offsets[2 * c]];
    const int* chi = &col_hi[offsets[2 * c]];
    const int* rlo = &row_lo[offsets[2 * c + 1]];
    const int* rhi = &row_hi[offsets[2 * c + 1]];

    // Pockets first: the first one (oldest) that takes the chart, lowest row, then leftmost.
    // A few tries per chart bound the cost when there are many small pockets.
    bool placed = false;
    if (n % 64 == 0) {
      std::erase_if(pockets, [&](const Pocket& p) { return !useful(p, n); });
      if (pockets.size() > kMaxPockets) {
        // Keep the roomiest half (in their order), so that scanning the list stays cheap.
        std::vector<long long> rooms;
        for (const Pocket& p : pockets) rooms.push_back(p.room);
        std::nth_element(rooms.begin(), rooms.begin() + kMaxPockets / 2, rooms.end(),
                         std::greater<>());
        const long long keep = rooms[kMaxPockets / 2];
        std::erase_if(pockets, [&](const Pocket& p) { return p.room < keep; });
      }
    }
    int tries = 0;
    for (std::size_t pi = 0; pi < pockets.size() && !placed && tries < max_tries; ++pi) {
      Pocket& p = pockets[pi];
      const int pw = static_cast<int>(p.floor.size());
      if (p.tallest < std::min(pl.w, pl.h) || pw < std::min(pl.w, pl.h) || p.room < texels[c]) {
        continue;
      }
      ++tries;
      int best_y = std::numeric_limits<int>::max(), best_x = 0, best_rot = -1;
      for (int rot = 0; rot < turns; ++rot) {
        const int bw = rot % 2 == 0 ? pl.w : pl.h, bh = rot % 2 == 0 ? pl.h : pl.w;
        if (bw > pw || bh > p.tallest) continue;
        orient(pl, clo, chi, rlo, rhi, rot, o);
        int hint = 0;
        for (int x = p.x0; x + bw <= p.x0 + pw; ++x) {
          const int y = fit_in_pocket(p, o, x, best_y, hint);
          if (y >= 0 && y < best_y) best_y = y, best_x = x, best_rot = rot;
        }
      }
      if (best_rot < 0) continue;
      pl.rot = best_rot, pl.x = best_x, pl.y = best_y;
      orient(pl, clo, chi, rlo, rhi, best_rot, o);
      for (int k = -g; k < o.w + g; ++k) {
        const int col = best_x + k - p.x0;
        if (col < 0 || col >= pw) continue;
        const int reach = dilated_top(o, k, g);
        if (reach >= 0) p.floor[col] = std::max(p.floor[col], best_y + reach + 1);
      }
      p.refresh();
      placed = true;
    }
    if (placed) continue;

    double best_score = std::numeric_limits<double>::infinity();
    int best_rot = -1, best_x = 0, best_y = 0;
    for (int rot = 0; rot < turns; ++rot) {
      orient(pl, clo, chi, rlo, rhi, rot, o);
      const int bw = o.w, bh = o.h;
      if (bw > r - 2 * g) continue;
      const std::vector<int>& bottom = o.bottom;
      const int k0 =
          static_cast<int>(std::min_element(bottom.begin(), bottom.end()) - bottom.begin());
      // Rows the outline puts its bottom on, at column offset x: max over k of sky - bottom.
      // Neighbouring candidates are mostly held up by the same column: trying the previous
      // candidate's binding column first rejects most of them after one look.
      int binding = k0;
      auto rest = [&](int x, int limit) {
        int y = std::max(g, sky[x + binding] - bottom[binding]);
        for (int k = 0; k < bw && y < limit; ++k) {
          if (bottom[k] != kNoRow && sky[x + k] - bottom[k] > y) {
            y = sky[x + k] - bottom[k];
            binding = k;
          }
        }
        return y;
      };
      // A placement at row y ends at y + bh: y below this limit is needed to improve.
      auto limit_of = [&](double s) {
        return s >= static_cast<double>(std::numeric_limits<int>::max() / 2)
                   ? std::numeric_limits<int>::max()
                   : static_cast<int>(std::ceil(s - bh));
      };
      auto consider = [&](int x, int y) {
        const double s = y + bh;
        if (s < best_score) best_score = s, best_rot = rot, best_x = x, best_y = y;
      };
      const int x_min = g, x_max = r - g - bw;
      if (best_rot < 0) {
        // Seed with the lowest column, so that the search below visits few columns.
        const int low = tree.min_in(x_min + k0, x_max + k0);
        const int x = tree.first_below(x_min + k0, x_max + k0, low + 1) - k0;
        consider(x, rest(x, std::numeric_limits<int>::max()));
      }
      // Only columns where the lowest point of the outline can sit below the limit can improve:
      // a chart at x rests at least at sky[x + k0] (its bottom there is 0).
      for (int from = x_min + k0; from <= x_max + k0;) {
        const int limit = limit_of(best_score);
        const int col = tree.first_below(from, x_max + k0, limit);
        if (col < 0) break;
        const int x = col - k0;
        const int y = rest(x, limit);
        if (y < limit) {
          consider(x, y);
          from = col + 1;
          continue;
        }
        // Rejected: the binding column c holds every later candidate x' whose outline is low
        // enough there (bottom[c - x'] <= sky[c] - limit); skip those without another look.
        const int b = x + binding;
        int next = x + 1;
        while (next <= b && bottom[b - next] <= sky[b] - limit) ++next;
        from = next + k0;
      }
    }
    if (best_rot < 0) {  // wider than the atlas in every rotation: cannot fit
      result.used_height = 16 * r;
      return result;
    }
    pl.rot = best_rot;
    pl.x = best_x;
    pl.y = best_y;
    orient(pl, clo, chi, rlo, rhi, best_rot, chosen);
    max_top = std::max(max_top, best_y + chosen.h);
    if (max_top > 16 * r) {
      // Far too dense: say so without stacking further (and without overflowing the rows).
      result.used_height = max_top - g;
      return result;
    }

    // The gaps under the outline become one pocket. Columns without room stay in it as closed
    // columns (ceil < floor): two pockets side by side could take charts closer than the gutter.
    if (n + 1 < order_.size()) {
      Pocket p;
      int first = -1, last = -1;
      std::vector<int> floors(chosen.w), ceils(chosen.w);
      for (int k = 0; k < chosen.w; ++k) {
        int ceiling = std::numeric_limits<int>::max();
        for (int j = std::max(0, k - g); j <= std::min(chosen.w - 1, k + g); ++j) {
          if (chosen.bottom[j] != kNoRow) {
            ceiling = std::min(ceiling, best_y + chosen.bottom[j] - 1 - g);
          }
        }
        floors[k] = sky[best_x + k];
        // An empty column of the outline is no pocket: its rows above belong to the skyline.
        ceils[k] = chosen.bottom[k] == kNoRow ? floors[k] - 1 : ceiling;
        if (ceils[k] >= floors[k]) {
          if (first < 0) first = k;
          last = k;
        }
      }
      if (first >= 0) {
        p.x0 = best_x + first;
        p.floor.assign(floors.begin() + first, floors.begin() + last + 1);
        p.ceil.assign(ceils.begin() + first, ceils.begin() + last + 1);
        p.refresh();
        if (useful(p, n + 1)) pockets.push_back(std::move(p));
      }
    }

    // Raise the skyline over the chart and its gutter.
    const int from = std::max(0, best_x - g), to = std::min(r, best_x + chosen.w + g);
    for (int x = from; x < to; ++x) {
      const int reach = dilated_top(chosen, x - best_x, g);
      if (reach >= 0) sky[x] = std::max(sky[x], best_y + reach + 1);
    }
    tree.set_range(sky, from, to);
  }
  result.used_height = max_top - g;
  result.fits = max_top <= r - g;
  return result;
}

}  // namespace e3d::pack_detail
