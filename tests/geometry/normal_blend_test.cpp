#include "geometry/normal_blend.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "core/camera.hpp"
#include "core/error.hpp"
#include "core/primitives.hpp"
#include "render/gbuffer.hpp"

namespace e3d {
namespace {

const NormalBlendMethod kMethods[] = {NormalBlendMethod::kUdn, NormalBlendMethod::kWhiteout,
                                      NormalBlendMethod::kRnm};

Eigen::Vector3d blend(NormalBlendMethod m, const Eigen::Vector3d& b, const Eigen::Vector3d& d) {
  switch (m) {
    case NormalBlendMethod::kUdn:
      return blend_udn(b, d);
    case NormalBlendMethod::kWhiteout:
      return blend_whiteout(b, d);
    case NormalBlendMethod::kRnm:
      return blend_rnm(b, d);
  }
  return {};
}

// Random unit normals facing the camera, tilted up to `max_tilt` radians.
std::vector<Eigen::Vector3d> random_normals(int n, double max_tilt, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> az(0.0, 2.0 * M_PI);
  std::uniform_real_distribution<double> tilt(0.0, max_tilt);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < n; ++i) {
    const double a = az(rng);
    const double t = tilt(rng);
    out.emplace_back(std::sin(t) * std::cos(a), std::sin(t) * std::sin(a), std::cos(t));
  }
  return out;
}

TEST(NormalBlend, FlatDetailReturnsBase) {
  const Eigen::Vector3d flat(0, 0, 1);
  for (const NormalBlendMethod m : kMethods) {
    for (const Eigen::Vector3d& b : random_normals(200, 1.4, 1)) {
      EXPECT_LT((blend(m, b, flat) - b).norm(), 1e-12) << static_cast<int>(m);
    }
  }
}

TEST(NormalBlend, FlatBaseReturnsDetailForWhiteoutAndRnm) {
  const Eigen::Vector3d flat(0, 0, 1);
  for (const Eigen::Vector3d& d : random_normals(200, 1.4, 2)) {
    EXPECT_LT((blend_whiteout(flat, d) - d).norm(), 1e-12);
    EXPECT_LT((blend_rnm(flat, d) - d).norm(), 1e-12);
    // UDN: same azimuth, the slope d.xy is applied as if d.z were 1: normalize(d.x, d.y, 1).
    const Eigen::Vector3d r = blend_udn(flat, d);
    const Eigen::Vector3d expected = Eigen::Vector3d(d.x(), d.y(), 1.0).normalized();
    EXPECT_LT((r - expected).norm(), 1e-12);
    if (d.z() < 0.999) {
      EXPECT_GT(r.z(), d.z());  // flatter than d: UDN does not return the detail exactly
      EXPECT_NEAR(std::atan2(r.y(), r.x()), std::atan2(d.y(), d.x()), 1e-9);
    }
  }
}

// One tilted pair worked by hand from the formulas of normal_blend.hpp: b = (0.6, 0, 0.8) (tilted
// right), d = (0, 0.6, 0.8) (tilted up). Unlike the flat cases above, this pins every term.
//   UDN       normalize(0.6, 0.6, 0.8)  = (0.6, 0.6, 0.8) / √1.36
//   whiteout  normalize(0.6, 0.6, 0.64) = (0.6, 0.6, 0.64) / √1.1296
//   RNM       t = (0.6, 0, 1.8), u = (0, −0.6, 0.8), t·u / t.z = 1.44 / 1.8 = 0.8:
//             0.8 t − u = (0.48, 0.6, 0.64), already unit. The same as rotating d by the rotation
//             about y that takes (0, 0, 1) to b (sin 0.6, cos 0.8): (0.8·0 + 0.6·0.8, 0.6,
//             −0.6·0 + 0.8·0.8).
TEST(NormalBlend, HandComputedBlendsOfOneTiltedPair) {
  const Eigen::Vector3d b(0.6, 0.0, 0.8);
  const Eigen::Vector3d d(0.0, 0.6, 0.8);
  EXPECT_LT((blend_udn(b, d) - Eigen::Vector3d(0.6, 0.6, 0.8) / std::sqrt(1.36)).norm(), 1e-12);
  EXPECT_LT((blend_whiteout(b, d) - Eigen::Vector3d(0.6, 0.6, 0.64) / std::sqrt(1.1296)).norm(),
            1e-12);
  EXPECT_LT((blend_rnm(b, d) - Eigen::Vector3d(0.48, 0.6, 0.64)).norm(), 1e-12);
}

TEST(NormalBlend, RnmRotatesDetailByBaseRotation) {
  // RNM = the rotation taking (0,0,1) to b applied to d (Barré-Brisebois and Hill 2012). Computed a
  // second way with Eigen's shortest-arc quaternion from (0,0,1) to b: the same vector, and so the
  // angle between b and the result equals the angle between (0,0,1) and d.
  const auto bases = random_normals(100, 1.2, 3);
  const auto details = random_normals(100, 1.2, 4);
  for (std::size_t i = 0; i < bases.size(); ++i) {
    const Eigen::Vector3d r = blend_rnm(bases[i], details[i]);
    const Eigen::Vector3d rotated =
        Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), bases[i]) * details[i];
    EXPECT_LT((r - rotated).norm(), 1e-9) << i;
    EXPECT_NEAR(r.dot(bases[i]), details[i].z(), 1e-9);
  }
}

