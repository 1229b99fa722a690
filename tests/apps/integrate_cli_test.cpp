// `elevate3d integrate` end to end: render a sphere with `elevate3d render`, integrate the rendered
// normal map and compare with the rendered depth (the convention round trip of DESIGN.md section
// 2), then the options and the bad inputs.

#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/camera.hpp"
#include "core/image_io.hpp"
#include "core/primitives.hpp"
#include "io/mesh_io.hpp"
#include "run_cli.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using testing_cli::CliRun;

using testing_cli::q;

CliRun run(const std::string& args) { return testing_cli::run_cli(args); }

// Rendered once for the whole suite: a unit-diameter icosphere (20,480 faces) at 128², front view
// (yaw 0, pitch 0) and a second view (yaw 40, pitch 25) for --view 1, with the float layers.
class IntegrateCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    shared_ = fs::temp_directory_path() / ("e3d_integrate_" + std::to_string(::getpid()));
    fs::remove_all(shared_);
    fs::create_directories(shared_);
    Mesh sphere = make_icosphere(5, 0.5f);
    sphere.materials = {Material{}};
    write_mesh(shared_ / "sphere.ply", sphere);
    render_result_ = run("-q render " + q(shared_ / "sphere.ply") + " -o " + q(shared_ / "r") +
                         " -r 128 --all-layers --views '0,0;40,25'");
  }
  static void TearDownTestSuite() { fs::remove_all(shared_); }

  void SetUp() override {
    ASSERT_EQ(render_result_.code, 0) << render_result_.out;
    dir_ = shared_ / ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::create_directories(dir_);
  }
  static fs::path view(int i, const std::string& layer) {
    char name[32];
    std::snprintf(name, sizeof name, "view_%02d_", i);
    return shared_ / "r" / (name + layer);
  }
  static fs::path cameras() { return shared_ / "r" / "cameras.json"; }
  // The round trip of view i: normal map + foreground + camera.
  static std::string view_args(int i) {
    return q(view(i, "normal.png")) + " --mask " + q(view(i, "foreground.png")) + " --camera " +
           q(cameras()) + " --view " + std::to_string(i);
  }
  void expect_no_temporaries() const {
    for (const auto& e : fs::recursive_directory_iterator(dir_)) {
      EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
    }
  }

  static inline fs::path shared_;
  static inline CliRun render_result_;
  fs::path dir_;
};

struct DepthError {
  double max = 0.0;     // as a fraction of the rendered depth range over the foreground
  double median = 0.0;  // idem
  double range = 0.0;   // world units
  std::size_t pixels = 0;
};

// |integrated − rendered| over the rendered foreground, after removing the mean difference when
// `remove_offset` (without a prior the depth is defined only up to a constant).
DepthError compare_depth(const Image& integrated, const Image& rendered, bool remove_offset) {
  std::vector<double> diff;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (int y = 0; y < rendered.height(); ++y) {
    for (int x = 0; x < rendered.width(); ++x) {
      const double r = rendered.at(y, x);
      if (!std::isfinite(r)) continue;
      lo = std::min(lo, r);
      hi = std::max(hi, r);
      diff.push_back(integrated.at(y, x) - r);
    }
  }
  double mean = 0.0;
  for (const double d : diff) mean += d;
  mean /= static_cast<double>(diff.size());
  DepthError e;
  e.range = hi - lo;
  e.pixels = diff.size();
  for (double& d : diff) d = std::abs(d - (remove_offset ? mean : 0.0));
  std::sort(diff.begin(), diff.end());
  e.max = diff.back() / e.range;
  e.median = diff[diff.size() / 2] / e.range;
  return e;
}

// Returns a copy of the 8-bit normal map with G mirrored on the foreground (y down, "DirectX").
Image flip_green(const Image& map, const Image& foreground) {
  Image out = map;
  for (int y = 0; y < map.height(); ++y) {
    for (int x = 0; x < map.width(); ++x) {
      if (foreground.at(y, x) > 0.5f) out.at(y, x, 1) = 1.0f - map.at(y, x, 1);
    }
  }
  return out;
}

