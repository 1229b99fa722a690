#include "texture/bake.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <memory>
#include <span>
#include <vector>

#include "core/camera.hpp"
#include "core/error.hpp"
#include "core/primitives.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"

#include "affine_source.hpp"

namespace e3d {
namespace {

using testing_fixture::affine_color;
using testing_fixture::PositionColor;

// The quad of make_quad mapped into UV [lo, hi]², so that its chart leaves an empty border.
Mesh quad_in(float lo, float hi, int n = 1) {
  Mesh m = make_quad(0.5f, n);
  for (auto& uv : m.uvs) uv = Eigen::Vector2f::Constant(lo) + (hi - lo) * uv;
  return m;
}

// Where make_quad's surface is at UV (u, v) when mapped into [lo, hi]² (clamped to the quad).
Eigen::Vector3f quad_point(double u, double v, double lo, double hi) {
  const double s = std::clamp((u - lo) / (hi - lo), 0.0, 1.0);
  const double t = std::clamp((v - lo) / (hi - lo), 0.0, 1.0);
  return {static_cast<float>(s - 0.5), static_cast<float>(0.5 - t), 0.0f};
}

double max_rgb_error(const float* a, const Eigen::Vector3f& b) {
  return std::max({std::abs(a[0] - b.x()), std::abs(a[1] - b.y()), std::abs(a[2] - b.z())});
}

TEST(BakeTexture, FullQuadReproducesAnAffineSourceAtEveryTexel) {
  const Mesh quad = make_quad(0.5f, 3);
  PositionColor source;
  BakeOptions options;
  options.resolution = 64;
  BakeStats stats;
  const Image tex = bake_texture(quad, source, options, &stats);
  ASSERT_EQ(tex.height(), 64);
  ASSERT_EQ(tex.width(), 64);
  ASSERT_EQ(tex.channels(), 4);
  EXPECT_EQ(stats.covered_texels, 64 * 64);
  EXPECT_EQ(stats.unseen_texels, 0);
  double worst = 0.0;
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      const Eigen::Vector3f p = quad_point((x + 0.5) / 64, (y + 0.5) / 64, 0.0, 1.0);
      worst = std::max(worst, max_rgb_error(tex.pixel(y, x), affine_color(p)));
      EXPECT_EQ(tex.at(y, x, 3), 1.0f);
    }
  }
  EXPECT_LT(worst, 1e-5);
}

TEST(BakeTexture, ConservativeCoverageClampsEdgeTexelsAndPadsTheGutter) {
  // The chart spans texels [16, 48]² of 64: centres within half a texel of it are x, y ∈ [15, 48]
  // (34 per side), less the four corner texels whose centres are 0.707 texels from the corner.
  const Mesh quad = quad_in(0.25f, 0.75f, 2);
  PositionColor source;
  BakeOptions options;
  options.resolution = 64;
  options.padding_passes = 3;
  BakeStats stats;
  const Image tex = bake_texture(quad, source, options, &stats);
  EXPECT_EQ(stats.covered_texels, 34 * 34 - 4);
  EXPECT_EQ(stats.unseen_texels, 0);

  double worst_covered = 0.0, worst_pad = 0.0;
  for (int y = 15; y <= 48; ++y) {
    for (int x = 15; x <= 48; ++x) {
      const bool corner = (x == 15 || x == 48) && (y == 15 || y == 48);
      if (corner) continue;
      // Edge texels take the colour of the closest point of the chart (clamped barycentrics).
      const Eigen::Vector3f p = quad_point((x + 0.5) / 64, (y + 0.5) / 64, 0.25, 0.75);
      worst_covered = std::max(worst_covered, max_rgb_error(tex.pixel(y, x), affine_color(p)));
    }
  }
  EXPECT_LT(worst_covered, 1e-5);

  // Along a middle row the padding copies the edge texel's colour (the mean of three
  // neighbours of an affine colour) into exactly `passes` texels on each side, and stops.
  for (int y = 24; y <= 40; ++y) {
    for (int k = 1; k <= 3; ++k) {
      EXPECT_EQ(tex.at(y, 15 - k, 3), 1.0f);
      EXPECT_EQ(tex.at(y, 48 + k, 3), 1.0f);
      worst_pad = std::max(worst_pad,
                           max_rgb_error(tex.pixel(y, 15 - k),
                                         {tex.at(y, 15, 0), tex.at(y, 15, 1), tex.at(y, 15, 2)}));
      worst_pad = std::max(worst_pad,
                           max_rgb_error(tex.pixel(y, 48 + k),
                                         {tex.at(y, 48, 0), tex.at(y, 48, 1), tex.at(y, 48, 2)}));
    }
    EXPECT_EQ(tex.at(y, 11, 3), 0.0f) << y;
    EXPECT_EQ(tex.at(y, 52, 3), 0.0f) << y;
  }
  EXPECT_LT(worst_pad, 1e-5);
  // The image corners are farther than 3 passes from the chart: untouched.
  EXPECT_EQ(tex.at(0, 0, 3), 0.0f);
  EXPECT_EQ(tex.at(63, 63, 3), 0.0f);

  // With no padding nothing outside the covered texels is set.
  options.padding_passes = 0;
  const Image bare = bake_texture(quad, source, options);
  std::int64_t set = 0;
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) set += bare.at(y, x, 3) > 0.0f;
  }
  EXPECT_EQ(set, 34 * 34 - 4);
}

