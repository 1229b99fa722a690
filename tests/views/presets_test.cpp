#include "views/presets.hpp"

#include <gtest/gtest.h>

#include <set>

#include "core/error.hpp"

namespace e3d {
namespace {

TEST(ViewPresets, MainScheduleIsTheTwelveViewsOfTheDesign) {
  const auto views = main_schedule();
  ASSERT_EQ(views.size(), 12u);
  std::set<std::pair<double, double>> unique;
  for (const auto& v : views) unique.insert({v.yaw_deg, v.pitch_deg});
  EXPECT_EQ(unique.size(), 12u);
  EXPECT_TRUE(unique.count({270.0, -45.0}));
  EXPECT_EQ(views.front(), (ViewAngles{0, 0}));
  EXPECT_EQ(view_preset("main"), views);
  EXPECT_EQ(view_preset("ring8").size(), 8u);
  EXPECT_THROW(view_preset("nope"), InputError);
}

TEST(ViewPresets, ParsesAndRejectsViewLists) {
  const auto v = parse_views(" 0,0; 90 , -45 ;200.5,10;");
  ASSERT_EQ(v.size(), 3u);
  EXPECT_EQ(v[1], (ViewAngles{90, -45}));
  EXPECT_DOUBLE_EQ(v[2].yaw_deg, 200.5);
  EXPECT_THROW(parse_views("0"), InputError);
  EXPECT_THROW(parse_views("0,abc"), InputError);
  EXPECT_THROW(parse_views("0,nan"), InputError);
  EXPECT_THROW(parse_views("0,120"), InputError);
  EXPECT_THROW(parse_views(";"), InputError);
}

}  // namespace
}  // namespace e3d