// THE CONVENTION TEST. The rendered normals of the sphere, integrated with the rendered camera,
// give back the rendered depth up to a constant; a sign or axis error in any of render's
// encoding, the decoding here and BiNI's pairing would turn the sphere into a saddle or a bowl
// (errors of the order of the whole range).
TEST_F(IntegrateCli, RenderedSphereNormalsGiveBackTheRenderedDepth) {
  for (const int v : {0, 1}) {
    const fs::path out = dir_ / ("d" + std::to_string(v) + ".exr");
    const CliRun r = run("integrate " + view_args(v) + " -o " + q(out));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("iteration   1"), std::string::npos) << r.out;  // progress on stderr
    const Image rendered = read_image(view(v, "depth.exr"));
    const Image integrated = read_image(out);
    ASSERT_EQ(integrated.width(), 128);
    ASSERT_EQ(integrated.channels(), 1);
    const DepthError e = compare_depth(integrated, rendered, true);
    std::printf("view %d: %zu pixels, depth range %.4f, max error %.4f, median %.5f of the range\n",
                v, e.pixels, e.range, e.max, e.median);
    EXPECT_NEAR(e.range, 0.5, 0.02);  // the sphere's radius: the front half is seen
    // Measured at 128²: max 0.037–0.038, median 0.0002 of the ~0.48 range (1e-4 world units,
    // 1/90 pixel). The maximum sits on the silhouette ring, where n_z → 0: the slope n_x/n_z is
    // clamped at 1/min_normal_z = 20 and the interpolated normals of the facetted sphere are
    // least true; the float EXR normals give nearly the same maximum (0.035, test below), so it
    // is not the 8-bit quantization. The median is the interior and would catch any scale error.
    EXPECT_LT(e.max, 0.055);
    EXPECT_LT(e.median, 0.0006);
    // The background stays +inf where the rendered depth is +inf.
    for (int y = 0; y < 128; ++y) {
      for (int x = 0; x < 128; ++x) {
        ASSERT_EQ(std::isinf(integrated.at(y, x)), std::isinf(rendered.at(y, x))) << x << "," << y;
      }
    }
  }
  expect_no_temporaries();
}

// With the rendered depth as prior, the result is the rendered depth itself, no offset removed,
// and the --mesh lies on the sphere in the world frame of cameras.json.
TEST_F(IntegrateCli, WithTheRenderedDepthAsPriorTheDepthMatchesWithoutOffset) {
  const fs::path out = dir_ / "d.exr", mesh = dir_ / "m.ply";
  const CliRun r = run("integrate " + view_args(1) + " --prior " + q(view(1, "depth.exr")) +
                       " -o " + q(out) + " --mesh " + q(mesh));
  ASSERT_EQ(r.code, 0) << r.out;
  const DepthError e = compare_depth(read_image(out), read_image(view(1, "depth.exr")), false);
  std::printf("with prior: max error %.5f, median %.6f of the range\n", e.max, e.median);
  // Measured: max 0.023, median 9e-5 of the range (at the silhouette, see above; the prior
  // weight λ1 = 0.008 is too weak there to hold the steepest pixels).
  EXPECT_LT(e.max, 0.035);
  EXPECT_LT(e.median, 0.0005);
  const Mesh m = read_mesh(mesh);
  EXPECT_EQ(m.positions.size(), e.pixels);  // one vertex per integrated pixel
  std::vector<double> off;
  for (const Eigen::Vector3f& p : m.positions) off.push_back(std::abs(p.norm() - 0.5));
  std::sort(off.begin(), off.end());
  std::printf("mesh: median |r - 0.5| %.6f, max %.6f\n", off[off.size() / 2], off.back());
  EXPECT_LT(off[off.size() / 2], 0.002);
  EXPECT_LT(off.back(), 0.02);
  // Its normals face the camera that saw them.
  const auto j = nlohmann::json::parse(std::ifstream(cameras()));
  Camera cam;
  cam.yaw_deg = j["cameras"][1]["yaw_deg"].get<double>();
  cam.pitch_deg = j["cameras"][1]["pitch_deg"].get<double>();
  const Eigen::Vector3f d = view_direction(cam).cast<float>();
  for (std::size_t i = 0; i < m.normals.size(); i += 97) EXPECT_LT(m.normals[i].dot(d), 0.0f) << i;
}