TEST(NormalBlend, ImageOutputsUnitFacingCamera) {
  // A sphere's rendered normals (tilted up to the silhouette) blended with a rough detail map that
  // includes normals facing away, zero vectors and grazing ones.
  Camera cam;
  cam.width = 64;
  cam.height = 64;
  const GBuffer g = render_gbuffer(make_icosphere(3, 0.5f), cam);
  Image detail(64, 64, 3);
  const auto rnd = random_normals(64 * 64, 1.5, 5);
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      Eigen::Vector3d d = rnd[static_cast<std::size_t>(y * 64 + x)];
      if ((x + y) % 7 == 0) d.z() = -d.z();  // facing away
      if ((x * y) % 11 == 3) d.setZero();    // no information
      for (int c = 0; c < 3; ++c) detail.at(y, x, c) = static_cast<float>(d[c]);
    }
  }
  Image base = g.normal;
  base.at(32, 0, 0) = 0.0f;  // a base normal facing away somewhere on the foreground
  for (const NormalBlendMethod m : kMethods) {
    NormalBlendOptions o;
    o.method = m;
    const Image out = blend_normals(base, detail, &g.foreground, o);
    int blended = 0;
    for (int y = 0; y < 64; ++y) {
      for (int x = 0; x < 64; ++x) {
        const Eigen::Vector3d r(out.at(y, x, 0), out.at(y, x, 1), out.at(y, x, 2));
        if (g.foreground.at(y, x) < 0.5f) {
          EXPECT_EQ(r.norm(), 0.0);
          continue;
        }
        ++blended;
        EXPECT_NEAR(r.norm(), 1.0, 1e-6);
        EXPECT_GE(r.z(), o.min_z - 1e-6);
      }
    }
    EXPECT_GT(blended, 1000);
  }
}