TEST(BakeTexture, UnseenTexelsTakeTheColourOfTheNearestSeenSurface) {
  // The source sees nothing right of x = 0.1: those texels are filled along their row from the
  // last seen texel, never black.
  const Mesh quad = make_quad(0.5f, 4);
  PositionColor source;
  source.unseen = [](const Eigen::Vector3f& p) { return p.x() > 0.1f; };
  BakeOptions options;
  options.resolution = 40;
  BakeStats stats;
  const Image tex = bake_texture(quad, source, options, &stats);
  // Texel x is unseen when its centre (x + 0.5)/40 − 0.5 > 0.1, i.e. x ≥ 24: 16 columns.
  EXPECT_EQ(stats.unseen_texels, 16 * 40);
  // Pass k (column 23 + k) averages three neighbours of an affine colour, which is the middle
  // one's, except within k rows of the image border, where a missing row biases the mean toward
  // the interior: by less than one row's colour step (0.3 / 40) per pass.
  double worst = 0.0, worst_border = 0.0;
  for (int y = 0; y < 40; ++y) {
    const Eigen::Vector3f last_seen(tex.at(y, 23, 0), tex.at(y, 23, 1), tex.at(y, 23, 2));
    for (int x = 24; x < 40; ++x) {
      ASSERT_EQ(tex.at(y, x, 3), 1.0f);
      const double e = max_rgb_error(tex.pixel(y, x), last_seen);
      const int k = x - 23;
      if (y >= k && y <= 39 - k) {
        worst = std::max(worst, e);
      } else {
        worst_border = std::max(worst_border, e / (k * 0.3 / 40));
      }
    }
  }
  EXPECT_LT(worst, 1e-5);
  EXPECT_LT(worst_border, 1.0);  // in units of k row steps
  for (int y = 0; y < 40; ++y) {
    for (int x = 0; x < 40; ++x) {
      EXPECT_GT(tex.at(y, x, 0) + tex.at(y, x, 1) + tex.at(y, x, 2), 0.3f);
    }
  }

  // fill_unseen off: the unseen texels stay transparent.
  options.fill_unseen = false;
  const Image raw = bake_texture(quad, source, options);
  EXPECT_EQ(raw.at(20, 30, 3), 0.0f);
  EXPECT_EQ(raw.at(20, 10, 3), 1.0f);
}

// A cube whose six sides are laid out as separate charts in a 3 × 2 grid, with welded positions
// so that the sides are adjacent in the mesh.
Mesh cube_with_charts() {
  Mesh cube = make_cube(1.0f);
  // make_cube's UVs are 4 per side, in side order: map each into its cell with a margin.
  for (std::size_t i = 0; i < cube.uvs.size(); ++i) {
    const int side = static_cast<int>(i / 4);
    const Eigen::Vector2f origin((side % 3) / 3.0f, (side / 3) / 2.0f);
    const Eigen::Vector2f size(1.0f / 3.0f, 0.5f);
    cube.uvs[i] = origin + 0.1f * size + 0.8f * cube.uvs[i].cwiseProduct(size);
  }
  // Weld the 24 corner positions to 8 vertices.
  std::vector<Eigen::Vector3f> unique;
  std::vector<int> map(cube.positions.size());
  for (std::size_t i = 0; i < cube.positions.size(); ++i) {
    auto it = std::find_if(unique.begin(), unique.end(), [&](const Eigen::Vector3f& q) {
      return (q - cube.positions[i]).norm() < 1e-6f;
    });
    if (it == unique.end()) {
      unique.push_back(cube.positions[i]);
      it = unique.end() - 1;
    }
    map[i] = static_cast<int>(it - unique.begin());
  }
  for (auto& f : cube.faces) f = {map[f[0]], map[f[1]], map[f[2]]};
  cube.positions = unique;
  return cube;
}

