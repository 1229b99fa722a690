// `elevate3d benchmark` as a library (pipeline/benchmark.hpp): variants, asset discovery,
// aggregation, and a whole run on two tiny assets at 64 px, its rerun (which must skip every
// step) and a resumed variant, and a broken asset listed as failed while the others complete.
#include "pipeline/benchmark.hpp"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "../temp_dir.hpp"
#include "core/error.hpp"
#include "eval/degrade.hpp"
#include "io/mesh_io.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

const fs::path kBox = fs::path(E3D_TEST_DATA_DIR) / "BoxTextured" / "BoxTextured.glb";
const fs::path kSpot = fs::path(E3D_EXAMPLES_DIR) / "spot" / "spot.obj";

fs::path fresh_dir(const std::string& name) {
  return testing_fixture::fresh_dir("e3d_benchmark", name);
}

void touch(const fs::path& p) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << "x";
}

// A truncated copy of a valid GLB: the reader must refuse it.
void write_truncated(const fs::path& from, const fs::path& to, std::size_t bytes) {
  std::ifstream in(from, std::ios::binary);
  std::string data(bytes, '\0');
  in.read(data.data(), static_cast<std::streamsize>(bytes));
  std::ofstream(to, std::ios::binary).write(data.data(), in.gcount());
}

// The smallest settings that run every stage: 64 px, one view, coarse fusion and export, and a
// 2-view evaluation at 64² with few surface samples.
BenchmarkOptions tiny_options(const std::string& variants) {
  BenchmarkOptions o;
  RefineConfig& c = o.config;
  c.run.resolution = 64;
  c.run.max_views = 1;
  c.views.planner.pool_size = 20;
  c.views.planner.scoring_resolution = 64;
  c.sampler.steps = 4;
  c.fusion.poisson.sample_points = 20'000;
  c.fusion.poisson.octree_depth = 5;
  c.output.options.export_faces = 1000;
  c.output.options.atlas.resolution = c.output.options.bake.resolution = 128;
  o.eval.views = 2;
  o.eval.resolution = 64;
  o.eval.surface_samples = 2000;
  o.variants = parse_variants(variants);
  return o;
}

double metric(const BenchmarkResult& r, const std::string& asset, const std::string& model,
              const std::string& key) {
  for (const BenchmarkRow& row : r.rows) {
    if (row.asset == asset && row.model == model) {
      const auto it = row.metrics.find(key);
      return it == row.metrics.end() ? std::nan("") : it->second;
    }
  }
  ADD_FAILURE() << "no row " << asset << " / " << model;
  return std::nan("");
}

std::map<std::string, fs::file_time_type> mtimes(const fs::path& dir) {
  std::map<std::string, fs::file_time_type> m;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) m[e.path().string()] = e.last_write_time();
  }
  return m;
}

TEST(BenchmarkVariants, DefaultNamesMapToTheirOverrides) {
  const std::vector<BenchmarkVariant> all =
      parse_variants("full,texture-only,geometry-only,sdedit-0.4,sdedit-0.8,nc-sdedit");
  ASSERT_EQ(all.size(), default_variant_names().size());
  for (std::size_t i = 0; i < all.size(); ++i) EXPECT_EQ(all[i].name, default_variant_names()[i]);

  const RefineConfig base;
  EXPECT_EQ(config_to_yaml(variant_config(base, all[0])), config_to_yaml(base));
  EXPECT_TRUE(variant_config(base, all[1]).run.texture_only);
  EXPECT_FALSE(variant_config(base, all[1]).run.geometry_only);
  EXPECT_TRUE(variant_config(base, all[2]).run.geometry_only);
  const RefineConfig sd4 = variant_config(base, all[3]);
  EXPECT_EQ(sd4.run.method, "sdedit");
  ASSERT_TRUE(sd4.sampler.strength.has_value());
  EXPECT_DOUBLE_EQ(*sd4.sampler.strength, 0.4);
  EXPECT_DOUBLE_EQ(*variant_config(base, all[4]).sampler.strength, 0.8);
  const RefineConfig nc = variant_config(base, all[5]);
  EXPECT_EQ(nc.run.method, "nc-sdedit");
  EXPECT_FALSE(nc.sampler.strength.has_value());  // the backend's default, as for full
  // Any strength in (0, 1]; spaces around names are ignored.
  const auto custom = parse_variants(" sdedit-0.6 , full");
  ASSERT_EQ(custom.size(), 2u);
  EXPECT_DOUBLE_EQ(*variant_config(base, custom[0]).sampler.strength, 0.6);
}

