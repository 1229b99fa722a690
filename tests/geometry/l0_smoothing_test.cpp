#include "geometry/l0_smoothing.hpp"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include "core/camera.hpp"
#include "core/error.hpp"
#include "core/primitives.hpp"
#include "render/gbuffer.hpp"

namespace e3d {
namespace {

// Two rectangles of different colour on a third colour: piecewise constant, 3 channels.
Image blocks(int n) {
  Image img(n, n, 3);
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      float v[3] = {0.2f, 0.3f, 0.4f};
      if (x >= 10 && x < 40 && y >= 12 && y < 44) {
        v[0] = 0.8f;
        v[1] = 0.6f;
        v[2] = 0.3f;
      } else if (x >= 44 && y >= 30 && y < 60) {
        v[0] = 0.5f;
        v[1] = 0.9f;
        v[2] = 0.7f;
      }
      for (int c = 0; c < 3; ++c) img.at(y, x, c) = v[c];
    }
  }
  return img;
}

Image add_noise(const Image& img, double sigma, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, static_cast<float>(sigma));
  Image out = img;
  for (float& v : out.data()) v += noise(rng);
  return out;
}

double rmse(const Image& a, const Image& b) {
  double s = 0.0;
  for (std::size_t i = 0; i < a.data().size(); ++i) {
    const double d = static_cast<double>(a.data()[i]) - b.data()[i];
    s += d * d;
  }
  return std::sqrt(s / static_cast<double>(a.data().size()));
}

// Σ over pixels of Σ_c |∂x| + |∂y| (non-periodic), and the number of pixels where it exceeds tol,
// restricted to pixels whose right and lower neighbours are inside `mask` (all when null).
struct Variation {
  double total = 0.0;
  int nonzero = 0;
};
Variation variation(const Image& img, const Image* mask, double tol = 1e-3) {
  Variation v;
  for (int y = 0; y + 1 < img.height(); ++y) {
    for (int x = 0; x + 1 < img.width(); ++x) {
      if (mask &&
          (mask->at(y, x) < 0.5f || mask->at(y, x + 1) < 0.5f || mask->at(y + 1, x) < 0.5f)) {
        continue;
      }
      double g = 0.0;
      for (int c = 0; c < img.channels(); ++c) {
        g += std::abs(img.at(y, x + 1, c) - img.at(y, x, c)) +
             std::abs(img.at(y + 1, x, c) - img.at(y, x, c));
      }
      v.total += g;
      if (g > tol) ++v.nonzero;
    }
  }
  return v;
}

// λ for the block tests: Xu et al. use 2e−3 … 1e−1 on [0, 1] images; with three noisy channels
// summed in the count, 0.04 removes σ = 0.05 noise and keeps the 0.3–0.6 steps.
constexpr double kBlockLambda = 0.04;

TEST(L0Smoothing, RecoversNoisyPiecewiseConstantImage) {
  const Image clean = blocks(64);
  const Image noisy = add_noise(clean, 0.05, 7);
  L0Options options;
  options.lambda = kBlockLambda;
  const Image out = l0_smooth(noisy, options);
  const double err_noisy = rmse(noisy, clean);
  const double err_out = rmse(out, clean);
  EXPECT_NEAR(err_noisy, 0.05, 0.003);
  EXPECT_LT(err_out, 0.008) << "noisy " << err_noisy;
  // Edges stay sharp: one pixel either side of the left edge of the first block (x = 9 | 10) the
  // value is the region's own, not a blend.
  double edge_err = 0.0;
  double edge_max = 0.0;
  for (int y = 16; y < 40; ++y) {
    const double e = std::abs(out.at(y, 9, 0) - 0.2) + std::abs(out.at(y, 10, 0) - 0.8);
    edge_err += e / 24.0;
    edge_max = std::max(edge_max, e);
  }
  EXPECT_LT(edge_err, 0.015);
  EXPECT_LT(edge_max, 0.06);
  // Noise is gone: few gradient pixels (Σ|∇| > 0.01, far below the noise's ~0.3) besides the
  // block outlines.
  const Variation vc = variation(clean, nullptr, 0.01);
  const Variation vo = variation(out, nullptr, 0.01);
  const Variation vn = variation(noisy, nullptr, 0.01);
  EXPECT_GT(vn.nonzero, 3900);
  EXPECT_LT(vo.nonzero, 3 * vc.nonzero) << "clean " << vc.nonzero;
  EXPECT_NEAR(vo.total, vc.total, 0.2 * vc.total);
  std::printf(
      "blocks: rmse noisy %.4f -> %.4f, edge error mean %.4f max %.4f, gradient pixels "
      "clean %d noisy %d out %d\n",
      err_noisy, err_out, edge_err, edge_max, vc.nonzero, vn.nonzero, vo.nonzero);
}

