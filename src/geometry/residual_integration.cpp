#include "geometry/residual_integration.hpp"

#include <omp.h>
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "core/error.hpp"

namespace e3d {
namespace {

// Below this many cells a loop runs on one thread: an OpenMP barrier costs more than the loop.
constexpr std::ptrdiff_t kParallelMin = 32768;
// Reductions sum fixed blocks of this many elements, then the block sums in order, so that the
// result is the same for any thread count.
constexpr std::ptrdiff_t kBlock = 4096;
constexpr double kOmega = 0.8;  // damped Jacobi
// Coarse corrections are scaled by this factor: piecewise-constant prolongation (unsmoothed
// aggregation) underestimates smooth errors, and over-correcting is the known remedy. 1.5 halved
// the CG iterations (34 → 18) on a 500k-pixel disc with a smooth right-hand side, 1.3–1.7 alike;
// symmetric at every level, so the V-cycle stays a valid CG preconditioner. (integrate_bini keeps
// 1.0: there the factor made its outer reweighting oscillate; this solve has no outer loop.)
constexpr double kCoarseScale = 1.5;
constexpr std::size_t kCoarsest = 64;  // the coarsest level is solved exactly (dense Cholesky)

bool single_channel_of(const Image& im, int h, int w) {
  return im.height() == h && im.width() == w && im.channels() == 1;
}

// Σ over [0, n) of f(begin, end) (the partial sum of one block), in fixed blocks.
template <typename F>
double block_sum(std::ptrdiff_t n, int nt, F&& f) {
  const std::ptrdiff_t blocks = (n + kBlock - 1) / kBlock;
  std::vector<double> part(static_cast<std::size_t>(blocks), 0.0);
#pragma omp parallel for schedule(static) num_threads(nt) if (n >= kParallelMin)
  for (std::ptrdiff_t k = 0; k < blocks; ++k) {
    part[static_cast<std::size_t>(k)] = f(k * kBlock, std::min(n, (k + 1) * kBlock));
  }
  double s = 0.0;
  for (const double v : part) s += v;
  return s;
}

// g's slope of a region pixel's normal; a zero or non-finite normal is the caller's error.
Eigen::Vector2d slope_at(const float* n, double min_z, int x, int y, const char* which) {
  const Eigen::Vector3d v(n[0], n[1], n[2]);
  const std::optional<Eigen::Vector2d> s = depth_slope(v, min_z);
  if (!s) {
    throw InputError(std::string("residual gradients: the ") + which + " normal at pixel (x " +
                     std::to_string(x) + ", y " + std::to_string(y) + ") is " +
                     (v.allFinite() ? "zero" : "not finite") +
                     "; every pixel of the change region needs a unit normal");
  }
  return *s;
}

// ---- Multigrid on the region's bounding box.

// A coarse level: a dense h×w grid holding a weighted 4-neighbour graph Laplacian plus a
// "ground" diagonal (the Dirichlet edges and λ of the fine cells it aggregates). Arrays hold
// pad = w + 1 zeros before and after the cells, so the 5-point stencil needs no bounds test (the
// right weight of the last column and the down weight of the last row are 0).
struct Level {
  int h = 0;
  int w = 0;
  std::ptrdiff_t n = 0;
  std::ptrdiff_t pad = 0;
  std::vector<double> wr, wd, ground, diag, inv, x, b, r;
  Level(int height, int width)
      : h(height), w(width), n(static_cast<std::ptrdiff_t>(height) * width), pad(width + 1) {
    const auto size = static_cast<std::size_t>(n + 2 * pad);
    for (auto* v : {&wr, &wd, &ground, &diag, &inv, &x, &b, &r}) v->assign(size, 0.0);
  }
  static double* at(std::vector<double>& v, std::ptrdiff_t pad) { return v.data() + pad; }
};

class Multigrid {
 public:
  // The fine grid: `active` (h0·w0 cells with a ring of inactive cells on every side), Dirichlet
  // zero on inactive cells, diagonal c = 4 + λ on active ones.
  // `active` points at cell 0 of h0·w0 cells with w0 + 1 readable cells before and after.
  Multigrid(const std::uint8_t* active, const double* diag, const double* ground, int h0, int w0,
            int nt)
      : active_(active), diag_(diag), h0_(h0), w0_(w0), nt_(nt) {
    int h = (h0 + 1) / 2;
    int w = (w0 + 1) / 2;
    while (true) {
      levels_.emplace_back(h, w);
      if (static_cast<std::size_t>(h) * static_cast<std::size_t>(w) <= kCoarsest) break;
      h = (h + 1) / 2;
      w = (w + 1) / 2;
    }
    build_level1(ground);
    for (std::size_t k = 1; k < levels_.size(); ++k) build_coarse(levels_[k - 1], levels_[k]);
    for (Level& l : levels_) finish(l);
    factor_coarsest();
  }

