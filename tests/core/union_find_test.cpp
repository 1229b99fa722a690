#include "core/union_find.hpp"

#include <gtest/gtest.h>

#include <vector>

namespace e3d {
namespace {

// The partition of {0, ..., 9} after the unions below, derived by hand:
// {0, 3, 6, 9}, {1, 4}, {2}, {5, 7, 8}.
TEST(UnionFind, GivesTheHandDerivedPartition) {
  UnionFind uf(10);
  EXPECT_TRUE(uf.unite(0, 3));
  EXPECT_TRUE(uf.unite(6, 9));
  EXPECT_TRUE(uf.unite(3, 9));   // joins {0, 3} and {6, 9}
  EXPECT_FALSE(uf.unite(0, 6));  // already one set
  EXPECT_TRUE(uf.unite(1, 4));
  EXPECT_TRUE(uf.unite(7, 8));
  EXPECT_TRUE(uf.unite(5, 8));
  EXPECT_FALSE(uf.unite(5, 7));

  const std::vector<int> label = {0, 1, 2, 0, 1, 3, 0, 3, 3, 0};  // hand-derived set of each
  for (int a = 0; a < 10; ++a) {
    for (int b = 0; b < 10; ++b) {
      EXPECT_EQ(uf.find(a) == uf.find(b), label[a] == label[b]) << a << ", " << b;
    }
  }
  const std::vector<int> expected_size = {4, 2, 1, 4, 2, 3, 4, 3, 3, 4};
  for (int a = 0; a < 10; ++a) EXPECT_EQ(uf.set_size(a), expected_size[a]) << a;
  EXPECT_EQ(uf.size(), 10u);
}

// A long chain united end to end: every element ends in one set whose representative is one of
// its elements, and find is idempotent (the path halving leaves a valid forest).
TEST(UnionFind, ChainBecomesOneSet) {
  constexpr int n = 1000;
  UnionFind uf(n);
  for (int i = 0; i + 1 < n; ++i) EXPECT_TRUE(uf.unite(i + 1, i));
  const int root = uf.find(n - 1);
  EXPECT_GE(root, 0);
  EXPECT_LT(root, n);
  for (int i = 0; i < n; ++i) EXPECT_EQ(uf.find(i), root);
  EXPECT_EQ(uf.find(root), root);
  EXPECT_EQ(uf.set_size(0), n);
}

TEST(UnionFind, SingletonsStayApart) {
  UnionFind uf(3);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(uf.find(i), i);
    EXPECT_EQ(uf.set_size(i), 1);
  }
  UnionFind empty(0);
  EXPECT_EQ(empty.size(), 0u);
}

}  // namespace
}  // namespace e3d