TEST(L0Smoothing, EnergyBelowInputAndNearCleanImage) {
  const Image clean = blocks(64);
  const Image noisy = add_noise(clean, 0.05, 11);
  const double lambda = kBlockLambda;
  L0Options options;
  options.lambda = lambda;
  const double e_input = l0_energy(noisy, noisy, lambda);  // λ · (almost every pixel)
  const double e_clean = l0_energy(clean, noisy, lambda);
  const Image out = l0_smooth(noisy, options);
  const double e_out = l0_energy(out, noisy, lambda);
  EXPECT_LT(e_out, 0.5 * e_input);
  // The algorithm is a heuristic for an NP-hard problem (it keeps a few small noise islands); it
  // lands within tens of % of the ground truth's energy.
  EXPECT_LT(e_out, 1.6 * e_clean) << "out " << e_out << " clean " << e_clean;

  // Running the continuation further (larger final β) lowers the energy: the early rounds are
  // still close to a quadratic (blurring) smoother.
  L0Options shorter = options;
  shorter.beta_max = 4.0;
  const double e_short = l0_energy(l0_smooth(noisy, shorter), noisy, lambda);
  EXPECT_LT(e_out, 0.8 * e_short);
  std::printf("energy: input %.1f, clean %.1f, beta_max 4 %.1f, beta_max 1e5 %.1f\n", e_input,
              e_clean, e_short, e_out);
}

// The documented λ scale: with λ = 0.25 on [0, 1] data, Xu et al.'s continuation (first round at
// β = 2λ, threshold λ/β = 1/2 whatever λ) already blurs a 0.6 step around a 30×32 block: the
// normal-map default is a strong smoother, not an edge-keeping denoiser.
TEST(L0Smoothing, LargeLambdaBlursBlocks) {
  const Image clean = blocks(64);
  const Image noisy = add_noise(clean, 0.05, 7);
  L0Options small;
  small.lambda = kBlockLambda;
  const Image out = l0_smooth(noisy, {});
  const double contrast_in = clean.at(20, 20, 0) - clean.at(5, 5, 0);
  const double contrast_out = out.at(20, 20, 0) - out.at(5, 5, 0);
  EXPECT_NEAR(contrast_in, 0.6, 1e-6);
  EXPECT_LT(contrast_out, 0.9 * contrast_in);
  EXPECT_GT(rmse(out, clean), 5.0 * rmse(l0_smooth(noisy, small), clean));
  std::printf("lambda 0.25: block contrast %.3f -> %.3f, rmse %.4f\n", contrast_in, contrast_out,
              rmse(out, clean));
}

TEST(L0Smoothing, SolveImageIsExactMinimizer) {
  // With h = v = 0 the eq. 8 solve is the screened Poisson smoother; check its normal equations
  // S + β ∂ᵀ∂ S = I at every pixel (periodic Laplacian).
  Image input(16, 20, 1);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (float& v : input.data()) v = u(rng);
  const Image zero(16, 20, 1, 0.0f);
  const double beta = 3.0;
  const Image s = l0_solve_image(input, zero, zero, beta);
  const int H = 16;
  const int W = 20;
  double max_res = 0.0;
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const double lap = 4.0 * s.at(y, x) - s.at(y, (x + 1) % W) - s.at(y, (x + W - 1) % W) -
                         s.at((y + 1) % H, x) - s.at((y + H - 1) % H, x);
      max_res = std::max(max_res, std::abs(s.at(y, x) + beta * lap - input.at(y, x)));
    }
  }
  EXPECT_LT(max_res, 1e-5);
}

TEST(L0Smoothing, ThresholdKeepsOnlyStrongGradients) {
  Image gx(1, 2, 3, 0.0f);
  Image gy(1, 2, 3, 0.0f);
  gx.at(0, 0, 0) = 0.1f;  // Σ g² = 0.01 + 0.01 = 0.02
  gy.at(0, 0, 2) = 0.1f;
  gx.at(0, 1, 1) = 0.2f;                       // 0.04
  l0_threshold_gradients(gx, gy, 0.25, 10.0);  // threshold λ/β = 0.025
  EXPECT_EQ(gx.at(0, 0, 0), 0.0f);
  EXPECT_EQ(gy.at(0, 0, 2), 0.0f);
  EXPECT_EQ(gx.at(0, 1, 1), 0.2f);
}

TEST(L0Smoothing, ConstantImageUnchanged) {
  const Image img(32, 24, 3, 0.37f);
  const Image out = l0_smooth(img, {});
  for (std::size_t i = 0; i < img.data().size(); ++i) {
    EXPECT_NEAR(out.data()[i], 0.37f, 1e-6f);
  }
  const Image one(1, 1, 1, 0.5f);
  EXPECT_NEAR(l0_smooth(one, {}).at(0, 0), 0.5f, 1e-6f);
}