  // z = M⁻¹ r for the fine grid (padded vectors of h0·w0 cells, zero on inactive cells); returns
  // r · z. Pre-smoothing from zero, restriction of its residual, coarse correction, post-smoothing.
  double precondition(const double* r, double* z, double* work) {
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(h0_) * w0_;
    const std::uint8_t* m = active_;
    const double* d = diag_;
    double* x = work;
#pragma omp parallel for schedule(static) num_threads(nt_) if (n >= kParallelMin)
    for (std::ptrdiff_t i = 0; i < n; ++i) x[i] = m[i] ? kOmega / d[i] * r[i] : 0.0;
    Level& l1 = levels_[0];
    double* b1 = Level::at(l1.b, l1.pad);
    const int w1 = l1.w;
#pragma omp parallel for schedule(static) num_threads(nt_) if (n >= kParallelMin)
    for (int cy = 0; cy < l1.h; ++cy) {
      for (int cx = 0; cx < w1; ++cx) {
        double v = 0.0;
        for (int dy = 0; dy < 2; ++dy) {
          const int y = 2 * cy + dy;
          if (y >= h0_) continue;
          for (int dx = 0; dx < 2; ++dx) {
            const int xx = 2 * cx + dx;
            if (xx >= w0_) continue;
            const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(y) * w0_ + xx;
            if (m[i]) v += r[i] - apply_at(x, i);
          }
        }
        b1[static_cast<std::ptrdiff_t>(cy) * w1 + cx] = v;
      }
    }
    cycle(0);
    const double* e1 = Level::at(l1.x, l1.pad);
#pragma omp parallel for schedule(static) num_threads(nt_) if (n >= kParallelMin)
    for (int y = 0; y < h0_; ++y) {
      const double* crow = e1 + static_cast<std::ptrdiff_t>(y / 2) * w1;
      for (int xx = 0; xx < w0_; ++xx) {
        const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(y) * w0_ + xx;
        if (m[i]) x[i] += kCoarseScale * crow[xx / 2];
      }
    }
    return block_sum(n, nt_, [&](std::ptrdiff_t b, std::ptrdiff_t e) {
      double acc = 0.0;
      for (std::ptrdiff_t i = b; i < e; ++i) {
        const double zi = m[i] ? x[i] + kOmega / d[i] * (r[i] - apply_at(x, i)) : 0.0;
        z[i] = zi;
        acc += r[i] * zi;
      }
      return acc;
    });
  }

  // (A p)_i on the fine grid; p is zero on inactive cells.
  [[nodiscard]] double apply_at(const double* p, std::ptrdiff_t i) const {
    return diag_[i] * p[i] - (p[i - 1] + p[i + 1] + p[i - w0_] + p[i + w0_]);
  }

