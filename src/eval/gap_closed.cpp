#include "eval/gap_closed.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace e3d {

double gap_closed(double lq, double refined, double hq, double tolerance) {
  if (!std::isfinite(lq) || !std::isfinite(refined) || !std::isfinite(hq)) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  const double gap = lq - hq;
  if (std::abs(gap) <= tolerance * std::max({1.0, std::abs(lq), std::abs(hq)})) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  return (lq - refined) / gap;
}

}  // namespace e3d
