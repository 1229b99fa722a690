#include "core/weld.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>
#include <numeric>

namespace e3d {
namespace {

std::array<std::uint32_t, 3> bits_of(const Eigen::Vector3f& p) {
  std::array<std::uint32_t, 3> b{};
  for (int k = 0; k < 3; ++k) {
    const float v = p[k] == 0.0f ? 0.0f : p[k];  // −0 welds with +0
    b[static_cast<std::size_t>(k)] = std::bit_cast<std::uint32_t>(v);
  }
  return b;
}

}  // namespace

Weld weld_positions(std::span<const Eigen::Vector3f> positions) {
  const std::size_t n = positions.size();
  std::vector<std::array<std::uint32_t, 3>> key(n);
  for (std::size_t i = 0; i < n; ++i) key[i] = bits_of(positions[i]);
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  // Sorting by (bits, index) puts each group's first index first; sorting rather than hashing
  // keeps it deterministic and fast at millions of positions.
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    const auto& ka = key[static_cast<std::size_t>(a)];
    const auto& kb = key[static_cast<std::size_t>(b)];
    return ka != kb ? ka < kb : a < b;
  });
  std::vector<int> first(n);
  for (std::size_t s = 0; s < n;) {
    std::size_t e = s;
    const int head = order[s];
    while (e < n &&
           key[static_cast<std::size_t>(order[e])] == key[static_cast<std::size_t>(head)]) {
      first[static_cast<std::size_t>(order[e])] = head;
      ++e;
    }
    s = e;
  }
  Weld weld;
  weld.id.assign(n, -1);
  for (std::size_t i = 0; i < n; ++i) {
    const auto f = static_cast<std::size_t>(first[i]);
    if (weld.id[f] < 0) weld.id[f] = weld.count++;
    weld.id[i] = weld.id[f];
  }
  return weld;
}

Weld weld_positions(const Mesh& mesh) { return weld_positions(std::span(mesh.positions)); }

}  // namespace e3d
