#include "models/luminance_relief.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>

#include "core/camera.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/primitives.hpp"
#include "render/gbuffer.hpp"

namespace e3d {
namespace {

// The predictor at 4 px of height per unit of luma (the default is 1): tilts of tens of degrees,
// so that the checks below see the band-pass transfer and the signs well above rounding.
LuminanceReliefOptions strong() {
  LuminanceReliefOptions o;
  o.strength = 4.0;
  return o;
}

constexpr double kPi = std::numbers::pi;

// Grey image (R = G = B, so luma = the value: the Rec. 709 weights sum to 1).
template <typename F>
Image grey_image(int h, int w, F value) {
  Image im(h, w, 3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const auto v = static_cast<float>(value(y, x));
      for (int c = 0; c < 3; ++c) im.at(y, x, c) = v;
    }
  }
  return im;
}

Image disc_mask(int h, int w, double cy, double cx, double r) {
  Image m(h, w, 1);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      m.at(y, x) = std::hypot(y + 0.5 - cy, x + 0.5 - cx) <= r ? 1.0f : 0.0f;
    }
  }
  return m;
}

void expect_unit_and_finite(const Image& n, const Image& fg) {
  for (int y = 0; y < n.height(); ++y) {
    for (int x = 0; x < n.width(); ++x) {
      const float* p = n.pixel(y, x);
      ASSERT_TRUE(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]));
      ASSERT_NEAR(std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]), 1.0, 1e-5);
      ASSERT_GT(p[2], 0.0f);
      if (fg.at(y, x) <= 0.5f) {
        ASSERT_EQ(p[0], 0.0f);
        ASSERT_EQ(p[1], 0.0f);
        ASSERT_EQ(p[2], 1.0f);
      }
    }
  }
}

// A flat colour inside a disc on a white background: no relief anywhere, including along the
// silhouette (the normalized convolution keeps the background from leaking in).
TEST(LuminanceRelief, FlatColourIsFlat) {
  const Image fg = disc_mask(48, 40, 24.0, 20.0, 15.0);
  Image rgb = grey_image(48, 40, [](int, int) { return 0.37; });
  for (int y = 0; y < 48; ++y) {
    for (int x = 0; x < 40; ++x) {
      if (fg.at(y, x) <= 0.5f) {
        for (int c = 0; c < 3; ++c) rgb.at(y, x, c) = 1.0f;
      }
    }
  }
  const Image n = LuminanceReliefPredictor().predict(rgb, fg);
  expect_unit_and_finite(n, fg);
  for (std::size_t i = 0; i < n.pixel_count(); ++i) {
    EXPECT_NEAR(n.data()[3 * i + 0], 0.0f, 1e-5);
    EXPECT_NEAR(n.data()[3 * i + 1], 0.0f, 1e-5);
    EXPECT_NEAR(n.data()[3 * i + 2], 1.0f, 1e-6);
  }
}