// `bini` is an alias of `e3d` (identical output); `directx` on the G-mirrored map gives the same
// depth as `e3d` on the original, and on the original map it does not (the flag really flips).
// The float EXR normals and the default mask (no --mask) give the same surface.
TEST_F(IntegrateCli, ConventionsAndFormatsAgree) {
  const std::string tail = " --mask " + q(view(0, "foreground.png")) + " --camera " + q(cameras()) +
                           " --view 0 --quiet -o ";
  const fs::path e3d = dir_ / "e3d.exr", bini = dir_ / "bini.exr", dx = dir_ / "dx.exr",
                 wrong = dir_ / "wrong.exr", nomask = dir_ / "nomask.exr", exr = dir_ / "exr.exr";
  ASSERT_EQ(run("integrate " + q(view(0, "normal.png")) + tail + q(e3d)).code, 0);
  ASSERT_EQ(
      run("integrate " + q(view(0, "normal.png")) + tail + q(bini) + " --convention bini").code, 0);
  EXPECT_TRUE(read_image(e3d) == read_image(bini));
  const fs::path flipped = dir_ / "flipped.png";
  write_image(flipped,
              flip_green(read_image(view(0, "normal.png")), read_image(view(0, "foreground.png"))));
  ASSERT_EQ(run("integrate " + q(flipped) + tail + q(dx) + " --convention directx").code, 0);
  // Not bit-identical: 2(1 − c) − 1 and −(2c − 1) round differently in float for c = k/255, a
  // 1e-7 difference in the normals that the solver carries into the last digits of the depth.
  const Image rendered = read_image(view(0, "depth.exr"));
  const Image de3d = read_image(e3d), ddx = read_image(dx);
  double max_diff = 0.0;
  for (std::size_t i = 0; i < de3d.pixel_count(); ++i) {
    ASSERT_EQ(std::isfinite(de3d.data()[i]), std::isfinite(ddx.data()[i]));
    if (std::isfinite(de3d.data()[i])) {
      max_diff = std::max(max_diff, std::abs(static_cast<double>(de3d.data()[i] - ddx.data()[i])));
    }
  }
  std::printf("directx on the flipped map vs e3d: max difference %.3g world units\n", max_diff);
  EXPECT_LT(max_diff, 1e-5);
  ASSERT_EQ(
      run("integrate " + q(view(0, "normal.png")) + tail + q(wrong) + " --convention directx").code,
      0);
  EXPECT_GT(compare_depth(read_image(wrong), rendered, true).max, 0.3);

  // No --mask: the white background of the PNG is the mask.
  ASSERT_EQ(run("integrate " + q(view(0, "normal.png")) + " --camera " + q(cameras()) +
                " --view 0 --quiet -o " + q(nomask))
                .code,
            0);
  EXPECT_TRUE(read_image(e3d) == read_image(nomask));
  // The float normals (no 8-bit quantization), background = zero normals.
  ASSERT_EQ(run("integrate " + q(view(0, "normal.exr")) + " --camera " + q(cameras()) +
                " --view 0 --quiet -o " + q(exr))
                .code,
            0);
  const DepthError fe = compare_depth(read_image(exr), rendered, true);
  const DepthError pe = compare_depth(read_image(e3d), rendered, true);
  std::printf("float normals: max %.5f median %.6f; 8-bit: max %.5f median %.6f\n", fe.max,
              fe.median, pe.max, pe.median);
  EXPECT_EQ(fe.pixels, pe.pixels);
  EXPECT_LE(fe.median, pe.median);
}

// --pixel-size S without a camera: the same solve, scaled by S; with S = the camera's pixel size
// the output equals the camera run. The --mesh is then in view coordinates (z = −depth).
TEST_F(IntegrateCli, PixelSizeScalesTheDepthAndTheViewFrameMesh) {
  const auto j = nlohmann::json::parse(std::ifstream(cameras()));
  const double s = 2.0 * j["cameras"][0]["half_extent"].get<double>() / 128.0;
  const std::string in = q(view(0, "normal.png")) + " --mask " + q(view(0, "foreground.png"));
  const fs::path cam = dir_ / "cam.exr", unit = dir_ / "unit.exr", scaled = dir_ / "s.exr";
  ASSERT_EQ(run("integrate " + view_args(0) + " --quiet -o " + q(cam)).code, 0);
  const CliRun u =
      run("integrate " + in + " --quiet -o " + q(unit) + " --mesh " + q(dir_ / "m.ply"));
  ASSERT_EQ(u.code, 0) << u.out;
  char size[64];
  std::snprintf(size, sizeof size, "%.17g", s);
  ASSERT_EQ(run("integrate " + in + " --quiet -o " + q(scaled) + " --pixel-size " + size).code, 0);
  const Image dc = read_image(cam), du = read_image(unit), ds = read_image(scaled);
  EXPECT_TRUE(dc == ds);
  double max_diff = 0.0;
  for (std::size_t i = 0; i < dc.pixel_count(); ++i) {
    if (std::isfinite(dc.data()[i])) {
      max_diff = std::max(max_diff, std::abs(du.data()[i] * s - dc.data()[i]));
    }
  }
  EXPECT_LT(max_diff, 1e-6);
  // View frame: pixel (x, y) at ((x + 0.5 − 64), (64 − y − 0.5), −depth) in pixel units.
  const Mesh m = read_mesh(dir_ / "m.ply");
  std::size_t v = 0;
  for (int y = 0; y < 128; ++y) {
    for (int x = 0; x < 128; ++x) {
      if (!std::isfinite(du.at(y, x))) continue;
      ASSERT_LT(v, m.positions.size());
      if (v % 53 == 0) {
        EXPECT_NEAR(m.positions[v].x(), x + 0.5 - 64.0, 1e-4);
        EXPECT_NEAR(m.positions[v].y(), 64.0 - y - 0.5, 1e-4);
        EXPECT_NEAR(m.positions[v].z(), -du.at(y, x), 1e-3);
      }
      ++v;
    }
  }
  EXPECT_EQ(v, m.positions.size());
}

