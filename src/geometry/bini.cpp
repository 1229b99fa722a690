#include "geometry/bini.hpp"

#include <omp.h>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "geometry/bini_multigrid.hpp"
#include "geometry/bini_solvers.hpp"
#include "geometry/bini_system.hpp"

namespace e3d {
namespace {

using bini_detail::block_sums;
using bini_detail::Grid;
using bini_detail::IcSolver;
using bini_detail::Index;
using bini_detail::kParallelMin;
using bini_detail::MgSolver;
using bini_detail::solve_cg;
using bini_detail::solve_cg_mg;
using bini_detail::System;

void check_layer(const Image& image, const char* name, int height, int width) {
  if (image.height() != height || image.width() != width || image.channels() != 1) {
    throw InputError("integrate_bini: the " + std::string(name) + " is " +
                     std::to_string(image.height()) + "×" + std::to_string(image.width()) + "×" +
                     std::to_string(image.channels()) + ", expected " + std::to_string(height) +
                     "×" + std::to_string(width) + "×1 (the size of the normal map)");
  }
}

void check_positive(double value, const char* name) {
  if (!std::isfinite(value) || value <= 0.0) {
    throw InputError("integrate_bini: option " + std::string(name) + " = " + std::to_string(value) +
                     " must be positive and finite");
  }
}

// integrate_bini's per-pixel arrays, for the energy, the weights' update and the system's build
// (z padded; wu, wv, sq, thu and thv with one element more, see there).
struct PixelArrays {
  const double* z;
  const double* sz;
  const double* sq;
  const double* hu;  // targets n_x (scaled form) or n_x / n_z
  const double* hv;
  const double* thu;  // sz · hu
  const double* thv;
  const double* prior;
  const double* lambda;
  double* wu;  // the bilateral weights
  double* wv;
  double* b;  // the system's right-hand side
  double k;
};

// Pixels [begin, end) (one block of at most kBlock) of the energy E(z) of bini.hpp, summed in
// sum_lanes' order; with `reweigh`, first the bilateral weights from z (bini.hpp, "Iteration" and
// "Scaled form"): w_u = sigmoid(k · s_z² ((u−)² − (u+)²)), w_v likewise, a missing difference
// counting as 0. term is scratch for the block's per-pixel terms. The neighbours are read at the
// segments' constant offsets and the present ones picked by selects, so that the loops vectorize
// with them; a missing neighbour's value is read and dropped.
__attribute__((target_clones("avx2", "default"))) double energy_span(const Grid& g,
                                                                     const PixelArrays& e,
                                                                     bool reweigh, Index begin,
                                                                     Index end, double* term) {
  const double* z = e.z;
  const std::uint8_t* hl = g.has_left.data();
  const std::uint8_t* hr = g.has_right.data();
  const std::uint8_t* hup = g.has_up.data();
  const std::uint8_t* hdn = g.has_down.data();
  double* wu = e.wu;
  double* wv = e.wv;
  const double* sq = e.sq;
  const double* sz = e.sz;
  const double* gu = e.hu;
  const double* gv = e.hv;
  const double* prior = e.prior;
  const double* lambda = e.lambda;
  const double kk = e.k;
  const Index first = begin;
  double* t_out = term - first;
  const auto piece = [&](Index from, Index stop, Index ou, Index od) {
    if (reweigh) {
      for (Index i = from; i < stop; ++i) {
        // Every value is loaded, then the present ones selected (a
        // load only under its condition would keep the loop from
        // vectorizing).
        const double zi = z[i];
        const double zr = z[i + 1];
        const double zl = z[i - 1];
        const double zd = z[i + od];
        const double zu = z[i - ou];
        const double fu = hr[i] ? zr - zi : 0.0;
        const double bu = hl[i] ? zi - zl : 0.0;
        const double fv = hdn[i] ? zd - zi : 0.0;
        const double bv = hup[i] ? zi - zu : 0.0;
        wu[i] = kk * sq[i] * (bu * bu - fu * fu);
        wv[i] = kk * sq[i] * (bv * bv - fv * fv);
      }
      bini_detail::sigmoid_span(wu, from, stop);
      bini_detail::sigmoid_span(wv, from, stop);
    }
    for (Index i = from; i < stop; ++i) {
      const double zi = z[i];
      const double szi = sz[i];
      const double wui = wu[i];
      const double wvi = wv[i];
      const double rr = szi * (z[i + 1] - zi) - gu[i];
      const double rl = szi * (zi - z[i - 1]) - gu[i];
      const double rd = szi * (z[i + od] - zi) - gv[i];
      const double ru = szi * (zi - z[i - ou]) - gv[i];
      const double er = wui * rr * rr;
      const double el = (1.0 - wui) * rl * rl;
      const double ed = wvi * rd * rd;
      const double eu = (1.0 - wvi) * ru * ru;
      double t = 0.0;
      t += hr[i] ? er : 0.0;
      t += hl[i] ? el : 0.0;
      t += hdn[i] ? ed : 0.0;
      t += hup[i] ? eu : 0.0;
      const double dz = zi - prior[i];
      t_out[i] = t + lambda[i] * dz * dz;
    }
  };
  bini_detail::for_each_segment(g, begin, end, bini_detail::segment_of(g, begin), piece);
  return bini_detail::sum_lanes<1>(
      0, end - first, [&](Index i, std::array<double, 1>& acc) { acc[0] += term[i]; })[0];
}

// The normal equations of E for fixed weights, part 1, pixels [begin, end): the right and down
// edges' weights (w_u s_z,i² + (1 − w_u,j) s_z,j²; bini.hpp) and weighted targets, 0 where the
// neighbour is missing. Neighbours at the segments' constant offsets, selects: it vectorizes.
__attribute__((target_clones("avx2", "default"))) void build_edges(const Grid& g,
                                                                   const PixelArrays& a, System& s,
                                                                   Index begin, Index end) {
  const std::uint8_t* hr = g.has_right.data();
  const std::uint8_t* hd = g.has_down.data();
  float* wr = s.wr.data();
  float* wd = s.wd.data();
  double* gr = s.gr.data();
  double* gd = s.gd.data();
  const double* wu = a.wu;
  const double* wv = a.wv;
  const double* sq = a.sq;
  const double* thu = a.thu;
  const double* thv = a.thv;
  const auto piece = [&](Index from, Index stop, Index /*ou*/, Index od) {
    for (Index i = from; i < stop; ++i) {
      const double ar = wu[i];
      const double cr = 1.0 - wu[i + 1];
      const auto wr_i = static_cast<float>(ar * sq[i] + cr * sq[i + 1]);
      const double gr_i = ar * thu[i] + cr * thu[i + 1];
      const Index j = i + od;
      const double ad = wv[i];
      const double cd = 1.0 - wv[j];
      const auto wd_i = static_cast<float>(ad * sq[i] + cd * sq[j]);
      const double gd_i = ad * thv[i] + cd * thv[j];
      wr[i] = hr[i] ? wr_i : 0.0f;
      gr[i] = hr[i] ? gr_i : 0.0;
      wd[i] = hd[i] ? wd_i : 0.0f;
      gd[i] = hd[i] ? gd_i : 0.0;
    }
  };
  bini_detail::for_each_segment(g, begin, end, bini_detail::segment_of(g, begin), piece);
}

// Part 2, after part 1 for every pixel: the up weight's copy, the diagonal (Σ edge weights + λ),
// its inverse (the Jacobi smoother's) and b = λ d + Σ of the edges' targets (bini.hpp).
__attribute__((target_clones("avx2", "default"))) void build_rows(const Grid& g,
                                                                  const PixelArrays& a, System& s,
                                                                  Index begin, Index end) {
  const std::uint8_t* hl = g.has_left.data();
  const std::uint8_t* hu = g.has_up.data();
  const float* wr = s.wr.data();
  const float* wd = s.wd.data();
  const double* gr = s.gr.data();
  const double* gd = s.gd.data();
  float* wu = s.wu.data();
  double* diag = s.diag.data();
  float* inv = s.inv_diag.data();
  const double* lambda = a.lambda;
  const double* prior = a.prior;
  double* b = a.b;
  const auto piece = [&](Index from, Index stop, Index ou, Index /*od*/) {
    for (Index i = from; i < stop; ++i) {
      const double wl_all = wr[i - 1];
      const double gl_all = gr[i - 1];
      const double wu_all = wd[i - ou];
      const double gu_all = gd[i - ou];
      const double wl_i = hl[i] ? wl_all : 0.0;
      const double gl_i = hl[i] ? gl_all : 0.0;
      const double wu_i = hu[i] ? wu_all : 0.0;
      const double gu_i = hu[i] ? gu_all : 0.0;
      wu[i] = static_cast<float>(wu_i);
      const double d = static_cast<double>(wr[i]) + wl_i + wd[i] + wu_i + lambda[i];
      diag[i] = d;
      inv[i] = d > 0.0 ? static_cast<float>(1.0 / d) : 0.0f;
      b[i] = lambda[i] * prior[i] + gl_i - gr[i] + gu_i - gd[i];
    }
  };
  bini_detail::for_each_segment(g, begin, end, bini_detail::segment_of(g, begin), piece);
}

// Halvings of an outer step that raises the energy before the loop stays where it was.
constexpr int kMaxHalvings = 3;

// The predicted start of an outer iteration's CG (BiniOptions::predict_start): the last z plus
// the last outer step d = z − z_prev scaled by β = dᵀ(b − A z) / dᵀA d, the factor that minimizes
// the A-norm error of z + β d for the new system (a Galerkin step along d), so the start is never
// farther from the new solution, in that norm, than z itself. Also sets z_prev = z (before the
// step) and az = A z for the new z (as A z + β A d: CG then needs no operator application for its
// first residual). z is padded (bini_detail::Padded); d and ad are work vectors. Returns β (0
// where dᵀA d is not positive).
double predict_start(const Grid& g, const System& s, const std::vector<double>& b, double* z,
                     std::vector<double>& z_prev, bini_detail::Padded& d, std::vector<double>& az,
                     std::vector<double>& ad, int nt) {
  const Index n = g.n;
  double* dd = d.data();
  bini_detail::apply(g, s, z, az.data(), nt);
  const double dr = block_sums<1>(n, nt, [&](Index i, std::array<double, 1>& acc) {
    const auto ui = static_cast<std::size_t>(i);
    const double di = z[i] - z_prev[ui];
    dd[i] = di;
    z_prev[ui] = z[i];
    acc[0] += di * (b[ui] - az[ui]);
  })[0];
  const double dad = bini_detail::apply(g, s, dd, ad.data(), nt);
  const double beta = dad > 0.0 && std::isfinite(dr / dad) ? dr / dad : 0.0;
  if (beta != 0.0) {
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index i = 0; i < n; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      z[i] += beta * dd[i];
      az[ui] += beta * ad[ui];
    }
  }
  return beta;
}

}  // namespace

