// The evaluation protocol (issue 7) at reduced sizes: evaluation views, a model against itself,
// a shifted sphere (analytic Chamfer), blurred textures of spot, refusals, and the report files.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>

#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "core/image_io.hpp"
#include "core/primitives.hpp"
#include "core/transform.hpp"
#include "eval/degrade.hpp"
#include "eval/evaluate.hpp"
#include "eval/plot.hpp"
#include "io/mesh_io.hpp"

namespace e3d {
namespace {

const char* const kSpot = E3D_EXAMPLES_DIR "/spot/spot.obj";

Eigen::Vector3d direction(const ViewAngles& v) {
  const double y = v.yaw_deg * std::numbers::pi / 180.0;
  const double p = v.pitch_deg * std::numbers::pi / 180.0;
  return {-std::sin(y) * std::cos(p), std::sin(p), -std::cos(y) * std::cos(p)};
}

double angle_deg(const ViewAngles& a, const ViewAngles& b) {
  return std::acos(std::clamp(direction(a).dot(direction(b)), -1.0, 1.0)) * 180.0 /
         std::numbers::pi;
}

// Small, fast settings: the metrics' behaviour does not depend on the size.
EvalOptions small_options() {
  EvalOptions o;
  o.views = 4;
  o.resolution = 96;
  o.surface_samples = 5000;
  return o;
}

const Mesh& spot() {
  static const Mesh mesh = read_mesh(kSpot);
  return mesh;
}

TEST(EvaluationViews, EvenOnTheSphereAndNeverAMainScheduleView) {
  for (int n = 1; n <= 64; ++n) {
    const std::vector<ViewAngles> views = evaluation_views(n);
    ASSERT_EQ(views.size(), static_cast<std::size_t>(n));
    for (const ViewAngles& v : views) {
      EXPECT_GE(v.pitch_deg, -90.0);
      EXPECT_LE(v.pitch_deg, 90.0);
      for (const ViewAngles& m : main_schedule()) EXPECT_GE(angle_deg(v, m), 1.0) << n;
    }
  }
  // 16 views: balanced (centroid near the centre) and spread (no two closer than ~half the
  // spacing of 16 equal caps, √(4π/16) rad ≈ 51°).
  const std::vector<ViewAngles> views = evaluation_views(16);
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  double closest = 180.0;
  for (std::size_t i = 0; i < views.size(); ++i) {
    centroid += direction(views[i]) / 16.0;
    for (std::size_t j = i + 1; j < views.size(); ++j) {
      closest = std::min(closest, angle_deg(views[i], views[j]));
    }
  }
  EXPECT_LT(centroid.norm(), 0.05);
  EXPECT_GT(closest, 25.0);
  EXPECT_EQ(evaluation_views(16), views);  // deterministic
  EXPECT_THROW(evaluation_views(0), InputError);
  EXPECT_THROW(evaluation_views(5000), InputError);
}

TEST(EvaluateModels, AModelAgainstItselfIsPerfect) {
  const EvalOptions o = small_options();
  const EvalReport r = evaluate_models(spot(), {{"self", spot(), 12.5}}, o);
  ASSERT_EQ(r.models.size(), 1u);
  const ModelMetrics& m = r.models[0];
  EXPECT_EQ(m.psnr, o.psnr_cap);
  EXPECT_NEAR(m.ssim, 1.0, 1e-9);
  EXPECT_EQ(m.rapsd_gap, 0.0);
  EXPECT_EQ(m.chamfer_l2, 0.0);
  EXPECT_EQ(m.fscore, 1.0);
  EXPECT_NEAR(m.normal_consistency, 1.0, 1e-6);
  EXPECT_EQ(m.normal_angle_deg, 0.0);
  EXPECT_NEAR(m.brisque, r.hq_brisque, 1e-9);
  EXPECT_EQ(m.box_iou, 1.0);
  EXPECT_EQ(m.seconds, 12.5);
  ASSERT_EQ(m.per_view.size(), 4u);
  ASSERT_EQ(r.views.size(), 4u);
  EXPECT_EQ(r.views, evaluation_views(4));
  // HQ-normalized frame: spot's largest extent is 1.
  EXPECT_GT(r.hq_diagonal, 1.0);
  EXPECT_LT(r.hq_diagonal, std::sqrt(3.0));
  EXPECT_NEAR(r.fscore_threshold, 0.01 * r.hq_diagonal, 1e-12);
  EXPECT_EQ(r.rapsd_frequency.size(), 48u);  // floor(96 / 2) bins
  EXPECT_EQ(m.rapsd_power, r.hq_rapsd_power);
}

// The HQ frame is the HQ's normalization: a sphere of radius 1 becomes radius 0.5, a shift t
// becomes t/2, and Chamfer-L2 = (t/2)²/3 (geometry_metrics_test derives it).
TEST(EvaluateModels, ShiftedSphereGivesTheAnalyticChamferInTheHqFrame) {
  // Grey, so that the shifted silhouette shows against the white background.
  Mesh hq = make_icosphere(5, 1.0f);
  if (hq.materials.empty()) hq.materials.emplace_back();
  hq.materials[0].base_color_factor = {0.5f, 0.5f, 0.5f, 1.0f};
  Mesh moved = hq;
  const float t = 0.12f;
  for (Eigen::Vector3f& p : moved.positions) p.x() += t;
  EvalOptions o = small_options();
  o.surface_samples = 60000;
  const EvalReport r = evaluate_models(hq, {{"moved", moved}}, o);
  const double s = normalization_of(hq).scale;
  ASSERT_NEAR(s, 0.5, 1e-3);
  const double tn = t * s;
  const ModelMetrics& m = r.models[0];
  EXPECT_NEAR(m.chamfer_l2, tn * tn / 3.0, 0.05 * tn * tn / 3.0);
  EXPECT_NEAR(m.fscore, r.fscore_threshold / tn, 0.03);
  // The silhouette shifts by tn in most views: some normal error, foreground mismatch in PSNR.
  EXPECT_GT(m.normal_angle_deg, 1.0);
  EXPECT_LT(m.psnr, o.psnr_cap);
}

TEST(EvaluateModels, BlurredTexturesLowerPsnrAndRaiseTheRapsdGap) {
  DegradeOptions mild;
  mild.face_fraction = 1.0;
  mild.blur_sigma = 2.0;
  DegradeOptions strong = mild;
  strong.blur_sigma = 8.0;
  EvalOptions o = small_options();
  o.resolution = 128;
  const EvalReport r = evaluate_models(
      spot(), {{"mild", degrade(spot(), mild)}, {"strong", degrade(spot(), strong)}}, o);
  const ModelMetrics& a = r.models[0];
  const ModelMetrics& b = r.models[1];
  EXPECT_LT(a.psnr, o.psnr_cap);
  EXPECT_LT(b.psnr, a.psnr);
  EXPECT_LT(b.ssim, a.ssim);
  EXPECT_GT(a.rapsd_gap, 0.0);
  EXPECT_GT(b.rapsd_gap, a.rapsd_gap);
  // Per view too, not only on average.
  for (std::size_t v = 0; v < a.per_view.size(); ++v) {
    EXPECT_LT(b.per_view[v].psnr, a.per_view[v].psnr) << v;
    EXPECT_GT(b.per_view[v].rapsd_gap, a.per_view[v].rapsd_gap) << v;
  }
  // The geometry is untouched by a texture blur.
  EXPECT_EQ(a.chamfer_l2, 0.0);
  EXPECT_EQ(b.fscore, 1.0);
}

TEST(EvaluateModels, RefusesModelsThatDoNotOverlap) {
  const Mesh hq = make_icosphere(3, 1.0f);
  const EvalOptions o = small_options();
  // Far away: no box overlap.
  Mesh far = hq;
  for (Eigen::Vector3f& p : far.positions) p.x() += 10.0f;
  try {
    evaluate_models(hq, {{"far", far}}, o);
    FAIL() << "no refusal";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("'far' does not overlap"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("IoU"), std::string::npos) << e.what();
  }
  // Same bounding box, other surface: eight small spheres at the corners of the HQ's box.
  Mesh corners;
  for (int k = 0; k < 8; ++k) {
    Mesh ball = make_icosphere(2, 0.1f);
    const Eigen::Vector3f c((k & 1) ? 0.9f : -0.9f, (k & 2) ? 0.9f : -0.9f, (k & 4) ? 0.9f : -0.9f);
    const int base = static_cast<int>(corners.positions.size());
    for (const Eigen::Vector3f& p : ball.positions) corners.positions.push_back(p + c);
    for (const Eigen::Vector3i& f : ball.faces) {
      corners.faces.push_back(f + Eigen::Vector3i::Constant(base));
    }
  }
  try {
    evaluate_models(hq, {{"corners", corners}}, o);
    FAIL() << "no refusal";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("Chamfer"), std::string::npos) << e.what();
  }
}

TEST(EvaluateModels, RefusesBadInput) {
  const Mesh hq = make_icosphere(2, 1.0f);
  const EvalOptions o = small_options();
  EXPECT_THROW(evaluate_models(hq, {}, o), InputError);
  EXPECT_THROW(evaluate_models(hq, {{"a", hq}, {"a", hq}}, o), InputError);
  EXPECT_THROW(evaluate_models(hq, {{"", hq}}, o), InputError);
  EXPECT_THROW(evaluate_models(hq, {{"empty", Mesh{}}}, o), InputError);
  EXPECT_THROW(evaluate_models(Mesh{}, {{"a", hq}}, o), InputError);
  Mesh broken = hq;
  broken.faces[0][1] = 1000000;
  EXPECT_THROW(evaluate_models(hq, {{"broken", broken}}, o), InputError);
  // Zero area (collinear corners) over the HQ's whole box: passes the box check, not sampling.
  Mesh needle;
  needle.positions = {{-1, -1, -1}, {0, 0, 0}, {1, 1, 1}};
  needle.faces = {{0, 1, 2}};
  try {
    evaluate_models(hq, {{"needle", needle}}, o);
    FAIL() << "no refusal";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("'needle'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("surface area"), std::string::npos) << e.what();
  }
  EvalOptions bad = o;
  bad.views = 0;
  EXPECT_THROW(evaluate_models(hq, {{"a", hq}}, bad), InputError);
  bad = o;
  bad.resolution = 8;
  EXPECT_THROW(evaluate_models(hq, {{"a", hq}}, bad), InputError);
  bad = o;
  bad.surface_samples = 0;
  EXPECT_THROW(evaluate_models(hq, {{"a", hq}}, bad), InputError);
  bad = o;
  bad.fscore_fraction = 0.0;
  EXPECT_THROW(evaluate_models(hq, {{"a", hq}}, bad), InputError);
  bad = o;
  bad.brisque_model_dir = "/nonexistent/brisque";
  EXPECT_THROW(evaluate_models(hq, {{"a", hq}}, bad), IoError);
}

TEST(WriteEvalReport, WritesTheFourFiles) {
  DegradeOptions d;
  d.face_fraction = 0.3;
  const std::vector<EvalModel> models{{"LQ", degrade(spot(), d)}, {"refined", spot(), 3.0}};
  EvalOptions o = small_options();
  o.views = 5;
  const EvalReport r = evaluate_models(spot(), models, o);
  const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) / "e3d_eval_report";
  std::filesystem::remove_all(dir);
  write_eval_report(r, spot(), models, dir / "nested");

  std::ifstream in(dir / "nested" / "metrics.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["models"].size(), 2u);
  EXPECT_EQ(j["models"][0]["name"], "LQ");
  EXPECT_TRUE(j["models"][0]["seconds"].is_null());  // unknown (NaN) is null
  EXPECT_EQ(j["models"][1]["seconds"], 3.0);
  EXPECT_EQ(j["models"][1]["psnr"], o.psnr_cap);
  EXPECT_EQ(j["models"][0]["per_view"].size(), 5u);
  EXPECT_EQ(j["views"].size(), 5u);
  EXPECT_DOUBLE_EQ(j["models"][0]["chamfer_l2"].get<double>(), r.models[0].chamfer_l2);
  EXPECT_GT(r.models[0].chamfer_l2, 0.0);
  EXPECT_LT(r.models[0].psnr, o.psnr_cap);

  std::ifstream md(dir / "nested" / "metrics.md");
  const std::string table((std::istreambuf_iterator<char>(md)), std::istreambuf_iterator<char>());
  EXPECT_NE(table.find("| LQ |"), std::string::npos);
  EXPECT_NE(table.find("| refined | 100.00 | 1.0000 |"), std::string::npos) << table;
  EXPECT_NE(table.find("| HQ (reference) |"), std::string::npos);
  EXPECT_NE(table.find("3.0 s"), std::string::npos);

  // Sheet: 4 views (of 5) in rows of LQ, refined, HQ textured then as normals: 6 columns.
  const Image sheet = read_image(dir / "nested" / "contact_sheet.png");
  EXPECT_GT(sheet.width(), sheet.height());
  const Image plot = read_image(dir / "nested" / "rapsd.png");
  EXPECT_EQ(plot.width(), 800);
  EXPECT_EQ(plot.height(), 560);
  // No stray temporary files.
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir / "nested")) {
    (void)entry;
    ++files;
  }
  EXPECT_EQ(files, 4);
}