// Faceted normals of a low-poly sphere: flat per face, as a decimated mesh shows them.
TEST(L0Smoothing, FacetedSphereNormalsBecomeSmoother) {
  const Mesh sphere = make_icosphere(1, 0.5f);
  Camera cam;
  cam.width = 96;
  cam.height = 96;
  cam.half_extent = 0.6;
  const GBuffer g = render_gbuffer(sphere, cam);
  const Eigen::Matrix3d R = view_rotation(cam);
  Image faceted(96, 96, 3, 0.0f);
  for (int y = 0; y < 96; ++y) {
    for (int x = 0; x < 96; ++x) {
      const int f = g.face_at(y, x);
      if (f < 0) continue;
      Eigen::Vector3d n = R * face_normal(sphere, static_cast<std::size_t>(f)).cast<double>();
      if (n.z() < 0.0) n = -n;
      for (int c = 0; c < 3; ++c) faceted.at(y, x, c) = static_cast<float>(n[c]);
    }
  }
  const Image out = l0_smooth_normals(faceted, g.foreground, {});
  const Variation before = variation(faceted, &g.foreground);
  const Variation after = variation(out, &g.foreground);
  // The facet edges carry all the variation of the faceted map; smoothing spreads a smaller
  // total over smooth ramps (more, but much weaker, non-zero gradients).
  EXPECT_GT(before.nonzero, 100);
  EXPECT_LT(after.total, 0.8 * before.total);
  double max_len_err = 0.0;
  double err_before = 0.0;
  double err_after = 0.0;
  int count = 0;
  for (int y = 0; y < 96; ++y) {
    for (int x = 0; x < 96; ++x) {
      if (g.foreground.at(y, x) < 0.5f) {
        // Background restored exactly.
        for (int c = 0; c < 3; ++c) EXPECT_EQ(out.at(y, x, c), faceted.at(y, x, c));
        continue;
      }
      const Eigen::Vector3d n(out.at(y, x, 0), out.at(y, x, 1), out.at(y, x, 2));
      const Eigen::Vector3d f(faceted.at(y, x, 0), faceted.at(y, x, 1), faceted.at(y, x, 2));
      const Eigen::Vector3d p(g.position.at(y, x, 0), g.position.at(y, x, 1),
                              g.position.at(y, x, 2));
      const Eigen::Vector3d truth = R * p.normalized();  // the sphere the facets approximate
      max_len_err = std::max(max_len_err, std::abs(n.norm() - 1.0));
      err_before += std::acos(std::clamp(f.dot(truth), -1.0, 1.0));
      err_after += std::acos(std::clamp(n.normalized().dot(truth), -1.0, 1.0));
      ++count;
    }
  }
  err_before /= count;
  err_after /= count;
  EXPECT_LT(max_len_err, 1e-5);
  // Facets no longer print through: closer to the smooth sphere on average.
  EXPECT_LT(err_after, 0.8 * err_before);
  std::printf(
      "faceted sphere: gradient pixels %d -> %d, total variation %.2f -> %.2f, mean angle to "
      "sphere %.2f -> %.2f deg\n",
      before.nonzero, after.nonzero, before.total, after.total, err_before * 180 / M_PI,
      err_after * 180 / M_PI);
}

TEST(L0Smoothing, NormalsConstantAndEmptyMask) {
  Image n(20, 20, 3, 0.0f);
  Image mask(20, 20, 1, 0.0f);
  const Eigen::Vector3f v = Eigen::Vector3f(0.3f, -0.2f, 0.9f).normalized();
  for (int y = 5; y < 15; ++y) {
    for (int x = 3; x < 17; ++x) {
      mask.at(y, x) = 1.0f;
      for (int c = 0; c < 3; ++c) n.at(y, x, c) = v[c];
    }
  }
  const Image out = l0_smooth_normals(n, mask, {});
  for (int y = 5; y < 15; ++y) {
    for (int x = 3; x < 17; ++x) {
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(out.at(y, x, c), v[c], 1e-5f);
    }
  }
  const Image none(20, 20, 1, 0.0f);
  EXPECT_EQ(l0_smooth_normals(n, none, {}), n);
}

TEST(L0Smoothing, BadInput) {
  Image n(8, 8, 3, 0.0f);
  const Image mask(8, 8, 1, 1.0f);
  EXPECT_THROW((void)l0_smooth_normals(n, Image(4, 8, 1, 1.0f), {}), InputError);
  EXPECT_THROW((void)l0_smooth_normals(Image(8, 8, 1), mask, {}), InputError);
  n.at(2, 2, 1) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW((void)l0_smooth_normals(n, mask, {}), InputError);
  L0Options bad;
  bad.kappa = 1.0;
  EXPECT_THROW((void)l0_smooth(Image(4, 4, 1), bad), InputError);
  EXPECT_THROW((void)l0_smooth(Image(), {}), InputError);
}

}  // namespace
}  // namespace e3d