// --weights: the bilateral weights as 16-bit PNGs and the reliability filter mask; on a smooth
// sphere the weights stay near 0.5 and most of the foreground is kept.
TEST_F(IntegrateCli, WeightsAndFilterMaskAreWritten) {
  const fs::path w = dir_ / "weights";
  ASSERT_EQ(
      run("integrate " + view_args(0) + " --quiet -o " + q(dir_ / "d.exr") + " --weights " + q(w))
          .code,
      0);
  const Image fg = read_image(view(0, "foreground.png"));
  const Image wu = read_image(w / "w_u.png"), wv = read_image(w / "w_v.png");
  const Image kept = read_image(w / "filter_mask.png");
  ASSERT_EQ(wu.channels(), 1);
  std::size_t n = 0, near_half = 0, kept_n = 0;
  for (int y = 0; y < 128; ++y) {
    for (int x = 0; x < 128; ++x) {
      if (fg.at(y, x) <= 0.5f) {
        EXPECT_EQ(kept.at(y, x), 0.0f);
        continue;
      }
      ++n;
      near_half += (std::abs(wu.at(y, x) - 0.5f) < 0.1f && std::abs(wv.at(y, x) - 0.5f) < 0.1f);
      kept_n += kept.at(y, x) > 0.5f ? 1 : 0;
    }
  }
  std::printf("weights near 0.5: %zu of %zu; kept %zu\n", near_half, n, kept_n);
  EXPECT_GT(near_half, 9 * n / 10);
  EXPECT_GT(kept_n, 3 * n / 4);
  expect_no_temporaries();
}