// A luminance sinusoid along the columns: away from the image border the slope n_x / n_z equals
// −strength × transfer(ω) × the luma derivative, with the band-pass transfer of two Gaussians
// and the central difference's sin(ω)/ω (header, "Band"). Along the rows the same holds for
// n_y / n_z with the opposite sign (the row axis points down, view y up).
TEST(LuminanceRelief, SinusoidSlopeMatchesTheBandPassTransfer) {
  const int size = 96;
  const double omega = 2.0 * kPi / 16.0, amp = 0.4;
  const LuminanceReliefOptions o = strong();
  const double transfer = std::exp(-0.5 * omega * omega * o.sigma_fine * o.sigma_fine) -
                          std::exp(-0.5 * omega * omega * o.sigma_coarse * o.sigma_coarse);
  const double central = std::sin(omega) / omega;
  const Image fg(size, size, 1, 1.0f);
  const LuminanceReliefPredictor predictor(o);
  const Image ncol = predictor.predict(
      grey_image(size, size, [&](int, int x) { return 0.5 + amp * std::sin(omega * x); }), fg);
  const Image nrow = predictor.predict(
      grey_image(size, size, [&](int y, int) { return 0.5 + amp * std::sin(omega * y); }), fg);
  expect_unit_and_finite(ncol, fg);
  const int margin = 20;  // > 3 σ_coarse: the zero outside the image does not reach
  const double peak = o.strength * transfer * central * amp * omega;  // largest |slope|
  EXPECT_GT(peak, 0.5);  // a real tilt (about 28°), not a near-flat map
  // Measured: max error 9.4e-5 of the 0.545 peak (the discrete, 3σ-truncated kernels against the
  // continuous transfer); 0.5% of the peak still rejects a wrong σ, strength or difference.
  const double tolerance = 0.005 * peak;
  double max_err = 0.0;
  for (int y = margin; y < size - margin; ++y) {
    for (int x = margin; x < size - margin; ++x) {
      const double dl_dc = amp * omega * std::cos(omega * x);  // luma derivative along columns
      const double sx = ncol.at(y, x, 0) / ncol.at(y, x, 2);
      max_err = std::max(max_err, std::abs(sx - (-o.strength * transfer * central * dl_dc)));
      EXPECT_NEAR(ncol.at(y, x, 1), 0.0f, 1e-5);
      // Rows: the same field turned by 90°: n_y / n_z = +∂h/∂r.
      const double dl_dr = amp * omega * std::cos(omega * y);
      const double sy = nrow.at(y, x, 1) / nrow.at(y, x, 2);
      max_err = std::max(max_err, std::abs(sy - o.strength * transfer * central * dl_dr));
      EXPECT_NEAR(nrow.at(y, x, 0), 0.0f, 1e-5);
    }
  }
  EXPECT_LT(max_err, tolerance) << "peak slope " << peak;
}

// A bright disc on a darker object is a bump: the normals on its rim point outward.
TEST(LuminanceRelief, BrightDiscIsABump) {
  const int size = 64;
  const double c = 32.0, r = 8.0;
  const Image fg(size, size, 1, 1.0f);
  const Image rgb = grey_image(size, size, [&](int y, int x) {
    return std::hypot(y + 0.5 - c, x + 0.5 - c) <= r ? 0.9 : 0.2;
  });
  const Image n = LuminanceReliefPredictor(strong()).predict(rgb, fg);
  expect_unit_and_finite(n, fg);
  const int ic = static_cast<int>(c), ir = static_cast<int>(r);
  // Right rim: the surface falls to the right → n_x > 0; left rim n_x < 0.
  EXPECT_GT(n.at(ic, ic + ir, 0), 0.3f);
  EXPECT_LT(n.at(ic, ic - ir - 1, 0), -0.3f);
  // Top rim (small row): the surface falls toward the top of the image → n_y > 0 (y up).
  EXPECT_GT(n.at(ic - ir - 1, ic, 1), 0.3f);
  EXPECT_LT(n.at(ic + ir, ic, 1), -0.3f);
  // Symmetric about the centre.
  EXPECT_NEAR(n.at(ic, ic + ir, 0), -n.at(ic, ic - ir - 1, 0), 1e-5);
  EXPECT_NEAR(n.at(ic - ir - 1, ic, 1), -n.at(ic + ir, ic, 1), 1e-5);
  // The disc's flat centre and the far field are flat.
  EXPECT_GT(n.at(ic, ic, 2), 0.999f);
  EXPECT_GT(n.at(3, 3, 2), 0.999f);
}