TEST(BakeTexture, AChartNoViewSawTakesTheColourOfAnAdjacentSeenFace) {
  const Mesh cube = cube_with_charts();
  PositionColor source;
  // Side 0 is +X (make_cube's order): make it unseen as a whole.
  source.unseen = [](const Eigen::Vector3f& p) { return p.x() > 0.499f; };
  BakeOptions options;
  options.resolution = 60;
  BakeStats stats;
  const Image tex = bake_texture(cube, source, options, &stats);
  EXPECT_GT(stats.unseen_texels, 0);
  // Mean source colour of every face of the adjacent sides (±Y, ±Z).
  std::vector<Eigen::Vector3f> means;
  for (std::size_t f = 2; f < cube.faces.size(); ++f) {
    if (f == 2 || f == 3) continue;  // side 1 is −X, opposite: not adjacent
    Eigen::Vector3f centroid = Eigen::Vector3f::Zero();
    for (int c = 0; c < 3; ++c) centroid += cube.positions[cube.faces[f][c]] / 3.0f;
    means.push_back(affine_color(centroid));
  }
  // Side 0's chart cell is texels x ∈ [0, 20), y ∈ [0, 30); check its interior.
  for (int y = 5; y < 25; ++y) {
    for (int x = 4; x < 16; ++x) {
      ASSERT_EQ(tex.at(y, x, 3), 1.0f);
      double best = 1e9;
      for (const auto& m : means) best = std::min(best, max_rgb_error(tex.pixel(y, x), m));
      // A texel's face mean is over its texels, not the centroid: a few hundredths apart.
      EXPECT_LT(best, 0.05) << x << "," << y;
    }
  }
}

TEST(BakeTexture, OneThreadAndTwoGiveTheSameTexels) {
  const Mesh cube = cube_with_charts();
  PositionColor source;
  source.unseen = [](const Eigen::Vector3f& p) { return p.x() > 0.499f || p.y() > 0.3f; };
  BakeOptions options;
  options.resolution = 96;
  options.threads = 1;
  const Image one = bake_texture(cube, source, options);
  options.threads = 2;
  EXPECT_TRUE(bake_texture(cube, source, options) == one);
}

// A source that fails: its exception reaches the caller from inside the parallel bake.
class FailingSource final : public SurfaceColorSource {
 public:
  void colors(std::span<const Eigen::Vector3f>, std::span<const Eigen::Vector3f>,
              std::span<Eigen::Vector4f>) const override {
    throw InputError("failing source");
  }
};

TEST(BakeTexture, AnExceptionFromTheSourceReachesTheCaller) {
  BakeOptions options;
  options.resolution = 128;
  options.threads = 2;
  EXPECT_THROW((void)bake_texture(make_quad(0.5f, 4), FailingSource{}, options), InputError);
}

