// `elevate3d report` end to end (issue 18): the page of a tiny refine run with its eval, of the
// eval folder alone, of an unfinished run, of a tiny benchmark, and the refusals. The browser
// side (viewers, orbit, table against metrics.json in Chromium) is tests/report's browser test.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "../temp_dir.hpp"
#include "run_cli.hpp"

namespace {

namespace fs = std::filesystem;
using e3d::testing_cli::q;
using e3d::testing_cli::run_cli;

const std::string kSpot = std::string(E3D_EXAMPLES_DIR) + "/spot/spot.obj";
const fs::path kBox = fs::path(E3D_TEST_DATA_DIR) / "BoxTextured" / "BoxTextured.glb";
// 64 px, 2 views, a small fusion and export: seconds.
const std::string kTinyRefine =
    " --quiet --resolution 64 --max-views 2 --set sampler.steps=6 --set fusion.points=20000"
    " --set fusion.octree_depth=6 --export-faces 1500 --set export.resolution=256";
const std::string kTinyEval = " --views 2 --resolution 64 --samples 2000";

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {(std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>()};
}

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t i = text.find(what); i != std::string::npos; i = text.find(what, i + 1)) ++n;
  return n;
}

// The cell of the table for (model, key): its data-value text.
std::string cell_value(const std::string& html, const std::string& model, const std::string& key) {
  const std::string tag = "data-model=\"" + model + "\" data-key=\"" + key + "\" data-value=\"";
  const std::size_t i = html.find(tag);
  if (i == std::string::npos) return "(absent)";
  const std::size_t j = html.find('"', i + tag.size());
  return html.substr(i + tag.size(), j - i - tag.size());
}

// One tiny run shared by the tests: spot degraded, refined (run directory refined_run, the
// refine's default), evaluated.
class ReportCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = testing_fixture::fresh_dir("e3d_report_cli", "run");
    auto r = run_cli("degrade " + q(kSpot) + " -o " + q(dir_ / "lq.glb"));
    ASSERT_EQ(r.code, 0) << r.out;
    r = run_cli("refine " + q(dir_ / "lq.glb") + " -o " + q(dir_ / "refined.glb") + kTinyRefine);
    ASSERT_EQ(r.code, 0) << r.out;
    r = run_cli("eval --hq " + q(kSpot) + " --lq " + q(dir_ / "lq.glb") + " --refined " +
                q(dir_ / "refined.glb") + " -o " + q(dir_ / "eval") + kTinyEval);
    ASSERT_EQ(r.code, 0) << r.out;
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  static fs::path dir_;
};
fs::path ReportCli::dir_;

TEST_F(ReportCli, RunDirectoryWithItsEvalShowsEverything) {
  const fs::path rep = dir_ / "report_run";
  const auto r = run_cli("report " + q(dir_ / "refined_run") + " --eval " + q(dir_ / "eval") +
                         " -o " + q(rep));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("file://"), std::string::npos) << r.out;
  const std::string html = read_text(rep / "index.html");
  // Three model scripts holding GLBs ("glTF" is "Z2xURg" in base64), and the viewers' code.
  for (const char* m : {"degraded", "refined", "original"}) {
    const std::string js = read_text(rep / "models" / (std::string(m) + ".js"));
    EXPECT_NE(js.find("[\"" + std::string(m) + "\"] =\n\"Z2xURg"), std::string::npos) << m;
    EXPECT_NE(html.find("src=\"models/" + std::string(m) + ".js\""), std::string::npos) << m;
  }
  EXPECT_GT(fs::file_size(rep / "viewer.js"), 100000u);
  EXPECT_NE(read_text(rep / "THREE_LICENSE.txt").find("MIT"), std::string::npos);
  // Every number of metrics.json in the table, as JSON prints it.
  const nlohmann::json m = nlohmann::json::parse(read_text(dir_ / "eval" / "metrics.json"));
  int cells = 0;
  for (const nlohmann::json& model : m["models"]) {
    for (const auto& [key, v] : model.items()) {
      if (!v.is_number() && !v.is_null()) continue;
      EXPECT_EQ(cell_value(html, model["name"], key), v.is_null() ? "null" : v.dump())
          << model["name"] << " " << key;
      ++cells;
    }
  }
  EXPECT_GE(cells, 24);
  EXPECT_EQ(cell_value(html, "HQ", "brisque"), m["hq"]["brisque"].dump());
  EXPECT_EQ(count(html, "<polyline data-series="), 3u);  // LQ, refined, HQ
  // One strip per view of the run, the refined ones with their images copied.
  const nlohmann::json views =
      nlohmann::json::parse(read_text(dir_ / "refined_run" / "views.json"));
  EXPECT_EQ(count(html, "<div class=\"strip\">"), views.size());
  int refined = 0;
  for (const nlohmann::json& v : views) {
    const std::string folder = v["folder"];
    if (folder.empty()) continue;
    ++refined;
    for (const char* f : {"render.png", "refined.png", "mask.png"}) {
      EXPECT_TRUE(fs::exists(rep / "views" / folder / f)) << folder << "/" << f;
    }
  }
  EXPECT_EQ(refined, 2);
  const nlohmann::json rec = nlohmann::json::parse(read_text(rep / "report.json"));
  EXPECT_EQ(rec["source"], "refine run");
  EXPECT_EQ(rec["models"], 3);
  EXPECT_EQ(rec["views"], 2);
  EXPECT_TRUE(rec["missing"].empty()) << rec.dump();
  EXPECT_EQ(html.find("id=\"missing\""), std::string::npos);

  // Rerun into the same folder: replaced, no temporary folder left beside it.
  const auto again = run_cli("report " + q(dir_ / "refined_run") + " -o " + q(rep));
  ASSERT_EQ(again.code, 0) << again.out;
  EXPECT_FALSE(fs::exists(rep / "models" / "original.js"));  // no --eval: no original this time
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
  }
}

