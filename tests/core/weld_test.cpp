#include "core/weld.hpp"

#include <gtest/gtest.h>

#include <vector>

#include "core/mesh.hpp"

namespace e3d {
namespace {

// Welded ids derived by hand: equal positions share the id of their first occurrence, ids count
// up in order of first occurrence, −0 welds with +0, and a position one ulp away stays apart.
TEST(Weld, NumbersEqualPositionsByFirstOccurrence) {
  Mesh m;
  m.positions = {{1, 2, 3},           // 0: new, id 0
                 {0.0f, 0, 0},        // 1: new, id 1
                 {1, 2, 3},           // 2: as 0
                 {-0.0f, 0, -0.0f},   // 3: as 1 (signed zeros)
                 {1, 2, 3.0000002f},  // 4: one ulp from 0: new, id 2
                 {0.0f, 0, 0}};       // 5: as 1
  const Weld w = weld_positions(m);
  EXPECT_EQ(w.id, (std::vector<int>{0, 1, 0, 1, 2, 1}));
  EXPECT_EQ(w.count, 3);
  const Weld from_span = weld_positions(std::span<const Eigen::Vector3f>(m.positions));
  EXPECT_EQ(from_span.id, w.id);
  EXPECT_EQ(from_span.count, w.count);
}

TEST(Weld, EmptyMeshHasNoVertices) {
  const Weld w = weld_positions(Mesh{});
  EXPECT_TRUE(w.id.empty());
  EXPECT_EQ(w.count, 0);
}

}  // namespace
}  // namespace e3d