TEST(FillAndPad, FillsCoveredHolesAndPadsUpToThePassCount) {
  Image rgba(20, 20, 4, 0.0f);
  Image covered(20, 20, 1, 0.0f);
  for (int y = 5; y < 15; ++y) {
    for (int x = 5; x < 15; ++x) {
      covered.at(y, x) = 1.0f;
      if (x < 8) {
        rgba.at(y, x, 0) = 0.2f, rgba.at(y, x, 1) = 0.6f, rgba.at(y, x, 2) = 0.9f;
        rgba.at(y, x, 3) = 1.0f;
      }
    }
  }
  // A covered region with no seen texel: takes the nearest seen texel anywhere.
  covered.at(10, 18) = 1.0f;
  fill_and_pad(rgba, covered, 2);
  for (int y = 5; y < 15; ++y) {
    for (int x = 5; x < 15; ++x) {
      EXPECT_EQ(rgba.at(y, x, 3), 1.0f);
      EXPECT_NEAR(rgba.at(y, x, 0), 0.2f, 1e-6);
      EXPECT_NEAR(rgba.at(y, x, 2), 0.9f, 1e-6);
    }
  }
  EXPECT_NEAR(rgba.at(10, 18, 1), 0.6f, 1e-6);
  EXPECT_EQ(rgba.at(10, 3, 3), 1.0f);   // two passes left of the region
  EXPECT_EQ(rgba.at(10, 2, 3), 0.0f);   // the third is not reached
  EXPECT_EQ(rgba.at(10, 16, 3), 1.0f);  // between the region and the lone texel
  EXPECT_EQ(rgba.at(0, 0, 3), 0.0f);

  Image wrong(10, 10, 1, 0.0f);
  EXPECT_THROW(fill_and_pad(rgba, wrong, 2), InputError);
  Image rgb(20, 20, 3, 0.0f);
  EXPECT_THROW(fill_and_pad(rgb, covered, 2), InputError);
  EXPECT_THROW(fill_and_pad(rgba, covered, -1), InputError);
}

TEST(BakeTexture, BadInputIsRefusedOrHandled) {
  PositionColor source;
  Mesh sphere = make_icosphere(1);
  EXPECT_THROW((void)bake_texture(sphere, source), InputError);
  EXPECT_THROW((void)bake_into_input_uvs(sphere, source), InputError);

  Mesh quad = make_quad();
  BakeOptions huge;
  huge.resolution = 16385;  // 16385² > Image::kMaxPixels
  EXPECT_THROW((void)bake_texture(quad, source, huge), InputError);
  huge.resolution = 0;
  EXPECT_THROW((void)bake_texture(quad, source, huge), InputError);
  BakeOptions negative;
  negative.padding_passes = -1;
  EXPECT_THROW((void)bake_texture(quad, source, negative), InputError);

  Mesh nan_uv = make_quad();
  nan_uv.uvs[0].x() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW((void)bake_texture(nan_uv, source), InputError);
  Mesh bad_index = make_quad();
  bad_index.uv_faces[0][1] = 99;
  EXPECT_THROW((void)bake_texture(bad_index, source), InputError);

  // A zero-area face (in 3D and in UV) and an isolated vertex change nothing.
  Mesh odd = make_quad(0.5f, 2);
  odd.positions.push_back({5.0f, 5.0f, 5.0f});
  odd.uvs.push_back({15.5f / 32.0f, 15.5f / 32.0f});  // a texel centre
  const int t = static_cast<int>(odd.uvs.size()) - 1;
  odd.faces.push_back({0, 0, 0});
  odd.uv_faces.push_back({t, t, t});
  odd.normal_faces.push_back(odd.normal_faces.back());
  BakeOptions small;
  small.resolution = 32;
  BakeStats stats;
  const Image tex = bake_texture(odd, source, small, &stats);
  EXPECT_EQ(stats.covered_texels, 32 * 32);
  const Image ref = bake_texture(make_quad(0.5f, 2), source, small);
  double worst = 0.0;
  for (std::size_t i = 0; i < tex.data().size(); ++i) {
    worst = std::max(worst, static_cast<double>(std::abs(tex.data()[i] - ref.data()[i])));
  }
  // The degenerate face reaches the texel at its UV point, at distance 0 like the quad's face
  // there, and loses the tie to the lower face index.
  EXPECT_EQ(worst, 0.0);

  // UVs far outside [0, 1] are clipped by bake_texture (nothing covered, no crash) and refused
  // by the keep-UVs bake when they would tile the texture absurdly often.
  Mesh far = make_quad();
  for (auto& uv : far.uvs) uv *= 1e6f;
  BakeOptions tiny;
  tiny.resolution = 8;
  BakeStats far_stats;
  (void)bake_texture(far, source, tiny, &far_stats);
  EXPECT_LE(far_stats.covered_texels, 64);
  far.materials[0].base_color_texture = std::make_shared<Image>(8, 8, 3, 0.5f);
  EXPECT_THROW((void)bake_into_input_uvs(far, source, tiny), InputError);
}

// Keep-input-UVs ------------------------------------------------------------------------------