// The loop's instruments (issue 15): identity against the LQ, the reference variants with the
// asset's HQ as run.reference.
TEST(BenchmarkVariants, InstrumentsMapToTheirBackends) {
  const RefineConfig base;
  const auto v = parse_variants("identity,reference-texture,reference-geometry,reference-full");
  ASSERT_EQ(v.size(), 4u);
  EXPECT_TRUE(v[0].against_lq);
  EXPECT_EQ(variant_config(base, v[0]).run.backend, "identity");
  const fs::path hq = "/data/assets/spot/spot.obj";
  for (std::size_t i = 1; i < 4; ++i) {
    EXPECT_FALSE(v[i].against_lq) << v[i].name;
    const RefineConfig c = variant_config(base, v[i], hq);
    EXPECT_EQ(c.run.backend, "reference") << v[i].name;
    EXPECT_EQ(c.run.reference, hq.string()) << v[i].name;
  }
  EXPECT_TRUE(variant_config(base, v[1], hq).run.texture_only);
  EXPECT_TRUE(variant_config(base, v[2], hq).run.geometry_only);
  const RefineConfig full = variant_config(base, v[3], hq);
  EXPECT_FALSE(full.run.texture_only || full.run.geometry_only);
}

// Gap-closed columns from hand-computed rows: per asset from its own LQ row; none for LQ, HQ,
// rows against LQ, or an asset without an LQ row; NaN where LQ already equals HQ.
TEST(BenchmarkAggregate, GapClosedColumnsFromTheAssetsLqRow) {
  const double mse = std::pow(10.0, -2.0);  // PSNR 20 dB
  std::vector<BenchmarkRow> rows{
      {"a", "LQ", {{"texture_mse", mse}, {"chamfer_l2", 8e-6}, {"normal_angle_deg", 10.0}}},
      {"a", "full", {{"texture_mse", mse / 4}, {"chamfer_l2", 1.2e-5}, {"normal_angle_deg", 5.0}}},
      {"a", "identity", {{"texture_mse", 0.0}, {"chamfer_l2", 0.0}}, "LQ"},
      {"b", "LQ", {{"texture_mse", 0.0}, {"chamfer_l2", 4e-6}, {"normal_angle_deg", 2.0}}},
      {"b", "full", {{"texture_mse", 0.001}, {"chamfer_l2", 1e-6}, {"normal_angle_deg", 2.0}}},
      {"c", "full", {{"texture_mse", 0.5}}},
  };
  add_gap_closed(rows);
  EXPECT_DOUBLE_EQ(rows[1].metrics.at("closed_texture_mse"), 0.75);
  EXPECT_DOUBLE_EQ(rows[1].metrics.at("closed_chamfer_l2"), -0.5);  // worse than LQ
  EXPECT_DOUBLE_EQ(rows[1].metrics.at("closed_normal_angle"), 0.5);
  EXPECT_EQ(rows[0].metrics.count("closed_texture_mse"), 0u);         // LQ itself
  EXPECT_EQ(rows[2].metrics.count("closed_texture_mse"), 0u);         // against LQ
  EXPECT_TRUE(std::isnan(rows[4].metrics.at("closed_texture_mse")));  // LQ = HQ: undefined
  EXPECT_DOUBLE_EQ(rows[4].metrics.at("closed_chamfer_l2"), 0.75);
  EXPECT_DOUBLE_EQ(rows[4].metrics.at("closed_normal_angle"), 0.0);
  EXPECT_EQ(rows[5].metrics.count("closed_texture_mse"), 0u);  // no LQ row for asset c
  BenchmarkResult r;
  r.models = {"LQ", "full", "identity"};
  r.variants = {benchmark_variant("full"), benchmark_variant("identity")};
  r.rows = rows;
  r.summary = aggregate_rows(rows, r.models);
  const std::string md = benchmark_markdown(r);
  EXPECT_NE(md.find("MSE closed ↑"), std::string::npos) << md;
  EXPECT_NE(md.find("| identity (vs LQ) |"), std::string::npos) << md;
  EXPECT_NE(md.find("| a | identity (vs LQ) |"), std::string::npos) << md;
}