// The sign convention through the renderer: a small sphere whose colour is its height toward the
// camera (brighter is nearer) is read as a dome, so the predicted normals tilt the same way as the
// sphere's rendered view-space normals (DESIGN.md section 2) wherever those tilt clearly.
TEST(LuminanceRelief, RenderedDomeTiltsLikeTheRenderedNormals) {
  Mesh sphere = make_icosphere(4, 0.5f);
  Camera camera;  // yaw 0, pitch 0: view z toward the camera is world −Z
  camera.width = camera.height = 48;
  camera.half_extent = 1.5;  // pixel size 1/16: the sphere's radius is 8 pixels
  const Eigen::Vector3d toward_camera = -view_direction(camera);
  sphere.colors.clear();
  for (const Eigen::Vector3f& p : sphere.positions) {
    const double height = p.cast<double>().dot(toward_camera) / 0.5;  // −1 … 1
    sphere.colors.push_back(Eigen::Vector3f::Constant(static_cast<float>(0.5 + 0.45 * height)));
  }
  sphere.materials = {Material{}};
  const GBuffer g = render_gbuffer(sphere, camera);
  const Image rgb = convert_channels(g.color, 3);
  const Image n = LuminanceReliefPredictor().predict(rgb, g.foreground);
  expect_unit_and_finite(n, g.foreground);
  int checked = 0, agree_x = 0, agree_y = 0, tilted_x = 0, tilted_y = 0;
  for (int y = 0; y < camera.height; ++y) {
    for (int x = 0; x < camera.width; ++x) {
      if (g.foreground.at(y, x) <= 0.5f) continue;
      const float rx = g.normal.at(y, x, 0), ry = g.normal.at(y, x, 1);
      if (std::abs(rx) > 0.3f) {
        ++tilted_x;
        agree_x += (rx > 0) == (n.at(y, x, 0) > 0) ? 1 : 0;
      }
      if (std::abs(ry) > 0.3f) {
        ++tilted_y;
        agree_y += (ry > 0) == (n.at(y, x, 1) > 0) ? 1 : 0;
      }
      ++checked;
    }
  }
  ASSERT_GT(checked, 150);  // π·8² ≈ 200 pixels
  ASSERT_GT(tilted_x, 60);
  EXPECT_EQ(agree_x, tilted_x);
  EXPECT_EQ(agree_y, tilted_y);
}

// A real asset (spot's 1024² texture, inside a disc foreground): every output normal is finite
// and unit, the background exactly (0, 0, 1), and the texture gives relief (not a flat map).
TEST(LuminanceRelief, RealTextureGivesFiniteUnitRelief) {
  const Image texture = read_image(std::string(E3D_EXAMPLES_DIR) + "/spot/spot_texture.png");
  const Image fg = disc_mask(texture.height(), texture.width(), 0.5 * texture.height(),
                             0.5 * texture.width(), 0.45 * texture.width());
  const Image n = LuminanceReliefPredictor(strong()).predict(texture, fg);  // RGB or RGBA accepted
  expect_unit_and_finite(n, fg);
  std::size_t tilted = 0;
  for (std::size_t i = 0; i < n.pixel_count(); ++i) tilted += n.data()[3 * i + 2] < 0.98f ? 1 : 0;
  EXPECT_GT(tilted, n.pixel_count() / 100);
}

TEST(LuminanceRelief, BadInputIsAnInputError) {
  const LuminanceReliefPredictor p;
  const Image rgb(8, 8, 3, 0.5f), fg(8, 8, 1, 1.0f);
  EXPECT_THROW((void)p.predict(rgb, Image(8, 9, 1, 1.0f)), InputError);
  EXPECT_THROW((void)p.predict(rgb, Image(8, 8, 3, 1.0f)), InputError);
  EXPECT_THROW((void)p.predict(Image(8, 8, 1, 0.5f), fg), InputError);
  EXPECT_THROW((void)p.predict(Image(), fg), InputError);
  Image nan_rgb = rgb;
  nan_rgb.at(3, 4, 1) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW((void)p.predict(nan_rgb, fg), InputError);
  Image inf_fg = fg;
  inf_fg.at(0, 0) = std::numeric_limits<float>::infinity();
  EXPECT_THROW((void)p.predict(rgb, inf_fg), InputError);
  EXPECT_THROW(LuminanceReliefPredictor({-1.0, 0.8, 6.0}), InputError);
  EXPECT_THROW(LuminanceReliefPredictor({4.0, 2.0, 1.0}), InputError);
  EXPECT_THROW(LuminanceReliefPredictor({4.0, 0.8, std::nan("")}), InputError);
  // Zero strength: a valid, flat predictor.
  const Image flat = LuminanceReliefPredictor({0.0, 0.8, 6.0})
                         .predict(grey_image(8, 8, [](int y, int x) { return 0.1 * (x + y); }), fg);
  for (std::size_t i = 0; i < flat.pixel_count(); ++i) EXPECT_EQ(flat.data()[3 * i + 2], 1.0f);
}

}  // namespace
}  // namespace e3d