TEST_F(ReportCli, EvalFolderFindsItsModelsAndTheRefinesRunDirectory) {
  const fs::path rep = dir_ / "report_eval";
  const auto r = run_cli("report " + q(dir_ / "eval") + " -o " + q(rep));
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json rec = nlohmann::json::parse(read_text(rep / "report.json"));
  EXPECT_EQ(rec["source"], "eval");
  EXPECT_EQ(rec["models"], 3);
  EXPECT_EQ(rec["views"], 2);  // found refined_run beside refined.glb
  EXPECT_TRUE(rec["missing"].empty()) << rec.dump();
}

TEST_F(ReportCli, UnfinishedRunIsMarkedNotHidden) {
  const fs::path run = dir_ / "unfinished_run";
  fs::copy(dir_ / "refined_run", run, fs::copy_options::recursive);
  fs::remove(run / "refined.glb");
  const fs::path rep = dir_ / "report_unfinished";
  const auto r = run_cli("report " + q(run) + " -o " + q(rep));
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string html = read_text(rep / "index.html");
  EXPECT_NE(html.find("id=\"missing\""), std::string::npos);
  EXPECT_NE(html.find("the refine has not finished (2 view(s) done"), std::string::npos);
  EXPECT_NE(html.find("data-model=\"refined\" data-label=\"refined\" data-missing="),
            std::string::npos);
  EXPECT_FALSE(fs::exists(rep / "models" / "refined.js"));
  EXPECT_TRUE(fs::exists(rep / "models" / "degraded.js"));
  const nlohmann::json rec = nlohmann::json::parse(read_text(rep / "report.json"));
  ASSERT_EQ(rec["missing"].size(), 3u) << rec.dump();  // refined, original, metrics
  EXPECT_NE(r.out.find("not shown: refined model: the refine has not finished"), std::string::npos)
      << r.out;
}

TEST_F(ReportCli, BadInputIsRefusedAndLeavesNoHalfWrittenReport) {
  const fs::path rep = dir_ / "report_bad";
  // Not one of the three kinds.
  fs::create_directories(dir_ / "other");
  std::ofstream(dir_ / "other" / "notes.txt") << "hello";
  auto r = run_cli("report " + q(dir_ / "other") + " -o " + q(rep));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("is none of what report reads"), std::string::npos) << r.out;
  r = run_cli("report " + q(dir_ / "nope") + " -o " + q(rep));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("does not exist"), std::string::npos) << r.out;
  // A run that has not finished any view.
  fs::create_directories(dir_ / "empty_run");
  fs::copy_file(dir_ / "refined_run" / "run.json", dir_ / "empty_run" / "run.json");
  r = run_cli("report " + q(dir_ / "empty_run") + " -o " + q(rep));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("has not finished any view yet"), std::string::npos) << r.out;
  // The output over its input, and over a folder that is not a report.
  r = run_cli("report " + q(dir_ / "refined_run") + " -o " + q(dir_));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("contains it"), std::string::npos) << r.out;
  r = run_cli("report " + q(dir_ / "refined_run") + " -o " + q(dir_ / "other"));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("is not an earlier report"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(dir_ / "other" / "notes.txt"));
  // A model that fails to load half-way through: nothing is left.
  std::ofstream(dir_ / "broken.glb") << "glTF but not really";
  r = run_cli("report " + q(dir_ / "refined_run") + " --original " + q(dir_ / "broken.glb") +
              " -o " + q(rep));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("broken.glb"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(rep));
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().filename().string().find("report_bad"), std::string::npos) << e.path();
  }
}