template <typename T>
bool same_bytes(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

TEST(BakeIntoInputUvs, SpotKeepsItsBuffersAndShowsTheSourceWhenRendered) {
  const Mesh spot = read_mesh(E3D_EXAMPLES_DIR "/spot/spot.obj");
  ASSERT_TRUE(spot.materials[0].base_color_texture);
  const Image& old = *spot.materials[0].base_color_texture;
  PositionColor source;
  BakeOptions options;
  BakeStats stats;
  const Mesh baked = bake_into_input_uvs(spot, source, options, &stats);
  EXPECT_TRUE(same_bytes(baked.positions, spot.positions));
  EXPECT_TRUE(same_bytes(baked.faces, spot.faces));
  EXPECT_TRUE(same_bytes(baked.uvs, spot.uvs));
  EXPECT_TRUE(same_bytes(baked.uv_faces, spot.uv_faces));
  EXPECT_TRUE(same_bytes(baked.normals, spot.normals));
  EXPECT_TRUE(same_bytes(baked.normal_faces, spot.normal_faces));
  EXPECT_EQ(baked.face_materials, spot.face_materials);
  ASSERT_EQ(baked.materials.size(), spot.materials.size());
  const Material& m = baked.materials[0];
  ASSERT_TRUE(m.base_color_texture);
  EXPECT_NE(m.base_color_texture.get(), &old);
  EXPECT_EQ(m.base_color_texture->width(), old.width());
  EXPECT_EQ(m.base_color_texture->height(), old.height());
  EXPECT_EQ(m.name, spot.materials[0].name);
  EXPECT_EQ(m.wrap_u, spot.materials[0].wrap_u);
  EXPECT_TRUE(m.base_color_factor == spot.materials[0].base_color_factor);
  EXPECT_GT(stats.covered_texels, old.width() * old.height() / 4);
  EXPECT_EQ(stats.unseen_texels, 0);

  // Rendered, the baked texture shows the source's colour at each hit point.
  const MeshRenderer renderer(baked);
  for (const double yaw : {30.0, 200.0}) {
    const Camera cam = fit_camera(spot, yaw, 20.0, 256, 256);
    EXPECT_GT(testing_fixture::psnr_against_affine(renderer.render(cam)), 40.0) << "yaw " << yaw;
  }
}

TEST(BakeIntoInputUvs, HonoursWrapModesFactorsAndUntexturedMaterials) {
  PositionColor source;
  BakeOptions options;
  options.padding_passes = 0;
  // Reference: the quad in [0, 1]² into a 32×16 texture.
  Mesh base = make_quad(0.5f, 2);
  base.materials[0].base_color_texture = std::make_shared<Image>(16, 32, 3, 0.0f);
  const Image ref = *bake_into_input_uvs(base, source, options).materials[0].base_color_texture;
  ASSERT_EQ(ref.width(), 32);
  ASSERT_EQ(ref.height(), 16);
  ASSERT_EQ(ref.channels(), 3);

  // Repeat: UVs shifted by one tile in u and two in v give the same texels.
  Mesh shifted = base;
  for (auto& uv : shifted.uvs) uv += Eigen::Vector2f(1.0f, -2.0f);
  const Image rep = *bake_into_input_uvs(shifted, source, options).materials[0].base_color_texture;
  EXPECT_TRUE(rep == ref);

  // Mirror: one tile to the right is the image flipped left to right.
  Mesh mirrored = base;
  for (auto& uv : mirrored.uvs) uv.x() += 1.0f;
  mirrored.materials[0].wrap_u = WrapMode::kMirror;
  const Image mir = *bake_into_input_uvs(mirrored, source, options).materials[0].base_color_texture;
  double worst = 0.0;
  for (int y = 0; y < 16; ++y) {
    for (int x = 0; x < 32; ++x) {
      for (int c = 0; c < 3; ++c) {
        worst =
            std::max(worst, static_cast<double>(std::abs(mir.at(y, x, c) - ref.at(y, 31 - x, c))));
      }
    }
  }
  EXPECT_LT(worst, 1e-6);

  // Clamp: UVs right of the texture all land on its last column.
  Mesh clamped = base;
  for (auto& uv : clamped.uvs) uv.x() = 1.5f + 0.25f * uv.x();
  clamped.materials[0].wrap_u = WrapMode::kClamp;
  BakeStats clamp_stats;
  const Image cl =
      *bake_into_input_uvs(clamped, source, options, &clamp_stats).materials[0].base_color_texture;
  EXPECT_EQ(clamp_stats.covered_texels, 16);

  // The material's factor is divided out: texel × factor is the source colour.
  Mesh tinted = base;
  tinted.materials[0].base_color_factor = {0.5f, 1.0f, 1.0f, 1.0f};
  const Image tin = *bake_into_input_uvs(tinted, source, options).materials[0].base_color_texture;
  EXPECT_NEAR(tin.at(8, 4, 0), std::min(1.0f, 2.0f * ref.at(8, 4, 0)), 1e-6);
  EXPECT_NEAR(tin.at(8, 4, 1), ref.at(8, 4, 1), 1e-6);
  EXPECT_TRUE(bake_into_input_uvs(tinted, source, options).materials[0].base_color_factor ==
              tinted.materials[0].base_color_factor);

  // An RGBA texture keeps its alpha; an untextured material gets a texture of options.resolution.
  Mesh rgba = base;
  auto alpha_tex = std::make_shared<Image>(16, 32, 4, 0.0f);
  for (int y = 0; y < 16; ++y) {
    for (int x = 0; x < 32; ++x) alpha_tex->at(y, x, 3) = (x + y) % 7 / 7.0f;
  }
  rgba.materials[0].base_color_texture = alpha_tex;
  const Image ra = *bake_into_input_uvs(rgba, source, options).materials[0].base_color_texture;
  ASSERT_EQ(ra.channels(), 4);
  EXPECT_EQ(ra.at(3, 5, 3), alpha_tex->at(3, 5, 3));
  EXPECT_NEAR(ra.at(3, 5, 0), ref.at(3, 5, 0), 1e-6);

  Mesh plain = make_quad(0.5f, 2);
  options.resolution = 24;
  const Mesh pb = bake_into_input_uvs(plain, source, options);
  ASSERT_TRUE(pb.materials[0].base_color_texture);
  EXPECT_EQ(pb.materials[0].base_color_texture->width(), 24);
}

TEST(BakeIntoInputUvs, EachMaterialIsBakedFromItsOwnFacesAtItsOwnSize) {
  Mesh quad = make_quad(0.5f, 1);  // two triangles
  ASSERT_EQ(quad.faces.size(), 2u);
  quad.materials.resize(2);
  quad.materials[0].base_color_texture = std::make_shared<Image>(16, 16, 3, 0.0f);
  quad.materials[1].name = "second";
  quad.materials[1].base_color_texture = std::make_shared<Image>(8, 8, 3, 0.0f);
  quad.face_materials = {0, 1};
  PositionColor source;
  BakeOptions options;
  options.padding_passes = 0;  // uncovered texels stay black
  const Mesh baked = bake_into_input_uvs(quad, source, options);
  ASSERT_EQ(baked.materials.size(), 2u);
  const Image& a = *baked.materials[0].base_color_texture;
  const Image& b = *baked.materials[1].base_color_texture;
  EXPECT_EQ(a.width(), 16);
  EXPECT_EQ(b.width(), 8);
  EXPECT_EQ(baked.materials[1].name, "second");
  const auto lit = [](const Image& t) {
    int n = 0;
    for (int y = 0; y < t.height(); ++y) {
      for (int x = 0; x < t.width(); ++x) n += t.at(y, x, 0) > 0.0f;
    }
    return n;
  };
  // One triangle each (u ≤ v): the N(N+1)/2 texels on its side of the diagonal, centres on it
  // included. Repeat also wraps the half-texel margin across the texture's borders: texels of
  // row −1 … of column −1 and of row N land on column N−1 and row 0, 2N − 3 more.
  EXPECT_EQ(lit(a), 16 * 17 / 2 + 2 * 16 - 3);
  EXPECT_EQ(lit(b), 8 * 9 / 2 + 2 * 8 - 3);
  // Clamp keeps the margin on the border texels, which the triangle covers already.
  for (auto& m : quad.materials) m.wrap_u = m.wrap_v = WrapMode::kClamp;
  const Mesh clamped = bake_into_input_uvs(quad, source, options);
  EXPECT_EQ(lit(*clamped.materials[0].base_color_texture), 16 * 17 / 2);
  EXPECT_EQ(lit(*clamped.materials[1].base_color_texture), 8 * 9 / 2);
}

}  // namespace
}  // namespace e3d