// blend_normals on a map, checked against hand-worked values at chosen pixels: the tilted pair of
// HandComputedBlendsOfOneTiltedPair (also given unnormalized), a base facing away with a flat
// detail (clamped to its azimuth at n_z = min_z: (0.6, −0.8)·√(1 − 0.01²), 0.01), a zero and a
// straight-away detail (both read as flat: the base comes back), and the background (zeros).
TEST(NormalBlend, ImageBlendsEachPixelByTheFormula) {
  Image base(4, 4, 3, 0.0f);
  Image detail(4, 4, 3, 0.0f);
  Image fg(4, 4, 1, 1.0f);
  const auto set = [](Image& im, int y, int x, const Eigen::Vector3d& v) {
    for (int c = 0; c < 3; ++c) im.at(y, x, c) = static_cast<float>(v[c]);
  };
  for (int y = 0; y < 4; ++y) {
    for (int x = 0; x < 4; ++x) {
      set(base, y, x, {0.0, 0.0, 1.0});
      set(detail, y, x, {0.0, 0.0, 1.0});
    }
  }
  set(base, 0, 0, {0.6, 0.0, 0.8});  // the tilted pair
  set(detail, 0, 0, {0.0, 0.6, 0.8});
  set(base, 0, 1, {1.2, 0.0, 1.6});  // the same, unnormalized
  set(detail, 0, 1, {0.0, 1.8, 2.4});
  set(base, 1, 0, {0.6, -0.8, -0.5});  // base facing away, flat detail
  set(base, 1, 1, {0.0, 0.6, 0.8});    // zero detail
  set(detail, 1, 1, {0.0, 0.0, 0.0});
  set(base, 2, 0, {0.0, 0.6, 0.8});  // detail pointing straight away
  set(detail, 2, 0, {0.0, 0.0, -1.0});
  fg.at(3, 3) = 0.0f;  // background
  set(base, 3, 3, {0.3, 0.3, 0.3});
  const double k = std::sqrt(1.0 - 0.01 * 0.01);
  const Eigen::Vector3d pair[3] = {Eigen::Vector3d(0.6, 0.6, 0.8) / std::sqrt(1.36),
                                   Eigen::Vector3d(0.6, 0.6, 0.64) / std::sqrt(1.1296),
                                   Eigen::Vector3d(0.48, 0.6, 0.64)};
  for (int mi = 0; mi < 3; ++mi) {
    NormalBlendOptions o;
    o.method = kMethods[mi];
    const Image out = blend_normals(base, detail, &fg, o);
    const auto at = [&](int y, int x) {
      return Eigen::Vector3d(out.at(y, x, 0), out.at(y, x, 1), out.at(y, x, 2));
    };
    EXPECT_LT((at(0, 0) - pair[mi]).norm(), 1e-6) << mi;
    EXPECT_LT((at(0, 1) - pair[mi]).norm(), 1e-6) << mi;
    EXPECT_LT((at(1, 0) - Eigen::Vector3d(0.6 * k, -0.8 * k, 0.01)).norm(), 1e-6) << mi;
    EXPECT_LT((at(1, 1) - Eigen::Vector3d(0.0, 0.6, 0.8)).norm(), 1e-6) << mi;
    EXPECT_LT((at(2, 0) - Eigen::Vector3d(0.0, 0.6, 0.8)).norm(), 1e-6) << mi;
    EXPECT_EQ(at(3, 3), Eigen::Vector3d::Zero()) << mi;
    EXPECT_LT((at(2, 2) - Eigen::Vector3d(0.0, 0.0, 1.0)).norm(), 1e-6) << mi;  // flat + flat
  }
}

TEST(NormalBlend, ClampTowardView) {
  const double min_z = 0.01;
  // Facing away: same azimuth, n_z = min_z.
  const Eigen::Vector3d n = clamp_toward_view({0.6, -0.8, -0.5}, min_z);
  EXPECT_NEAR(n.norm(), 1.0, 1e-12);
  EXPECT_NEAR(n.z(), min_z, 1e-12);
  EXPECT_NEAR(std::atan2(n.y(), n.x()), std::atan2(-0.8, 0.6), 1e-12);
  // Straight away or zero: the view axis.
  EXPECT_EQ(clamp_toward_view({0, 0, -1}, min_z), Eigen::Vector3d(0, 0, 1));
  EXPECT_EQ(clamp_toward_view({0, 0, 0}, min_z), Eigen::Vector3d(0, 0, 1));
  // Already facing the camera: only normalized.
  EXPECT_LT((clamp_toward_view({0, 0.6, 0.8}, min_z) - Eigen::Vector3d(0, 0.6, 0.8)).norm(), 1e-12);
  // All pixels facing away: well-defined output.
  const Image away(3, 3, 3, -0.5f);
  const Image out = blend_normals(away, away);
  for (int y = 0; y < 3; ++y) {
    for (int x = 0; x < 3; ++x) EXPECT_GT(out.at(y, x, 2), 0.0f);
  }
}

TEST(NormalBlend, BadInput) {
  const Image a(4, 4, 3, 0.0f);
  EXPECT_THROW((void)blend_normals(a, Image(4, 5, 3)), InputError);
  EXPECT_THROW((void)blend_normals(a, Image(4, 4, 1)), InputError);
  const Image mask(4, 3, 1, 1.0f);
  EXPECT_THROW((void)blend_normals(a, a, &mask), InputError);
  Image nan = a;
  nan.at(1, 1, 0) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW((void)blend_normals(a, nan), InputError);
  NormalBlendOptions o;
  o.min_z = 0.0;
  EXPECT_THROW((void)blend_normals(a, a, nullptr, o), InputError);
}

}  // namespace
}  // namespace e3d