TEST(ReportBenchmark, IndexLinksAPagePerAssetAndVariant) {
  const fs::path d = testing_fixture::fresh_dir("e3d_report_cli", "benchmark");
  fs::create_directories(d / "assets");
  fs::copy_file(kBox, d / "assets" / "BoxTextured.glb");
  auto r = run_cli("benchmark " + q(d / "assets") + " -o " + q(d / "bench") +
                   " --variants texture-only --resolution 64 --max-views 1"
                   " --set views.candidates=20 --set views.scoring_resolution=64"
                   " --set sampler.steps=4 --set fusion.points=20000 --set fusion.octree_depth=5"
                   " --set export.faces=1000 --set export.resolution=128 --views 2"
                   " --eval-resolution 64 --samples 2000");
  ASSERT_EQ(r.code, 0) << r.out;
  r = run_cli("report " + q(d / "bench") + " -o " + q(d / "report"));
  ASSERT_EQ(r.code, 0) << r.out;
  const std::string index = read_text(d / "report" / "index.html");
  const std::string page = "assets/BoxTextured/texture-only/index.html";
  EXPECT_NE(index.find("href=\"" + page + "\""), std::string::npos) << index;
  ASSERT_TRUE(fs::exists(d / "report" / page));
  const nlohmann::json b = nlohmann::json::parse(read_text(d / "bench" / "benchmark.json"));
  // Summary cells hold the means of benchmark.json, rows the per-asset values.
  int checked = 0;
  for (const nlohmann::json& a : b["summary"]) {
    for (const auto& [key, v] : a["mean"].items()) {
      const std::string tag = "data-model=\"" + a["model"].get<std::string>() + "\" data-key=\"" +
                              key + "\" data-value=\"" + (v.is_null() ? "null" : v.dump()) + "\"";
      EXPECT_NE(index.find(tag), std::string::npos) << tag;
      ++checked;
    }
  }
  EXPECT_GE(checked, 10);
  for (const nlohmann::json& row : b["rows"]) {
    const std::string tag = "data-asset=\"BoxTextured\" data-model=\"" +
                            row["model"].get<std::string>() + "\" data-key=\"psnr\"";
    if (row["metrics"].contains("psnr")) {
      EXPECT_NE(index.find(tag), std::string::npos) << tag;
    }
  }
  const std::string variant = read_text(d / "report" / page);
  EXPECT_NE(variant.find("../../../viewer.js"), std::string::npos);
  EXPECT_NE(variant.find("../models/lq.js"), std::string::npos);
  EXPECT_NE(variant.find("../models/hq.js"), std::string::npos);
  EXPECT_NE(variant.find("models/refined.js"), std::string::npos);
  EXPECT_TRUE(fs::exists(d / "report" / "assets" / "BoxTextured" / "models" / "hq.js"));
  EXPECT_EQ(count(variant, "<div class=\"strip\">"), 1u);
  fs::remove_all(d);
}

TEST(UnknownCommand, NamesItSuggestsTheClosestAndListsThem) {
  auto r = run_cli("repor DIR -o X");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("unknown command 'repor'; did you mean 'report'?"), std::string::npos)
      << r.out;
  for (const char* c : {"info", "refine", "eval", "benchmark", "unwrap", "report"}) {
    EXPECT_NE(r.out.find(std::string(" ") + c), std::string::npos) << c << ": " << r.out;
  }
  r = run_cli("-v unwarp x");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("did you mean 'unwrap'?"), std::string::npos) << r.out;
  r = run_cli("ref");  // a prefix
  EXPECT_NE(r.out.find("did you mean 'refine'?"), std::string::npos) << r.out;
  EXPECT_EQ(run_cli("--version").code, 0);
}

}  // namespace
