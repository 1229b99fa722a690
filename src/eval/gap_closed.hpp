#pragma once
// Gap closed (issue 15): the fraction of the distance from the low-quality input (LQ) to the
// high-quality source (HQ) that a refined model covers on one metric,
//     closed = (LQ − refined) / (LQ − HQ),
// so 1 means the refined model reached HQ, 0 that it is no better than LQ, and a negative value
// that the loop made it worse. It reads the same for metrics where lower is better (MSE, Chamfer,
// normal angle: HQ's own value is 0) and where higher is better (the signs cancel).

namespace e3d {

// NaN when any value is not finite, or when |LQ − HQ| ≤ tolerance · max(1, |LQ|, |HQ|): LQ
// already equals HQ and there is no gap to close (undefined, not a division by zero).
[[nodiscard]] double gap_closed(double lq, double refined, double hq, double tolerance = 1e-12);

}  // namespace e3d