 private:
  // Level 1 from the fine grid: a coarse edge weight sums the fine active–active edges leaving
  // the 2×2 aggregate to the right (down); ground sums the fine cells' ground (their prior weight,
  // plus their Dirichlet edges with the fixed boundary).
  void build_level1(const double* fine_ground) {
    Level& l = levels_[0];
    const std::uint8_t* m = active_;
    double* wr = Level::at(l.wr, l.pad);
    double* wd = Level::at(l.wd, l.pad);
    double* g = Level::at(l.ground, l.pad);
    for (int y = 0; y < h0_; ++y) {
      for (int x = 0; x < w0_; ++x) {
        const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(y) * w0_ + x;
        if (!m[i]) continue;
        const std::ptrdiff_t c = static_cast<std::ptrdiff_t>(y / 2) * l.w + x / 2;
        g[c] += fine_ground[i];
        if (x % 2 == 1 && m[i + 1]) wr[c] += 1.0;
        if (y % 2 == 1 && m[i + w0_]) wd[c] += 1.0;
      }
    }
  }

  static void build_coarse(const Level& f, Level& c) {
    const double* fwr = f.wr.data() + f.pad;
    const double* fwd = f.wd.data() + f.pad;
    const double* fg = f.ground.data() + f.pad;
    double* cwr = Level::at(c.wr, c.pad);
    double* cwd = Level::at(c.wd, c.pad);
    double* cg = Level::at(c.ground, c.pad);
    for (int cy = 0; cy < c.h; ++cy) {
      for (int cx = 0; cx < c.w; ++cx) {
        const int x0 = 2 * cx;
        const int y0 = 2 * cy;
        const bool has_x1 = x0 + 1 < f.w;
        const bool has_y1 = y0 + 1 < f.h;
        const std::ptrdiff_t f0 = static_cast<std::ptrdiff_t>(y0) * f.w + x0;
        const std::ptrdiff_t f1 = f0 + f.w;
        // Edges inside the aggregate cancel in PᵀAP; those leaving it add up.
        double g = fg[f0];
        double wr = has_x1 ? fwr[f0 + 1] : fwr[f0];
        double wd = has_y1 ? 0.0 : fwd[f0];
        if (has_x1) {
          g += fg[f0 + 1];
          if (!has_y1) wd += fwd[f0 + 1];
        }
        if (has_y1) {
          g += fg[f1];
          wd += fwd[f1];
          if (has_x1) {
            g += fg[f1 + 1];
            wr += fwr[f1 + 1];
            wd += fwd[f1 + 1];
          } else {
            wr += fwr[f1];
          }
        }
        const std::ptrdiff_t ci = static_cast<std::ptrdiff_t>(cy) * c.w + cx;
        cg[ci] = g;
        cwr[ci] = wr;
        cwd[ci] = wd;
      }
    }
  }

  static void finish(Level& l) {
    const double* wr = l.wr.data() + l.pad;
    const double* wd = l.wd.data() + l.pad;
    const double* g = l.ground.data() + l.pad;
    double* d = Level::at(l.diag, l.pad);
    double* inv = Level::at(l.inv, l.pad);
    for (std::ptrdiff_t i = 0; i < l.n; ++i) {
      const double v = wr[i] + wd[i] + g[i] + wr[i - 1] + wd[i - l.w];
      d[i] = v;
      inv[i] = v > 0.0 ? 1.0 / v : 0.0;
    }
  }