TEST(BenchmarkVariants, BadNamesAreRefusedWithTheValidOnes) {
  try {
    (void)parse_variants("full,hfs-only");
    FAIL() << "unknown variant accepted";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("'hfs-only'"), std::string::npos) << msg;
    for (const std::string& n : default_variant_names()) {
      EXPECT_NE(msg.find(n), std::string::npos) << msg;
    }
  }
  EXPECT_THROW((void)parse_variants("full,full"), InputError);
  EXPECT_THROW((void)parse_variants(" , "), InputError);
  EXPECT_THROW((void)parse_variants("sdedit-1.5"), InputError);
  EXPECT_THROW((void)parse_variants("sdedit-0"), InputError);
  EXPECT_THROW((void)parse_variants("sdedit-abc"), InputError);
  // A variant that contradicts the base settings fails before any work, naming the variant.
  RefineConfig base;
  base.run.texture_only = true;
  try {
    (void)variant_config(base, benchmark_variant("geometry-only"));
    FAIL() << "texture_only + geometry_only accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("geometry-only"), std::string::npos) << e.what();
  }
}

TEST(BenchmarkAssets, FindsModelsOneLevelDeepWithUniqueNames) {
  const fs::path d = fresh_dir("assets");
  touch(d / "cow.obj");
  touch(d / "notes.txt");
  touch(d / "truck" / "truck.GLB");
  touch(d / "truck" / "truck_texture.png");
  touch(d / "a" / "cow.ply");                  // the stem "cow" twice: folder added
  touch(d / "a" / "deeper" / "too_deep.obj");  // two levels: not an asset
  touch(d / "out" / "assets" / "x" / "lq.glb");
  touch(d / "b" / "m.gltf");
  touch(d / "b" / "m.glb");  // folder and stem twice: extension added
  const std::vector<BenchmarkAsset> assets = find_benchmark_assets(d, d / "out");
  std::map<std::string, fs::path> by_name;
  for (const BenchmarkAsset& a : assets) by_name[a.name] = a.path;
  EXPECT_EQ(assets.size(), 5u);
  EXPECT_EQ(by_name.size(), 5u);  // unique
  EXPECT_EQ(by_name["a-cow"], d / "a" / "cow.ply");
  EXPECT_EQ(by_name["cow"], d / "cow.obj");
  EXPECT_EQ(by_name["truck"], d / "truck" / "truck.GLB");
  EXPECT_EQ(by_name["b-m-glb"], d / "b" / "m.glb");
  EXPECT_EQ(by_name["b-m-gltf"], d / "b" / "m.gltf");
  // Without the exclusion the output folder's own files would be found (two levels down there:
  // still not), and a model directly in it would be.
  touch(d / "out" / "stray.obj");
  EXPECT_EQ(find_benchmark_assets(d, d / "out").size(), 5u);
  EXPECT_EQ(find_benchmark_assets(d).size(), 6u);

  EXPECT_THROW((void)find_benchmark_assets(d / "missing"), InputError);
  EXPECT_THROW((void)find_benchmark_assets(d / "cow.obj"), InputError);
  const fs::path empty = fresh_dir("empty");
  touch(empty / "readme.txt");
  try {
    (void)find_benchmark_assets(empty);
    FAIL() << "a folder without models accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(".obj"), std::string::npos) << e.what();
  }
  fs::remove_all(d);
  fs::remove_all(empty);
}

TEST(BenchmarkAggregate, MeanAndSampleStdOverAssets) {
  const double nan = std::nan("");
  const std::vector<BenchmarkRow> rows{
      {"a", "full", {{"psnr", 20.0}, {"ssim", 0.5}, {"seconds", 10.0}}},
      {"b", "full", {{"psnr", 22.0}, {"ssim", nan}, {"seconds", 30.0}}},
      {"c", "full", {{"psnr", 24.0}, {"ssim", 0.7}, {"seconds", 20.0}}},
      {"a", "LQ", {{"psnr", 30.0}}},
  };
  const auto agg = aggregate_rows(rows, {"LQ", "full", "nc-sdedit"});
  ASSERT_EQ(agg.size(), 3u);
  EXPECT_EQ(agg[1].count, 3);
  EXPECT_DOUBLE_EQ(agg[1].mean.at("psnr"), 22.0);
  EXPECT_DOUBLE_EQ(agg[1].stddev.at("psnr"), 2.0);  // sample std of 20, 22, 24
  EXPECT_DOUBLE_EQ(agg[1].mean.at("ssim"), 0.6);    // NaN left out
  EXPECT_NEAR(agg[1].stddev.at("ssim"), std::sqrt(0.02), 1e-12);
  EXPECT_DOUBLE_EQ(agg[1].mean.at("seconds"), 20.0);
  EXPECT_EQ(agg[0].count, 1);
  EXPECT_DOUBLE_EQ(agg[0].mean.at("psnr"), 30.0);
  EXPECT_TRUE(std::isnan(agg[0].stddev.at("psnr")));  // one asset: no spread
  EXPECT_EQ(agg[2].count, 0);

  BenchmarkResult r;
  r.models = {"LQ", "full", "nc-sdedit"};
  r.rows = rows;
  r.summary = agg;
  const std::string md = benchmark_markdown(r);
  EXPECT_NE(md.find("| full | 3 | 22.00 ± 2.00 | 0.6000 ± 0.1414 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| LQ | 1 | 30.00 | –"), std::string::npos) << md;
  const nlohmann::json j = nlohmann::json::parse(benchmark_json(r));
  EXPECT_TRUE(j["summary"][0]["std"]["psnr"].is_null());
  EXPECT_DOUBLE_EQ(j["summary"][1]["std"]["psnr"].get<double>(), 2.0);
}