// Counts pixels close to an RGB colour.
int count_color(const Image& img, float r, float g, float b) {
  int n = 0;
  for (int y = 0; y < img.height(); ++y) {
    for (int x = 0; x < img.width(); ++x) {
      if (std::abs(img.at(y, x, 0) - r) < 0.08f && std::abs(img.at(y, x, 1) - g) < 0.08f &&
          std::abs(img.at(y, x, 2) - b) < 0.08f) {
        ++n;
      }
    }
  }
  return n;
}

TEST(PlotLogLog, DrawsEachSeriesWhereItsPointsAre) {
  // y = x² on [1e-2, 1]: on log-log axes a straight line from the bottom-left to the top-right.
  PlotSeries s{"square", {}, {}, {1.0f, 0.0f, 0.0f}};
  for (int i = 0; i <= 40; ++i) {
    const double x = std::pow(10.0, -2.0 + i / 20.0);
    s.x.push_back(x);
    s.y.push_back(x * x);
  }
  LogLogPlot p;
  p.title = "t";
  p.x_label = "x";
  p.y_label = "y";
  const Image img = plot_loglog({s}, p);
  ASSERT_EQ(img.width(), 800);
  // Red ink in the lower-left and the upper-right quarter of the plot area, not the others.
  const auto red_in = [&](int x0, int y0, int x1, int y1) {
    int n = 0;
    for (int y = y0; y < y1; ++y) {
      for (int x = x0; x < x1; ++x) {
        if (img.at(y, x, 0) > 0.8f && img.at(y, x, 1) < 0.3f && img.at(y, x, 2) < 0.3f) ++n;
      }
    }
    return n;
  };
  EXPECT_GT(red_in(100, 320, 400, 490), 50);
  EXPECT_GT(red_in(480, 50, 770, 250), 50);
  EXPECT_EQ(red_in(480, 320, 770, 490), 0);
  EXPECT_EQ(red_in(100, 50, 400, 250), 0);
  EXPECT_GT(count_color(img, 0.0f, 0.0f, 0.0f), 500);  // axes and text
  // Non-positive points are skipped; a series of none at all is refused.
  PlotSeries bad{"bad", {0.0, -1.0}, {1.0, 1.0}, {0, 0, 0}};
  EXPECT_THROW(plot_loglog({bad}, p), InputError);
  EXPECT_THROW(plot_loglog({}, p), InputError);
  PlotSeries uneven{"uneven", {1.0, 2.0}, {1.0}, {0, 0, 0}};
  EXPECT_THROW(plot_loglog({uneven}, p), InputError);
}

}  // namespace
}  // namespace e3d
