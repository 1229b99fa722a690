#pragma once
// Named sets of views and the textual view syntax of the command line.

#include <string>
#include <vector>

namespace e3d {

struct ViewAngles {
  double yaw_deg = 0.0;
  double pitch_deg = 0.0;
  friend bool operator==(const ViewAngles&, const ViewAngles&) = default;
};

// The main schedule of DESIGN.md section 4: yaw ∈ {0, 90, 180, 270} × pitch ∈ {0, 45, −45}, in
// that order (pitch outer: the four horizontal views first).
std::vector<ViewAngles> main_schedule();

// Presets: "main" (the 12 views above), "ring8" (yaw every 45°, pitch 0), "cube" (the 6 axis
// directions), "front" (yaw 0, pitch 0). Throws InputError naming the valid presets.
std::vector<ViewAngles> view_preset(const std::string& name);
const char* view_preset_names();

// Parses "yaw,pitch;yaw,pitch;..." (degrees; spaces allowed). Throws InputError naming the bad
// entry for anything else, including NaN/inf and |pitch| > 90.
std::vector<ViewAngles> parse_views(const std::string& text);

}  // namespace e3d