BiniResult integrate_bini(const BiniInput& input, const BiniOptions& options) {
  check_positive(options.pixel_size, "pixel_size");
  check_positive(options.k, "k");
  check_positive(options.cg_tolerance, "cg_tolerance");
  check_positive(options.outer_tolerance, "outer_tolerance");
  // The scaled form divides by no n_z, so it takes any clamp down to −1 (none); the literal form
  // divides by the clamped n_z, which must then be positive.
  if (options.scale_by_normal_z) {
    if (!std::isfinite(options.min_normal_z) || options.min_normal_z < -1.0 ||
        options.min_normal_z > 1.0) {
      throw InputError("integrate_bini: option min_normal_z must lie in [−1, 1]");
    }
  } else {
    check_positive(options.min_normal_z, "min_normal_z");
    if (options.min_normal_z > 1.0) {
      throw InputError("integrate_bini: option min_normal_z must not exceed 1");
    }
  }
  if (options.max_outer_iterations < 1 || options.max_cg_iterations < 1) {
    throw InputError("integrate_bini: max_outer_iterations and max_cg_iterations must be ≥ 1");
  }
  if (!std::isfinite(options.lambda1) || options.lambda1 < 0.0 || !std::isfinite(options.lambda2) ||
      options.lambda2 < 0.0) {
    throw InputError("integrate_bini: λ1 and λ2 must be finite and ≥ 0");
  }
  const Image& normals = input.normals;
  if (normals.empty() || normals.channels() != 3) {
    throw InputError("integrate_bini: the normal map must be a non-empty H×W×3 image");
  }
  const int height = normals.height();
  const int width = normals.width();
  check_layer(input.mask, "foreground mask", height, width);
  const bool has_prior = !input.prior_depth.empty();
  if (has_prior) check_layer(input.prior_depth, "prior depth", height, width);
  if (!input.prior_mask.empty()) {
    if (!has_prior)
      throw InputError("integrate_bini: a prior mask was given without a prior depth");
    check_layer(input.prior_mask, "prior mask", height, width);
  }
  if (!input.kept_mask.empty()) {
    if (!has_prior) throw InputError("integrate_bini: a kept mask was given without a prior depth");
    check_layer(input.kept_mask, "kept mask", height, width);
  }

  // ---- Grid: foreground pixels, neighbours, segments, components.
  const std::size_t npix = static_cast<std::size_t>(height) * static_cast<std::size_t>(width);
  std::vector<std::uint8_t> foreground(npix);
  for (std::size_t p = 0; p < npix; ++p) foreground[p] = input.mask.data()[p] > 0.5f ? 1 : 0;
  const Grid g = bini_detail::make_grid(foreground, height, width);
  if (g.n == 0) {
    throw InputError("integrate_bini: the foreground mask has no pixel (all background)");
  }
  const Index n = g.n;
  const auto un = static_cast<std::size_t>(n);
  const int nt = options.threads > 0 ? options.threads : omp_get_max_threads();
  const Index components = g.components;

  // ---- Per-pixel targets (pixel units) and prior. The one place where world units come in.
  // Each difference term of pixel i is (sz_i·u − hu_i)² (and likewise for v): scaled form
  // sz = n_z, hu = n_x, hv = −n_y; literal form sz = 1, hu = n_x / n_z, hv = −n_y / n_z (n_z
  // clamped, normals normalized unless told otherwise). sq = sz², th = sz·h.
  // sq, thu and thv have one element more (n), so that the system's build may read pixel i + 1 of
  // the last pixel (and drop it: it has no right neighbour).
  std::vector<double> sz(un, 1.0), hu(un), hv(un), thu(un + 1), thv(un + 1), prior(un, 0.0),
      sq(un + 1, 1.0);
  System s;
  s.lambda.assign(un, 0.0);
  for (Index i = 0; i < n; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    const auto p = static_cast<std::size_t>(g.pixel[ui]);
    const float* nv = normals.data().data() + 3 * p;
    const double nx = nv[0];
    const double ny = nv[1];
    const double nz = nv[2];
    const double len = std::sqrt(nx * nx + ny * ny + nz * nz);
    if (!std::isfinite(len) || len < 1e-6) {
      const int y = static_cast<int>(p) / width;
      const int x = static_cast<int>(p) % width;
      throw InputError("integrate_bini: the normal at pixel (x " + std::to_string(x) + ", y " +
                       std::to_string(y) + ") is " + (std::isfinite(len) ? "zero" : "not finite") +
                       "; every foreground pixel needs a unit normal");
    }
    const double scale = options.normalize_normals ? len : 1.0;
    const double z = std::max(nz / scale, options.min_normal_z);
    if (options.scale_by_normal_z) {
      sz[ui] = z;
      hu[ui] = nx / scale;
      hv[ui] = -ny / scale;
    } else {
      hu[ui] = (nx / scale) / z;
      hv[ui] = -(ny / scale) / z;
    }
    sq[ui] = sz[ui] * sz[ui];
    thu[ui] = sz[ui] * hu[ui];
    thv[ui] = sz[ui] * hv[ui];
    if (has_prior) {
      const float d = input.prior_depth.data()[p];
      const bool valid =
          std::isfinite(d) && (input.prior_mask.empty() || input.prior_mask.data()[p] > 0.5f);
      if (valid) {
        prior[ui] = static_cast<double>(d) / options.pixel_size;
        double lam = options.lambda1;
        if (!input.kept_mask.empty() && input.kept_mask.data()[p] > 0.5f) lam += options.lambda2;
        s.lambda[ui] = lam;
      }
    }
  }
  // The prior enters relative to its mean (added back at the end): the energy does not change,
  // but ‖b‖, and with it what the relative CG tolerance means, no longer depends on how far the
  // surface is from the camera.
  double prior_shift = 0.0;
  {
    double sum = 0.0;
    double count = 0.0;
    for (std::size_t i = 0; i < un; ++i) {
      if (s.lambda[i] > 0.0) {
        sum += prior[i];
        count += 1.0;
      }
    }
    if (count > 0.0) prior_shift = sum / count;
    for (std::size_t i = 0; i < un; ++i) {
      if (s.lambda[i] > 0.0) prior[i] -= prior_shift;
    }
  }
  // Components without any prior weight get the mean-zero gauge at the end.
  std::vector<std::uint8_t> anchored(static_cast<std::size_t>(components), 0);
  for (Index i = 0; i < n; ++i) {
    if (s.lambda[static_cast<std::size_t>(i)] > 0.0) {
      anchored[static_cast<std::size_t>(g.component[static_cast<std::size_t>(i)])] = 1;
    }
  }

  // ---- Weights, system, energy.
  std::vector<double> wu_w(un + 1, 0.5), wv_w(un + 1, 0.5);  // + 1: as sq
  s.wr = bini_detail::PaddedFloat(n);
  s.gr = bini_detail::Padded(n);
  s.wd = bini_detail::PaddedFloat(n);
  s.wu.assign(un, 0.0f);
  s.gd = bini_detail::Padded(n);
  s.diag.assign(un, 0.0);
  s.inv_diag = bini_detail::PaddedFloat(n);
  s.lambda_f.resize(un);
  for (std::size_t i = 0; i < un; ++i) s.lambda_f[i] = static_cast<float>(s.lambda[i]);
  std::vector<double> b(un, 0.0);

  // The unknown, padded (z[−1] and z[n] are 0) for the stencils and the energy's neighbours.
  bini_detail::Padded z_storage(n);
  double* z = z_storage.data();
  if (has_prior) {
    for (Index i = 0; i < n; ++i) {
      if (s.lambda[static_cast<std::size_t>(i)] > 0.0) z[i] = prior[static_cast<std::size_t>(i)];
    }
  }

  const PixelArrays pa{z,           sz.data(),  sq.data(),    hu.data(),       hv.data(),
                       thu.data(),  thv.data(), prior.data(), s.lambda.data(), wu_w.data(),
                       wv_w.data(), b.data(),   options.k};
  // The system for the current weights: the right and down edges, then (they need the left and
  // up neighbours' edges) each pixel's diagonal and right-hand side. By fixed blocks.
  const auto build = [&] {
    const Index blocks = (n + bini_detail::kBlock - 1) / bini_detail::kBlock;
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index k = 0; k < blocks; ++k) {
      build_edges(g, pa, s, k * bini_detail::kBlock, std::min(n, (k + 1) * bini_detail::kBlock));
    }
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
    for (Index k = 0; k < blocks; ++k) {
      build_rows(g, pa, s, k * bini_detail::kBlock, std::min(n, (k + 1) * bini_detail::kBlock));
    }
  };

  // E(z) with the current weights; with `reweigh`, first sets pixel i's weights from z (they
  // are read at pixel i only, so the update and the energy share one pass).
  const auto energy = [&](bool reweigh) {
    return bini_detail::block_sums_ranged<1>(
        n, nt, [&](Index begin, Index end, double* term, std::array<double, 1>& acc) {
          acc[0] = energy_span(g, pa, reweigh, begin, end, term);
        })[0];
  };

  BiniResult result;
  result.unknowns = static_cast<int>(n);
  double e_prev = energy(false);
  result.energy.push_back(e_prev);
  double last_change = std::numeric_limits<double>::infinity();
  std::unique_ptr<IcSolver> ic;
  std::unique_ptr<MgSolver> mg;
  if (options.preconditioner == BiniPreconditioner::kIncompleteCholesky) {
    ic = std::make_unique<IcSolver>(g);
  } else if (options.preconditioner == BiniPreconditioner::kMultigrid) {
    mg = std::make_unique<MgSolver>(g, nt);
  }
  // z at the start of the outer iteration: the prediction's last step and the backtracking's
  // anchor.
  std::vector<double> z_prev;
  std::unique_ptr<bini_detail::Padded> step;
  std::vector<double> az, ad;  // A z for the predicted z; A d
  if (options.predict_start) {
    step = std::make_unique<bini_detail::Padded>(n);
    az.resize(un);
    ad.resize(un);
  }
  for (int it = 1; it <= options.max_outer_iterations; ++it) {
    build();
    const bool predicted = options.predict_start && !z_prev.empty();
    if (predicted) {
      predict_start(g, s, b, z, z_prev, *step, az, ad, nt);
    } else {
      z_prev.assign(z, z + n);
    }
    int cg = 0;
    if (ic) {
      cg = ic->solve(s, b, z, options.cg_tolerance, options.max_cg_iterations);
    } else if (mg) {
      cg = solve_cg_mg(g, s, *mg, b, z, options.cg_tolerance, options.max_cg_iterations, nt,
                       predicted ? az.data() : nullptr);
    } else {
      cg = solve_cg(g, s, b, z, options.cg_tolerance, options.max_cg_iterations, nt);
    }
    result.cg_iterations += cg;
    double e = energy(true);
    // Backtracking (from the second iteration, whose E_{t−1} has weights from its z): an outer
    // step that raises E is halved toward z_prev up to kMaxHalvings times; if none lowers E the
    // loop stays at z_prev, E does not change, and the test below stops it. The reweighting is
    // not a descent method by itself: where it has begun to oscillate it would circle.
    for (int h = 0; it > 1 && std::isfinite(e) && e > e_prev && h <= kMaxHalvings; ++h) {
      const double t = h < kMaxHalvings ? 0.5 : 0.0;  // the last one: back to z_prev
#pragma omp parallel for schedule(static) if (n >= kParallelMin) num_threads(nt)
      for (Index i = 0; i < n; ++i) {
        const auto ui = static_cast<std::size_t>(i);
        z[i] = z_prev[ui] + t * (z[i] - z_prev[ui]);
      }
      e = energy(true);
      ++result.halvings;
    }
    if (!std::isfinite(e)) {
      throw SolverError("integrate_bini: the energy became non-finite at outer iteration " +
                        std::to_string(it));
    }
    result.energy.push_back(e);
    result.outer_iterations = it;
    if (options.progress) options.progress(it, e, cg);
    const double change = std::abs(e - e_prev);
    last_change = e_prev > 0.0 ? change / e_prev : (change > 0.0 ? 1.0 : 0.0);
    e_prev = e;
    if (last_change < options.outer_tolerance) {
      result.converged = true;
      break;
    }
  }
  if (!result.converged && options.throw_on_max_iterations) {
    throw SolverError(
        "integrate_bini: no convergence after " + std::to_string(result.outer_iterations) +
        " outer iterations (" + std::to_string(result.cg_iterations) +
        " CG iterations); last relative energy change " + std::to_string(last_change) +
        " > tolerance " + std::to_string(options.outer_tolerance));
  }

  // ---- Gauge: mean zero on components without a prior.
  {
    std::vector<double> sum(static_cast<std::size_t>(components), 0.0);
    std::vector<double> count(static_cast<std::size_t>(components), 0.0);
    for (std::size_t i = 0; i < un; ++i) {
      const auto c = static_cast<std::size_t>(g.component[i]);
      sum[c] += z[static_cast<Index>(i)];
      count[c] += 1.0;
    }
    for (std::size_t i = 0; i < un; ++i) {
      const auto c = static_cast<std::size_t>(g.component[i]);
      const auto zi = static_cast<Index>(i);
      z[zi] = anchored[c] ? z[zi] + prior_shift : z[zi] - sum[c] / count[c];
    }
  }

  // ---- Output: the one place where pixel units go back to world units.
  result.depth = Image(height, width, 1, std::numeric_limits<float>::infinity());
  result.w_u = Image(height, width, 1, 0.5f);
  result.w_v = Image(height, width, 1, 0.5f);
  for (std::size_t i = 0; i < un; ++i) {
    const auto p = static_cast<std::size_t>(g.pixel[i]);
    result.depth.data()[p] = static_cast<float>(z[static_cast<Index>(i)] * options.pixel_size);
    result.w_u.data()[p] = static_cast<float>(wu_w[i]);
    result.w_v.data()[p] = static_cast<float>(wv_w[i]);
  }
  return result;
}

}  // namespace e3d