// --kept adds λ2 on its pixels (defaults λ1 = 0.008, λ2 = 0.1): with a flat prior (a plane at the
// sphere's mean depth) the kept run is pulled flatter than the λ1-only run, which is flatter than
// the sphere itself. Measured depth ranges: sphere 0.483, λ1 0.126, λ1 + λ2 0.017.
TEST_F(IntegrateCli, KeptPixelsArePulledHarderTowardThePrior) {
  const Image rendered = read_image(view(0, "depth.exr"));
  double mean = 0.0;
  std::size_t n = 0;
  for (const float d : rendered.data()) {
    if (std::isfinite(d)) {
      mean += d;
      ++n;
    }
  }
  Image flat(128, 128, 1, static_cast<float>(mean / static_cast<double>(n)));
  write_image(dir_ / "flat.exr", flat, BitDepth::kFloat);
  const std::string base = "integrate " + view_args(0) + " --quiet --prior " + q(dir_ / "flat.exr");
  ASSERT_EQ(run(base + " -o " + q(dir_ / "l1.exr")).code, 0);
  ASSERT_EQ(
      run(base + " --kept " + q(view(0, "foreground.png")) + " -o " + q(dir_ / "l2.exr")).code, 0);
  auto range = [](const Image& d) {
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    for (const float v : d.data()) {
      if (std::isfinite(v)) {
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
    }
    return static_cast<double>(hi - lo);
  };
  const double r0 = range(rendered), r1 = range(read_image(dir_ / "l1.exr")),
               r2 = range(read_image(dir_ / "l2.exr"));
  std::printf("depth range: sphere %.4f, lambda1 %.4f, lambda1 + lambda2 on kept %.4f\n", r0, r1,
              r2);
  EXPECT_LT(r1, 0.95 * r0);
  EXPECT_LT(r2, 0.8 * r1);
}

TEST_F(IntegrateCli, QuietAndNonConvergence) {
  const CliRun quiet = run("integrate " + view_args(0) + " --quiet -o " + q(dir_ / "d.exr"));
  ASSERT_EQ(quiet.code, 0) << quiet.out;
  EXPECT_EQ(quiet.out.find("iteration"), std::string::npos) << quiet.out;
  const CliRun capped =
      run("integrate " + view_args(0) + " --max-iterations 1 -o " + q(dir_ / "capped.exr"));
  EXPECT_EQ(capped.code, 1) << capped.out;
  EXPECT_NE(capped.out.find("--max-iterations"), std::string::npos) << capped.out;
  EXPECT_FALSE(fs::exists(dir_ / "capped.exr"));
}

// Every bad input exits with 1, names the problem, and leaves no output behind.
TEST_F(IntegrateCli, BadInputExitsWithOneAndWritesNothing) {
  const fs::path out = dir_ / "out.exr";
  const std::string o = " -o " + q(out);
  const std::string cam = " --camera " + q(cameras()) + " --view 0";
  const std::string mask = " --mask " + q(view(0, "foreground.png"));
  auto expect_refused = [&](const std::string& args, const std::string& message) {
    const CliRun r = run("integrate " + args);
    EXPECT_EQ(r.code, 1) << args << "\n" << r.out;
    EXPECT_NE(r.out.find(message), std::string::npos) << args << "\n" << r.out;
    EXPECT_FALSE(fs::exists(out)) << args;
  };
  { std::ofstream(dir_ / "garbage.png") << "this is not a PNG file at all"; }
  expect_refused(q(dir_ / "garbage.png") + o, "garbage.png");
  {
    std::ifstream in(view(0, "normal.png"), std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream(dir_ / "truncated.png", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  }
  expect_refused(q(dir_ / "truncated.png") + o, "truncated.png");
  Image nan_map = read_image(view(0, "normal.exr"));
  nan_map.at(64, 64, 0) = std::numeric_limits<float>::quiet_NaN();
  write_image(dir_ / "nan.exr", nan_map, BitDepth::kFloat);
  expect_refused(q(dir_ / "nan.exr") + o, "NaN");
  write_image(dir_ / "empty_mask.png", Image(128, 128, 1, 0.0f));
  expect_refused(q(view(0, "normal.png")) + " --mask " + q(dir_ / "empty_mask.png") + o,
                 "selects no pixel");
  write_image(dir_ / "white.png", Image(128, 128, 3, 1.0f));
  expect_refused(q(dir_ / "white.png") + o, "background everywhere");
  write_image(dir_ / "small_prior.exr", Image(64, 64, 1, 1.0f), BitDepth::kFloat);
  expect_refused(view_args(0) + " --prior " + q(dir_ / "small_prior.exr") + o, "64×64");
  write_image(dir_ / "one.png", Image(1, 1, 3, 0.5f));
  expect_refused(q(dir_ / "one.png") + o, "2×2");
  expect_refused(q(dir_ / "missing.png") + o, "missing.png");
  expect_refused(q(view(0, "normal.png")) + mask + " --kept " + q(view(0, "foreground.png")) + o,
                 "--prior");
  expect_refused(view_args(0) + " -o " + q(dir_ / "out.png"), ".exr");
  expect_refused(q(view(0, "normal.png")) + " --camera " + q(cameras()) + " --view 7" + o,
                 "--view 7");
  expect_refused(view_args(0) + " --pixel-size 2" + o, "excludes");
  expect_refused(view_args(0) + " --lambda1 -1" + o, "--lambda1");
  expect_refused(view_args(0) + " --convention opengl" + o, "--convention");
  expect_refused(view_args(0) + " -o " + q(dir_ / "no_dir" / "d.exr"), "does not exist");
  // -o naming an input is refused and the input is left as it was.
  const fs::path prior = dir_ / "prior.exr";
  fs::copy_file(view(0, "depth.exr"), prior);
  const auto before = fs::file_size(prior);
  const CliRun same = run("integrate " + view_args(0) + " --prior " + q(prior) + " -o " + q(prior));
  EXPECT_EQ(same.code, 1) << same.out;
  EXPECT_NE(same.out.find("input"), std::string::npos) << same.out;
  EXPECT_EQ(fs::file_size(prior), before);
  EXPECT_TRUE(read_image(prior) == read_image(view(0, "depth.exr")));
  expect_no_temporaries();
}

}  // namespace
}  // namespace e3d