  // The coarsest level's matrix on its non-empty cells, factored once.
  void factor_coarsest() {
    Level& l = levels_.back();
    const double* d = l.diag.data() + l.pad;
    for (std::ptrdiff_t i = 0; i < l.n; ++i) {
      if (d[i] > 0.0) coarse_cells_.push_back(i);
    }
    const auto k = static_cast<Eigen::Index>(coarse_cells_.size());
    if (k == 0) return;
    std::vector<Eigen::Index> slot(static_cast<std::size_t>(l.n), -1);
    for (Eigen::Index j = 0; j < k; ++j) slot[static_cast<std::size_t>(coarse_cells_[j])] = j;
    Eigen::MatrixXd a = Eigen::MatrixXd::Zero(k, k);
    const double* wr = l.wr.data() + l.pad;
    const double* wd = l.wd.data() + l.pad;
    for (Eigen::Index j = 0; j < k; ++j) {
      const std::ptrdiff_t i = coarse_cells_[static_cast<std::size_t>(j)];
      a(j, j) = d[i];
      const auto link = [&](std::ptrdiff_t other, double weight) {
        if (weight == 0.0 || other >= l.n) return;
        const Eigen::Index o = slot[static_cast<std::size_t>(other)];
        a(j, o) -= weight;
        a(o, j) -= weight;
      };
      link(i + 1, wr[i]);
      link(i + l.w, wd[i]);
    }
    coarse_llt_.compute(a);
    if (coarse_llt_.info() != Eigen::Success) {
      throw SolverError(
          "integrate_residual: the coarsest multigrid level is not positive definite");
    }
  }

  static void residual(Level& l) {
    const double* wr = l.wr.data() + l.pad;
    const double* wd = l.wd.data() + l.pad;
    const double* d = l.diag.data() + l.pad;
    const double* x = l.x.data() + l.pad;
    const double* b = l.b.data() + l.pad;
    double* r = Level::at(l.r, l.pad);
    const std::ptrdiff_t w = l.w;
    for (std::ptrdiff_t i = 0; i < l.n; ++i) {
      r[i] = b[i] - (d[i] * x[i] - wr[i] * x[i + 1] - wr[i - 1] * x[i - 1] - wd[i] * x[i + w] -
                     wd[i - w] * x[i - w]);
    }
  }

  static void smooth(Level& l) {
    residual(l);
    const double* inv = l.inv.data() + l.pad;
    const double* r = l.r.data() + l.pad;
    double* x = Level::at(l.x, l.pad);
    for (std::ptrdiff_t i = 0; i < l.n; ++i) x[i] += kOmega * inv[i] * r[i];
  }

  // One V-cycle on level k from x = 0 with right-hand side l.b. Coarse levels are a quarter of the
  // fine grid and smaller, so they run on one thread.
  void cycle(std::size_t k) {
    Level& l = levels_[k];
    std::fill(l.x.begin(), l.x.end(), 0.0);
    if (k + 1 == levels_.size()) {
      if (coarse_cells_.empty()) return;
      Eigen::VectorXd rhs(static_cast<Eigen::Index>(coarse_cells_.size()));
      const double* b = l.b.data() + l.pad;
      for (std::size_t j = 0; j < coarse_cells_.size(); ++j) {
        rhs[static_cast<Eigen::Index>(j)] = b[coarse_cells_[j]];
      }
      const Eigen::VectorXd sol = coarse_llt_.solve(rhs);
      double* x = Level::at(l.x, l.pad);
      for (std::size_t j = 0; j < coarse_cells_.size(); ++j) {
        x[coarse_cells_[j]] = sol[static_cast<Eigen::Index>(j)];
      }
      return;
    }
    smooth(l);
    residual(l);
    Level& c = levels_[k + 1];
    const double* r = l.r.data() + l.pad;
    double* cb = Level::at(c.b, c.pad);
    for (int cy = 0; cy < c.h; ++cy) {
      for (int cx = 0; cx < c.w; ++cx) {
        double v = 0.0;
        for (int dy = 0; dy < 2 && 2 * cy + dy < l.h; ++dy) {
          for (int dx = 0; dx < 2 && 2 * cx + dx < l.w; ++dx) {
            v += r[static_cast<std::ptrdiff_t>(2 * cy + dy) * l.w + 2 * cx + dx];
          }
        }
        cb[static_cast<std::ptrdiff_t>(cy) * c.w + cx] = v;
      }
    }
    cycle(k + 1);
    const double* cx_ = c.x.data() + c.pad;
    const double* inv = l.inv.data() + l.pad;
    double* x = Level::at(l.x, l.pad);
    for (int y = 0; y < l.h; ++y) {
      for (int xx = 0; xx < l.w; ++xx) {
        const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(y) * l.w + xx;
        if (inv[i] > 0.0)
          x[i] += kCoarseScale * cx_[static_cast<std::ptrdiff_t>(y / 2) * c.w + xx / 2];
      }
    }
    smooth(l);
  }

