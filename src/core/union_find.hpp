#pragma once
// Disjoint sets over the integers [0, n) (union-find, Tarjan 1975): `find` with path halving,
// `unite` by size, so that both take amortized inverse-Ackermann time. The one implementation
// for the connected components of meshes (core/mesh_stats.cpp), of fused patches
// (geometry/fusion.cpp) and of the corners glued into chart vertices (texture/atlas_charts.cpp).
//
// Which element of a set is its representative is an implementation detail: callers use it as
// a label (equal or not), never for its value or order. Inline because the callers run it over
// millions of elements in their inner loops.

#include <cstddef>
#include <numeric>
#include <utility>
#include <vector>

namespace e3d {

class UnionFind {
 public:
  // n singletons {0}, {1}, ..., {n − 1}.
  explicit UnionFind(std::size_t n) : parent_(n), size_(n, 1) {
    std::iota(parent_.begin(), parent_.end(), 0);
  }

  // Number of elements (not of sets).
  [[nodiscard]] std::size_t size() const { return parent_.size(); }

  // The representative of x's set. Precondition: 0 <= x < size(). Not const: it shortens paths.
  [[nodiscard]] int find(int x) {
    while (parent_[index(x)] != x) {
      int& p = parent_[index(x)];
      p = parent_[index(p)];  // path halving: point x at its grandparent, step there
      x = p;
    }
    return x;
  }

  // Merges the sets of a and b; returns false when they were one set already.
  bool unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a == b) return false;
    if (size_[index(a)] < size_[index(b)]) std::swap(a, b);
    parent_[index(b)] = a;
    size_[index(a)] += size_[index(b)];
    return true;
  }

  // Number of elements in x's set.
  [[nodiscard]] int set_size(int x) { return size_[index(find(x))]; }

 private:
  static std::size_t index(int x) { return static_cast<std::size_t>(x); }

  std::vector<int> parent_;
  std::vector<int> size_;  // valid at representatives only
};

}  // namespace e3d
