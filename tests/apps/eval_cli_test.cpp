// `elevate3d eval` end to end on spot against its degraded copy at low resolution (the report's
// numbers recomputed from renders made here), on a sphere against scaled copies (the geometry
// metrics derived by hand), and its refusals (issue 7).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>

#include <nlohmann/json.hpp>

#include "core/camera.hpp"
#include "core/image_ops.hpp"
#include "core/primitives.hpp"
#include "core/transform.hpp"
#include "eval/image_metrics.hpp"
#include "io/mesh_io.hpp"
#include "render/gbuffer.hpp"
#include "run_cli.hpp"
#include "../temp_dir.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;
using testing_cli::run_cli;

using testing_cli::q;

const std::string kSpot = std::string(E3D_EXAMPLES_DIR) + "/spot/spot.obj";
const std::string kSmall = " --views 4 --resolution 128 --samples 20000";

fs::path fresh_dir(const std::string& name) {
  return testing_fixture::fresh_dir("e3d_eval_cli", name);
}

// PSNR (peak 1) of two H×W×3 images over mask > 0.5, written out here rather than taken from
// eval/image_metrics.hpp, as a second computation of the report's number.
double psnr_by_hand(const Image& a, const Image& b, const Image& mask) {
  double se = 0.0, n = 0.0;
  for (int y = 0; y < a.height(); ++y) {
    for (int x = 0; x < a.width(); ++x) {
      if (!(mask.at(y, x) > 0.5f)) continue;
      for (int c = 0; c < 3; ++c) {
        const double d = static_cast<double>(a.at(y, x, c)) - b.at(y, x, c);
        se += d * d;
        n += 1.0;
      }
    }
  }
  return 10.0 * std::log10(n / se);
}

// Mean angle in degrees between two normal maps where both foregrounds are set.
double normal_angle_by_hand(const GBuffer& a, const GBuffer& b) {
  double sum = 0.0, n = 0.0;
  for (int y = 0; y < a.normal.height(); ++y) {
    for (int x = 0; x < a.normal.width(); ++x) {
      if (!(a.foreground.at(y, x) > 0.5f && b.foreground.at(y, x) > 0.5f)) continue;
      const Eigen::Vector3d na(a.normal.at(y, x, 0), a.normal.at(y, x, 1), a.normal.at(y, x, 2));
      const Eigen::Vector3d nb(b.normal.at(y, x, 0), b.normal.at(y, x, 1), b.normal.at(y, x, 2));
      sum += std::atan2(na.cross(nb).norm(), na.dot(nb)) * 180.0 / std::numbers::pi;
      n += 1.0;
    }
  }
  return sum / n;
}

double mean_of(const nlohmann::json& per_view, const char* key) {
  double sum = 0.0;
  for (const auto& v : per_view) sum += v[key].get<double>();
  return sum / static_cast<double>(per_view.size());
}