  const std::uint8_t* active_;
  const double* diag_;
  int h0_;
  int w0_;
  int nt_;
  std::vector<Level> levels_;
  std::vector<std::ptrdiff_t> coarse_cells_;
  Eigen::LLT<Eigen::MatrixXd> coarse_llt_;
};

// Padded vector: data()[-pad .. n + pad) exists and the padding stays 0.
struct Padded {
  std::vector<double> storage;
  std::ptrdiff_t pad;
  Padded(std::ptrdiff_t n, std::ptrdiff_t padding)
      : storage(static_cast<std::size_t>(n + 2 * padding), 0.0), pad(padding) {}
  double* data() { return storage.data() + pad; }
};

}  // namespace

std::optional<Eigen::Vector2d> depth_slope(const Eigen::Vector3d& normal, double min_normal_z) {
  const double len = normal.norm();
  if (!std::isfinite(len) || len < 1e-6) return std::nullopt;
  const double z = std::max(normal.z() / len, min_normal_z);
  return Eigen::Vector2d((normal.x() / len) / z, -(normal.y() / len) / z);
}

ResidualGradients residual_gradients(const Image& target_normals, const Image& null_normals,
                                     const Image& region, double min_normal_z) {
  const int h = target_normals.height();
  const int w = target_normals.width();
  if (target_normals.empty() || target_normals.channels() != 3 || null_normals.height() != h ||
      null_normals.width() != w || null_normals.channels() != 3 ||
      !single_channel_of(region, h, w)) {
    throw InputError(
        "residual gradients: the target and null normals must be H×W×3 and the region H×W×1 of "
        "one size");
  }
  if (!(min_normal_z > 0.0 && min_normal_z <= 1.0)) {
    throw InputError("residual gradients: min_normal_z must lie in (0, 1]");
  }
  ResidualGradients g{Image(h, w, 1, 0.0f), Image(h, w, 1, 0.0f)};
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (!(region.at(y, x) > 0.5f)) continue;
      const Eigen::Vector2d t = slope_at(target_normals.pixel(y, x), min_normal_z, x, y, "target");
      const Eigen::Vector2d n = slope_at(null_normals.pixel(y, x), min_normal_z, x, y, "null");
      g.u.at(y, x) = static_cast<float>(t.x() - n.x());
      g.v.at(y, x) = static_cast<float>(t.y() - n.y());
    }
  }
  return g;
}