TEST(Benchmark, TwoTinyAssetsThenARerunSkipsEverything) {
  const fs::path assets = fresh_dir("run_assets");
  fs::copy_file(kBox, assets / "BoxTextured.glb");
  // A small spot: a quarter of its faces, texture untouched (the benchmark degrades it again).
  DegradeOptions small;
  small.face_fraction = 0.25;
  small.blur_sigma = 0.0;
  fs::create_directories(assets / "spot");
  write_mesh(assets / "spot" / "spot_small.glb", degrade(read_mesh(kSpot), small));
  const fs::path out = assets / "out";  // inside the assets folder: must not be scanned

  const BenchmarkOptions options = tiny_options("full,texture-only");
  std::vector<std::string> log;
  BenchmarkCallbacks cb;
  cb.log = [&](const std::string& line) { log.push_back(line); };
  std::vector<BenchmarkProgress> progress;
  cb.progress = [&](const BenchmarkProgress& p) { progress.push_back(p); };
  const BenchmarkResult r1 = run_benchmark(assets, out, options, cb);
  for (const BenchmarkFailure& f : r1.failures) ADD_FAILURE() << f.asset << ": " << f.message;
  // Progress: per asset degrade, each variant's refine (and its views), evaluate, done; the
  // fraction never goes back and counts 2 + 4 × 2 units per asset.
  ASSERT_GE(progress.size(), 10u);
  for (std::size_t i = 1; i < progress.size(); ++i) {
    EXPECT_GE(progress[i].fraction, progress[i - 1].fraction) << i << " " << progress[i].stage;
  }
  EXPECT_EQ(progress.front().stage, "degrade");
  EXPECT_EQ(progress.front().fraction, 0.0);
  EXPECT_EQ(progress.back().stage, "done");
  EXPECT_DOUBLE_EQ(progress.back().fraction, 1.0);
  EXPECT_EQ(progress.back().asset, 1);
  EXPECT_EQ(progress.back().assets, 2);
  int second_refines = 0, views_done = 0;
  for (const BenchmarkProgress& p : progress) {
    if (p.asset == 1 && p.stage == "degrade") {
      EXPECT_DOUBLE_EQ(p.fraction, 0.5);
    }
    if (p.stage == "refine" && p.variant == 1) {
      ++second_refines;
      EXPECT_EQ(p.variant_name, "texture-only");
      EXPECT_DOUBLE_EQ(p.fraction, p.asset * 0.5 + 0.5 * 5.0 / 10.0);
    }
    if (p.stage.rfind("refine: view ", 0) == 0) ++views_done;
  }
  EXPECT_EQ(second_refines, 2);
  EXPECT_GE(views_done, 4);  // at least one view per refine
  ASSERT_EQ(r1.assets.size(), 2u);
  EXPECT_EQ(r1.work.degraded, 2);
  EXPECT_EQ(r1.work.refined, 4);
  EXPECT_EQ(r1.work.evaluated, 6);  // LQ and two variants per asset
  EXPECT_EQ(r1.work.refine_skipped + r1.work.degrade_skipped + r1.work.evaluate_skipped, 0);
  ASSERT_EQ(r1.rows.size(), 8u);  // LQ, full, texture-only, HQ per asset

  for (const std::string a : {"BoxTextured", "spot_small"}) {
    const fs::path ad = out / "assets" / a;
    EXPECT_TRUE(fs::exists(ad / "lq.glb")) << a;
    EXPECT_TRUE(fs::exists(ad / "LQ" / "metrics.json")) << a;
    for (const std::string v : {"full", "texture-only"}) {
      EXPECT_TRUE(fs::exists(ad / v / "run" / "refined.glb")) << a << v;
      EXPECT_TRUE(fs::exists(ad / v / "metrics.json")) << a << v;
      EXPECT_TRUE(fs::exists(ad / v / "refine.json")) << a << v;
      EXPECT_TRUE(fs::exists(ad / v / "eval" / "metrics.md")) << a << v;
      EXPECT_GT(metric(r1, a, v, "seconds"), 0.0) << a << v;
    }
    // Texture-only keeps the LQ's positions and faces, so the geometry metrics (same seeded
    // samples of the same surface) are the LQ's.
    EXPECT_NEAR(metric(r1, a, "texture-only", "chamfer_l2"), metric(r1, a, "LQ", "chamfer_l2"),
                1e-9 + 1e-6 * metric(r1, a, "LQ", "chamfer_l2"));
    // (The box's flat faces may stay flat: its tiny views, colour-fixed, ask for no relief.)
    if (a == "spot_small") {
      EXPECT_NE(metric(r1, a, "full", "chamfer_l2"), metric(r1, a, "LQ", "chamfer_l2"));
    }
    // The degraded copy is worse than the original and measurably so.
    const double psnr = metric(r1, a, "LQ", "psnr");
    EXPECT_GT(psnr, 10.0) << a;
    EXPECT_LT(psnr, 99.0) << a;
    if (a == "BoxTextured") {
      // 12 faces cannot be simplified (degrade keeps them): the LQ's surface is the HQ's.
      EXPECT_NEAR(metric(r1, a, "LQ", "chamfer_l2"), 0.0, 1e-12);
      EXPECT_DOUBLE_EQ(metric(r1, a, "LQ", "fscore"), 1.0);
    } else {
      EXPECT_GT(metric(r1, a, "LQ", "chamfer_l2"), 0.0) << a;
      EXPECT_LT(metric(r1, a, "LQ", "fscore"), 1.0) << a;
    }
    EXPECT_TRUE(std::isfinite(metric(r1, a, "HQ", "brisque"))) << a;
  }
  // The summary is the mean of the per-asset rows.
  ASSERT_EQ(r1.summary.size(), 4u);
  const BenchmarkAggregate& full = r1.summary[1];
  EXPECT_EQ(full.model, "full");
  EXPECT_EQ(full.count, 2);
  EXPECT_NEAR(
      full.mean.at("psnr"),
      0.5 * (metric(r1, "BoxTextured", "full", "psnr") + metric(r1, "spot_small", "full", "psnr")),
      1e-9);

  // The tables, Markdown and JSON.
  std::ifstream md_in(out / "benchmark.md");
  const std::string md((std::istreambuf_iterator<char>(md_in)), std::istreambuf_iterator<char>());
  EXPECT_NE(md.find("| texture-only | 2 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| spot_small | full |"), std::string::npos) << md;
  EXPECT_NE(md.find("±"), std::string::npos) << md;
  std::ifstream json_in(out / "benchmark.json");
  const nlohmann::json j = nlohmann::json::parse(json_in);
  EXPECT_EQ(j["rows"].size(), 8u);
  EXPECT_EQ(j["summary"][1]["count"].get<int>(), 2);
  EXPECT_TRUE(j["failures"].empty());

  // Rerun: nothing is redone and no per-asset file is rewritten: each asset's completion record
  // (pipeline/batch.hpp) matches its input and settings.
  const auto before = mtimes(out / "assets");
  log.clear();
  const BenchmarkResult r2 = run_benchmark(assets, out, options, cb);
  EXPECT_TRUE(r2.failures.empty());
  EXPECT_EQ(r2.work.degraded + r2.work.refined + r2.work.evaluated, 0);
  EXPECT_EQ(r2.work.objects_skipped, 2);
  EXPECT_EQ(r2.work.degrade_skipped, 2);
  EXPECT_EQ(r2.work.evaluate_skipped, 6);
  EXPECT_EQ(mtimes(out / "assets"), before);
  int skipped_lines = 0;
  for (const std::string& line : log) skipped_lines += line.find("skipped") != std::string::npos;
  EXPECT_EQ(skipped_lines, 2);  // one per asset: "done, skipped"
  ASSERT_EQ(r2.rows.size(), r1.rows.size());
  for (std::size_t i = 0; i < r1.rows.size(); ++i) {
    EXPECT_EQ(r2.rows[i].model, r1.rows[i].model);
    for (const auto& [k, v] : r1.rows[i].metrics) {
      if (std::isfinite(v)) {
        EXPECT_DOUBLE_EQ(r2.rows[i].metrics.at(k), v) << k;
      }
    }
  }

  // A variant whose refine was interrupted before refined.glb (and hence before its metrics) is
  // redone (its asset is not done: an output is missing; the other steps are kept by their
  // fingerprints) and gives the same numbers; other evaluation settings redo only the
  // evaluations.
  const fs::path tex = out / "assets" / "BoxTextured" / "texture-only";
  fs::remove(tex / "run" / "refined.glb");
  fs::remove(tex / "metrics.json");
  log.clear();
  const BenchmarkResult r3 = run_benchmark(assets, out, options, cb);
  EXPECT_TRUE(r3.failures.empty());
  // The run directory is resumed (refine_mesh's resume), not refused and started over.
  int resumed = 0, refused = 0;
  for (const std::string& line : log) {
    resumed += line.find("texture-only: resuming") != std::string::npos;
    refused += line.find("cannot resume") != std::string::npos;
  }
  EXPECT_EQ(resumed, 1);
  EXPECT_EQ(refused, 0);
  EXPECT_EQ(r3.work.refined, 1);
  EXPECT_EQ(r3.work.evaluated, 1);
  EXPECT_NEAR(metric(r3, "BoxTextured", "texture-only", "psnr"),
              metric(r1, "BoxTextured", "texture-only", "psnr"), 1e-6);
  // With refining off, a variant not refined yet is left out and listed, not failed.
  BenchmarkOptions no_refine = options;
  no_refine.variants = parse_variants("full,texture-only,nc-sdedit");
  no_refine.refine_missing = false;
  const BenchmarkResult r5 = run_benchmark(assets, out, no_refine, cb);
  EXPECT_TRUE(r5.failures.empty());
  EXPECT_EQ(r5.work.refined + r5.work.evaluated, 0);
  EXPECT_EQ(r5.not_run,
            (std::vector<std::string>{"BoxTextured / nc-sdedit", "spot_small / nc-sdedit"}));
  EXPECT_EQ(r5.rows.size(), 8u);
  EXPECT_FALSE(fs::exists(out / "assets" / "spot_small" / "nc-sdedit"));
  BenchmarkOptions other = options;
  other.eval.views = 3;
  other.write_eval_reports = false;
  const BenchmarkResult r4 = run_benchmark(assets, out, other, cb);
  EXPECT_TRUE(r4.failures.empty());
  EXPECT_EQ(r4.work.refined, 0);
  EXPECT_EQ(r4.work.evaluated, 6);
  fs::remove_all(assets);
}