TEST(EvalCli, SpotAgainstItsDegradedCopyWritesTheReport) {
  const fs::path d = fresh_dir("ok");
  const auto deg = run_cli("degrade " + q(kSpot) + " -o " + q(d / "lq.glb"));
  ASSERT_EQ(deg.code, 0) << deg.out;
  // The HQ itself stands in for a perfect refinement: it must score perfectly, the LQ worse.
  const auto r = run_cli("eval --hq " + q(kSpot) + " --lq " + q(d / "lq.glb") + " --refined " +
                         q(kSpot) + " --refined-seconds 42 -o " + q(d / "report") + kSmall);
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f : {"metrics.json", "metrics.md", "contact_sheet.png", "rapsd.png"}) {
    EXPECT_TRUE(fs::exists(d / "report" / f)) << f;
  }
  // The table is printed.
  EXPECT_NE(r.out.find("| LQ |"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("| refined | 100.00 |"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("42.0 s"), std::string::npos) << r.out;

  std::ifstream in(d / "report" / "metrics.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["models"].size(), 2u);
  const nlohmann::json& lq = j["models"][0];
  const nlohmann::json& refined = j["models"][1];
  EXPECT_EQ(lq["name"], "LQ");
  EXPECT_EQ(j["views"].size(), 4u);
  EXPECT_EQ(j["protocol"]["resolution"], 128);
  EXPECT_EQ(j["protocol"]["surface_samples"], 20000);
  EXPECT_EQ(refined["psnr"], 100.0);
  EXPECT_EQ(refined["chamfer_l2"], 0.0);
  EXPECT_EQ(refined["fscore"], 1.0);
  // The LQ's numbers, a second time from renders made here: the HQ's normalization applied to
  // both models, each view's camera fitted to the normalized HQ at 128², 2×2 supersampled renders
  // over white, the HQ's foreground as the mask (eval/evaluate.hpp's protocol). PSNR and the
  // normal angle are computed by hand; SSIM and the RAPSD gap with the library's functions on
  // these renders. Per view to 1e-6, and the reported values are the means over the views.
  Mesh hq = read_mesh(kSpot);
  Mesh lq_mesh = read_mesh(d / "lq.glb");
  const Similarity to_unit = normalization_of(hq);
  apply_similarity(hq, to_unit);
  apply_similarity(lq_mesh, to_unit);
  const MeshRenderer hq_r(hq), lq_r(lq_mesh);
  RenderOptions ro;
  ro.supersample = true;
  const nlohmann::json& per_view = lq["per_view"];
  ASSERT_EQ(per_view.size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) {
    const Camera cam = fit_camera(hq, j["views"][i]["yaw"].get<double>(),
                                  j["views"][i]["pitch"].get<double>(), 128, 128);
    const GBuffer gh = hq_r.render(cam, ro);
    const GBuffer gl = lq_r.render(cam, ro);
    const Image h = over_white(gh.color);
    const Image l = over_white(gl.color);
    const nlohmann::json& v = per_view[i];
    const double p = psnr_by_hand(l, h, gh.foreground);
    EXPECT_NEAR(v["psnr"].get<double>(), p, 1e-6) << i;
    EXPECT_NEAR(v["texture_mse"].get<double>(), std::pow(10.0, -p / 10.0), 1e-12) << i;
    EXPECT_NEAR(v["normal_angle_deg"].get<double>(), normal_angle_by_hand(gl, gh), 1e-6) << i;
    EXPECT_NEAR(v["ssim"].get<double>(), ssim(l, h, &gh.foreground), 1e-9) << i;
    EXPECT_NEAR(v["rapsd_gap"].get<double>(), rapsd_high_band_gap(l, h), 1e-9) << i;
  }
  for (const char* key : {"psnr", "texture_mse", "ssim", "rapsd_gap", "normal_angle_deg"}) {
    EXPECT_NEAR(lq[key].get<double>(), mean_of(per_view, key), 1e-9) << key;
  }
  // The geometry metrics' own relations (geometry_metrics.hpp's definitions): F = 2PR/(P + R),
  // and mean distance² ≤ mean squared distance in each direction (Jensen), so chamfer_l1² ≤
  // chamfer_l2. Their values are derived on the analytic fixture below.
  const double pr = lq["precision"].get<double>(), rc = lq["recall"].get<double>();
  EXPECT_NEAR(lq["fscore"].get<double>(), 2.0 * pr * rc / (pr + rc), 1e-12);
  EXPECT_LE(std::pow(lq["chamfer_l1"].get<double>(), 2.0), lq["chamfer_l2"].get<double>());
  EXPECT_GT(lq["chamfer_l2"].get<double>(), 0.0);
  // 20% of spot's faces stay within 1% of the diagonal almost everywhere: the F-score at that
  // threshold is near 1 (at 200k samples exactly 1), so only a loose bound is a fact here.
  EXPECT_GT(lq["fscore"].get<double>(), 0.95);
  EXPECT_LE(lq["fscore"].get<double>(), 1.0);
  EXPECT_TRUE(lq["seconds"].is_null());
  EXPECT_EQ(refined["seconds"], 42.0);
  fs::remove_all(d);
}


// The geometry metrics on an analytic fixture: a sphere of radius R (icosphere(5), vertex colours
// so that the renders have content) against copies scaled by k = 1.02 ("LQ") and 1.05
// ("refined") about its centre. Its box is the unit cube, so the HQ's normalization is the
// identity and the threshold τ = 1% of the diagonal √3 is 0.01732. With the same seed both
// surfaces get the same samples scaled by k (faces are drawn by relative area), and a sample's
// nearest neighbour on the other surface is its own image, (k − 1)·|p| away (any other is also
// tangentially off), so with d = (k − 1) R:
//   chamfer_l1 = d, chamfer_l2 = d² (|p| ≤ R on the facets: 0.02% low, measured);
//   normal_consistency = 1 (the same faces' normals); F-score 1 for d = 0.01 < τ, 0 for 0.025 > τ;
//   box_iou of the boxes grown by the 1% margin m = τ (evaluate.cpp): ((1 + 2m)/(k + 2m))³;
//   normal angle (orthographic views): at image radius ρ the angle asin(ρ/R) − asin(ρ/kR), whose
//   mean over the disk is π/4 − k² F(1/k) with F(x) = x² asin x − asin(x)/2 + x √(1 − x²)/2
//   (1.567° for 1.02, 3.451° for 1.05; the 128-px pixel grid and the facets' interpolated normals
//   give 1.521° and 3.419°, so within 0.1°).
TEST(EvalCli, ScaledSphereHasTheDerivedGeometryMetrics) {
  const fs::path d = fresh_dir("sphere");
  Mesh hq = make_icosphere(5, 0.5f);
  for (const Eigen::Vector3f& p : hq.positions) {
    hq.colors.emplace_back(0.5f + 0.8f * p.x(), 0.5f + 0.8f * p.y(), 0.5f);
  }
  const Bounds box = bounding_box(hq);
  ASSERT_NEAR(box.extent().maxCoeff(), 1.0f, 1e-6f);
  write_mesh(d / "hq.ply", hq);
  const double ks[2] = {1.02, 1.05};
  for (int i = 0; i < 2; ++i) {
    Mesh m = hq;
    for (Eigen::Vector3f& p : m.positions) p *= static_cast<float>(ks[i]);
    write_mesh(d / ("scaled" + std::to_string(i) + ".ply"), m);
  }
  const auto r = run_cli("eval --hq " + q(d / "hq.ply") + " --lq " + q(d / "scaled0.ply") +
                         " --refined " + q(d / "scaled1.ply") + " -o " + q(d / "report") + kSmall);
  ASSERT_EQ(r.code, 0) << r.out;
  std::ifstream in(d / "report" / "metrics.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  const double tau = 0.01 * std::sqrt(3.0);
  EXPECT_NEAR(j["protocol"]["fscore_threshold"].get<double>(), tau, 1e-7);
  const auto mean_angle_deg = [](double k) {
    const auto f = [](double x) {
      return x * x * std::asin(x) - std::asin(x) / 2.0 + x * std::sqrt(1.0 - x * x) / 2.0;
    };
    return (std::numbers::pi / 4.0 - k * k * f(1.0 / k)) * 180.0 / std::numbers::pi;
  };
  ASSERT_EQ(j["models"].size(), 2u);
  for (int i = 0; i < 2; ++i) {
    const nlohmann::json& m = j["models"][static_cast<std::size_t>(i)];
    const double k = ks[i];
    const double dist = (k - 1.0) * 0.5;
    EXPECT_NEAR(m["chamfer_l1"].get<double>(), dist, 1e-3 * dist) << k;
    EXPECT_NEAR(m["chamfer_l2"].get<double>(), dist * dist, 2e-3 * dist * dist) << k;
    EXPECT_NEAR(m["normal_consistency"].get<double>(), 1.0, 1e-6) << k;
    const double f = dist < tau ? 1.0 : 0.0;
    EXPECT_EQ(m["fscore"].get<double>(), f) << k;
    EXPECT_EQ(m["precision"].get<double>(), f) << k;
    EXPECT_EQ(m["recall"].get<double>(), f) << k;
    EXPECT_NEAR(m["box_iou"].get<double>(), std::pow((1.0 + 2.0 * tau) / (k + 2.0 * tau), 3.0),
                1e-6)
        << k;
    EXPECT_NEAR(m["normal_angle_deg"].get<double>(), mean_angle_deg(k), 0.1) << k;
  }
  fs::remove_all(d);
}

TEST(EvalCli, RefusesBadInputWithExitOne) {
  const fs::path d = fresh_dir("bad");
  const std::string out = " -o " + q(d / "report") + kSmall;

  // A missing model file, named in the message.
  auto r = run_cli("eval --hq " + q(kSpot) + " --lq " + q(d / "missing.glb") + out);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("missing.glb' does not exist"), std::string::npos) << r.out;

  // A model that fails to load.
  {
    std::ofstream bad(d / "bad.glb", std::ios::binary);
    bad << "this is not a glTF file";
  }
  r = run_cli("eval --hq " + q(kSpot) + " --lq " + q(d / "bad.glb") + out);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("cannot load --lq"), std::string::npos) << r.out;

  // A model far from the HQ (not in its frame).
  Mesh far = make_cube(1.0f);
  for (Eigen::Vector3f& p : far.positions) p.x() += 50.0f;
  write_mesh(d / "far.obj", far);
  r = run_cli("eval --hq " + q(kSpot) + " --refined " + q(d / "far.obj") + out);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("does not overlap"), std::string::npos) << r.out;

  // Nothing to compare, an output that is a file, bad options.
  r = run_cli("eval --hq " + q(kSpot) + out);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("--lq and/or --refined"), std::string::npos) << r.out;
  r = run_cli("eval --hq " + q(kSpot) + " --lq " + q(kSpot) + " -o " + q(kSpot));
  EXPECT_EQ(r.code, 1) << r.out;
  r = run_cli("eval --hq " + q(kSpot) + " --lq " + q(kSpot) + " -o " + q(d / "r") + " --views 0");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("views"), std::string::npos) << r.out;
  r = run_cli("eval --lq " + q(kSpot) + out);  // --hq is required
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_FALSE(fs::exists(d / "report"));  // nothing written by any refusal
  fs::remove_all(d);
}

}  // namespace
}  // namespace e3d