ResidualSolveResult integrate_residual(const ResidualGradients& g, const Image& region,
                                       const ResidualSolveOptions& options,
                                       const Image* anchor_weight) {
  const int h = region.height();
  const int w = region.width();
  if (region.empty() || region.channels() != 1 || !single_channel_of(g.u, h, w) ||
      !single_channel_of(g.v, h, w)) {
    throw InputError("integrate_residual: g.u, g.v and the region must be H×W×1 of one size");
  }
  if (options.free_boundary && !(options.lambda > 0.0)) {
    throw InputError(
        "integrate_residual: a free boundary needs λ > 0 (otherwise a part of the region without "
        "an anchor leaves Δz's constant undetermined)");
  }
  if (anchor_weight != nullptr && !single_channel_of(*anchor_weight, h, w)) {
    throw InputError("integrate_residual: the anchor weights must be H×W×1 of the region's size");
  }
  if (!std::isfinite(options.lambda) || options.lambda < 0.0 ||
      !(options.cg_tolerance > 0.0 && std::isfinite(options.cg_tolerance)) ||
      options.max_cg_iterations < 1) {
    throw InputError(
        "integrate_residual: λ must be ≥ 0, cg_tolerance positive and finite, "
        "max_cg_iterations ≥ 1");
  }
  ResidualSolveResult result;
  result.delta = Image(h, w, 1, 0.0f);

  int y0 = h, y1 = -1, x0 = w, x1 = -1;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (region.at(y, x) > 0.5f) {
        y0 = std::min(y0, y);
        y1 = std::max(y1, y);
        x0 = std::min(x0, x);
        x1 = std::max(x1, x);
        ++result.unknowns;
      }
    }
  }
  if (result.unknowns == 0) return result;

  // The box with a ring of inactive cells: cell (yy, xx) is pixel (y0 − 1 + yy, x0 − 1 + xx).
  const int bh = y1 - y0 + 3;
  const int bw = x1 - x0 + 3;
  const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(bh) * bw;
  const std::ptrdiff_t pad = bw + 1;
  std::vector<std::uint8_t> active_storage(static_cast<std::size_t>(n + 2 * pad), 0);
  std::uint8_t* active = active_storage.data() + pad;
  std::vector<double> gu(static_cast<std::size_t>(n), 0.0), gv(static_cast<std::size_t>(n), 0.0);
  for (int yy = 1; yy + 1 < bh; ++yy) {
    for (int xx = 1; xx + 1 < bw; ++xx) {
      const int y = y0 - 1 + yy;
      const int x = x0 - 1 + xx;
      const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(yy) * bw + xx;
      if (!(region.at(y, x) > 0.5f)) continue;
      active[i] = 1;
      const double u = g.u.at(y, x);
      const double v = g.v.at(y, x);
      if (!std::isfinite(u) || !std::isfinite(v)) {
        throw InputError("integrate_residual: non-finite residual gradient at pixel (x " +
                         std::to_string(x) + ", y " + std::to_string(y) + ")");
      }
      gu[static_cast<std::size_t>(i)] = u;
      gv[static_cast<std::size_t>(i)] = v;
    }
  }
  // b = −Dᵀ t: each edge i → j with target t_ij adds −t_ij to b_i and +t_ij to b_j. Edges of the
  // ring cells reach into the box only (their outer neighbours are inactive with g = 0).
  Padded b(n, pad);
  double* bd = b.data();
  for (int yy = 0; yy < bh; ++yy) {
    for (int xx = 0; xx < bw; ++xx) {
      const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(yy) * bw + xx;
      const auto ui = static_cast<std::size_t>(i);
      // A free boundary keeps only the edges inside R; a fixed one also those to Δz = 0 outside.
      const auto edge = [&](std::ptrdiff_t j) {
        return options.free_boundary ? active[i] && active[j] : active[i] || active[j];
      };
      if (xx + 1 < bw && edge(i + 1)) {
        const double t = 0.5 * (gu[ui] + gu[ui + 1]);
        bd[i] -= t;
        bd[i + 1] += t;
      }
      if (yy + 1 < bh && edge(i + bw)) {
        const double t = 0.5 * (gv[ui] + gv[ui + static_cast<std::size_t>(bw)]);
        bd[i] -= t;
        bd[i + bw] += t;
      }
    }
  }
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    if (!active[i]) bd[i] = 0.0;  // Dirichlet cells are not unknowns
  }

  const int nt = options.threads > 0 ? options.threads : omp_get_max_threads();
  const double bb = block_sum(n, nt, [&](std::ptrdiff_t s, std::ptrdiff_t e) {
    double acc = 0.0;
    for (std::ptrdiff_t i = s; i < e; ++i) acc += bd[i] * bd[i];
    return acc;
  });
  if (!std::isfinite(bb)) throw SolverError("integrate_residual: non-finite right-hand side");
  if (bb == 0.0) return result;  // Δz = 0 exactly: "no change" is bit-exact

  // The operator's diagonal per cell: its edges (all four with the fixed boundary, those inside R
  // with the free one), λ and its anchor weight; the ground is what of it is not an edge inside R.
  std::vector<double> diag(static_cast<std::size_t>(n), 0.0), ground(static_cast<std::size_t>(n));
  for (int yy = 1; yy + 1 < bh; ++yy) {
    for (int xx = 1; xx + 1 < bw; ++xx) {
      const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(yy) * bw + xx;
      if (!active[i]) continue;
      const int links = active[i - 1] + active[i + 1] + active[i - bw] + active[i + bw];
      double a = options.lambda;
      if (anchor_weight != nullptr) {
        const double v = anchor_weight->at(y0 - 1 + yy, x0 - 1 + xx);
        if (!(v >= 0.0) || !std::isfinite(v)) {
          throw InputError("integrate_residual: anchor weights must be finite and ≥ 0");
        }
        a += v;
      }
      const double gi = a + (options.free_boundary ? 0.0 : 4.0 - links);
      ground[static_cast<std::size_t>(i)] = gi;
      diag[static_cast<std::size_t>(i)] = links + gi;
    }
  }

  // PCG from x = 0.
  Multigrid mg(active, diag.data(), ground.data(), bh, bw, nt);
  Padded p(n, pad), work(n, pad);
  std::vector<double> x(static_cast<std::size_t>(n), 0.0), r(bd, bd + n),
      q(static_cast<std::size_t>(n)), z(static_cast<std::size_t>(n));
  double* pp = p.data();
  double* xd = x.data();
  double* rd = r.data();
  double* qd = q.data();
  double* zd = z.data();
  double rz = mg.precondition(rd, zd, work.data());
  std::copy(z.begin(), z.end(), pp);
  const double threshold = options.cg_tolerance * options.cg_tolerance * bb;
  double rr = bb;
  int it = 0;
  while (rr > threshold && it < options.max_cg_iterations) {
    const double pq = block_sum(n, nt, [&](std::ptrdiff_t s, std::ptrdiff_t e) {
      double acc = 0.0;
      for (std::ptrdiff_t i = s; i < e; ++i) {
        const double v = active[i] ? mg.apply_at(pp, i) : 0.0;
        qd[i] = v;
        acc += pp[i] * v;
      }
      return acc;
    });
    if (!(pq > 0.0) || !std::isfinite(pq)) {
      if (pq == 0.0) break;
      throw SolverError("integrate_residual: CG broke down after " + std::to_string(it) +
                        " iterations (p·Ap = " + std::to_string(pq) + ")");
    }
    const double alpha = rz / pq;
    rr = block_sum(n, nt, [&](std::ptrdiff_t s, std::ptrdiff_t e) {
      double acc = 0.0;
      for (std::ptrdiff_t i = s; i < e; ++i) {
        xd[i] += alpha * pp[i];
        rd[i] -= alpha * qd[i];
        acc += rd[i] * rd[i];
      }
      return acc;
    });
    ++it;
    if (!std::isfinite(rr)) {
      throw SolverError("integrate_residual: CG diverged after " + std::to_string(it) +
                        " iterations");
    }
    if (rr <= threshold) break;
    const double rz_new = mg.precondition(rd, zd, work.data());
    if (!(rz_new > 0.0)) break;
    const double beta = rz_new / rz;
    rz = rz_new;
#pragma omp parallel for schedule(static) num_threads(nt) if (n >= kParallelMin)
    for (std::ptrdiff_t i = 0; i < n; ++i) pp[i] = zd[i] + beta * pp[i];
  }
  result.cg_iterations = it;
  result.relative_residual = std::sqrt(rr / bb);
  for (int yy = 1; yy + 1 < bh; ++yy) {
    for (int xx = 1; xx + 1 < bw; ++xx) {
      const std::ptrdiff_t i = static_cast<std::ptrdiff_t>(yy) * bw + xx;
      if (active[i]) {
        result.delta.at(y0 - 1 + yy, x0 - 1 + xx) = static_cast<float>(xd[i]);
      }
    }
  }
  return result;
}

}  // namespace e3d