TEST(Benchmark, BrokenAssetIsListedAndTheOthersComplete) {
  const fs::path assets = fresh_dir("broken_assets");
  fs::copy_file(kBox, assets / "BoxTextured.glb");
  write_truncated(kBox, assets / "broken.glb", fs::file_size(kBox) / 2);
  const fs::path out = fresh_dir("broken_out");
  const BenchmarkResult r = run_benchmark(assets, out, tiny_options("texture-only"));
  ASSERT_EQ(r.assets.size(), 2u);
  ASSERT_EQ(r.failures.size(), 1u);
  EXPECT_EQ(r.failures[0].asset, "broken");
  EXPECT_EQ(r.failures[0].stage, "load");
  EXPECT_NE(r.failures[0].message.find("broken.glb"), std::string::npos) << r.failures[0].message;
  EXPECT_TRUE(std::isfinite(metric(r, "BoxTextured", "texture-only", "psnr")));
  EXPECT_EQ(r.summary[1].count, 1);
  std::ifstream md_in(out / "benchmark.md");
  const std::string md((std::istreambuf_iterator<char>(md_in)), std::istreambuf_iterator<char>());
  EXPECT_NE(md.find("- broken (load):"), std::string::npos) << md;
  // Bad settings fail before any work.
  BenchmarkOptions bad = tiny_options("texture-only");
  bad.eval.views = 0;
  EXPECT_THROW((void)run_benchmark(assets, fresh_dir("bad_out"), bad), InputError);
  fs::remove_all(assets);
  fs::remove_all(out);
  fs::remove_all(fresh_dir("bad_out"));
}

}  // namespace
}  // namespace e3d
