#include "pipeline/config.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "core/error.hpp"
#include "models/builtin_prior.hpp"

namespace e3d {
namespace {

std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

bool message_contains(const std::function<void()>& f, const std::string& needle) {
  try {
    f();
  } catch (const InputError& e) {
    return std::string(e.what()).find(needle) != std::string::npos;
  }
  return false;
}

TEST(Config, DefaultsAreDesignValues) {
  const RefineConfig c;
  EXPECT_EQ(config_value(c, "views.tau"), "0.5");
  EXPECT_EQ(config_value(c, "geometry.lambda1"), "0.008");
  EXPECT_EQ(config_value(c, "geometry.lambda2"), "0.1");
  EXPECT_EQ(config_value(c, "fusion.octree_depth"), "9");
  EXPECT_EQ(config_value(c, "fusion.points"), "1000000");
  EXPECT_EQ(config_value(c, "export.faces"), "100000");
  EXPECT_EQ(config_value(c, "texture.unrefined_weight"), "1e-08");
  EXPECT_EQ(config_value(c, "sampler.strength"), "backend");
  EXPECT_EQ(config_value(c, "run.resolution"), "512");
  // The builtin.* keys start at the built-in backend's own patch options
  // (models/builtin_prior.hpp).
  const PatchPriorOptions builtin = builtin_patch_defaults();
  EXPECT_EQ(builtin.aggregation, PatchAggregation::tent);
  EXPECT_EQ(config_value(c, "builtin.patch_aggregation"), "tent");
  EXPECT_EQ(config_value(c, "builtin.patch_stride"), std::to_string(builtin.stride));
}

TEST(Config, KeysAreUniqueAndDocumented) {
  std::set<std::string> seen;
  for (const auto& k : config_keys()) {
    EXPECT_TRUE(seen.insert(k.key).second) << k.key;
    EXPECT_NE(k.key.find('.'), std::string::npos) << k.key;
    EXPECT_FALSE(k.doc.empty()) << k.key;
  }
  EXPECT_GT(seen.size(), 50u);
}

// configs/default.yaml is the generated text; regenerate it from the .expected file this test
// writes when they differ.
TEST(Config, RepositoryDefaultFileIsCurrent) {
  const std::string expected = default_config_yaml();
  const std::string actual = read_text(std::filesystem::path(E3D_CONFIGS_DIR) / "default.yaml");
  if (actual != expected) {
    const auto out = std::filesystem::path(E3D_BINARY_DIR) / "default.yaml.expected";
    std::ofstream(out, std::ios::binary) << expected;
    ADD_FAILURE() << "configs/default.yaml is out of date: cp " << out << " configs/default.yaml";
  }
}

// The file read back equals the built-in defaults key for key, and the defaults are the stages'
// own (the config holds their option structs): a few keys checked against a default-constructed
// stage struct, so that a default changed in one place shows in the other.
TEST(Config, RepositoryDefaultFileEqualsTheStagesDefaultsKeyForKey) {
  const RefineConfig file =
      parse_config_yaml(read_text(std::filesystem::path(E3D_CONFIGS_DIR) / "default.yaml"));
  const RefineConfig defaults;
  for (const ConfigKey& k : config_keys()) {
    EXPECT_EQ(config_value(file, k.key), config_value(defaults, k.key)) << k.key;
    EXPECT_EQ(k.doc.find('\n'), std::string::npos) << k.key << ": one line";
  }
  EXPECT_EQ(config_value(defaults, "fusion.min_cosine"), "0.35");
  EXPECT_EQ(defaults.fusion.displacement.min_cosine, DisplacementOptions{}.min_cosine);
  EXPECT_EQ(config_value(defaults, "geometry.lambda1"), "0.008");
  EXPECT_EQ(defaults.geometry.bini.lambda1, BiniOptions{}.lambda1);
  EXPECT_EQ(config_value(defaults, "views.candidates"), std::to_string(PlannerOptions{}.pool_size));
  EXPECT_EQ(config_value(defaults, "export.resolution"), "4096");
  // export.resolution is the atlas's and the bake's size together.
  RefineConfig c;
  set_config_value(c, "export.resolution", "512");
  EXPECT_EQ(c.output.options.atlas.resolution, 512);
  EXPECT_EQ(c.output.options.bake.resolution, 512);
  // The help text lists every key with its description.
  const std::string help = config_keys_help();
  for (const ConfigKey& k : config_keys()) {
    EXPECT_NE(help.find("  " + k.key + " = "), std::string::npos) << k.key;
    EXPECT_NE(help.find(k.doc), std::string::npos) << k.key;
  }
}

TEST(Config, YamlRoundTripKeepsEveryValue) {
  RefineConfig c;
  apply_override(c, "views.tau=0.35");
  apply_override(c, "run.prompt=a \"red\" cow: spotted");
  apply_override(c, "sampler.strength=0.7");
  apply_override(c, "run.seed=18446744073709551");
  apply_override(c, "geometry.blend=rnm");
  apply_override(c, "run.depth_prior=no");
  const RefineConfig back = parse_config_yaml(config_to_yaml(c));
  for (const auto& k : config_keys()) {
    EXPECT_EQ(config_value(back, k.key), config_value(c, k.key)) << k.key;
  }
  EXPECT_DOUBLE_EQ(back.views.planner.mask.tau, 0.35);
  EXPECT_EQ(back.run.prompt, "a \"red\" cow: spotted");
  ASSERT_TRUE(back.sampler.strength.has_value());
  EXPECT_DOUBLE_EQ(*back.sampler.strength, 0.7);
  EXPECT_FALSE(back.run.depth_prior);
  EXPECT_EQ(back.geometry.blend.method, NormalBlendMethod::kRnm);
}

// Found by the config fuzzer (tests/fuzz_corpus/config/crash-*): a double-quoted YAML string
// over several lines holds line breaks, which config_to_yaml wrote raw, so that reading the
// written file folded them into spaces and a resumed run's config no longer matched its
// config.yaml. Control characters are now escaped.
TEST(Config, StringsWithControlCharactersReadBackUnchanged) {
  RefineConfig c = parse_config_yaml("run:\n  prompt: \"two\n\n  lines\\tand a tab\"\n");
  EXPECT_EQ(c.run.prompt, "two\nlines\tand a tab");
  c.remote.token_env = std::string("a\rb\x01c\x7f\\\"d\n", 11);
  const std::string yaml = config_to_yaml(c);
  const RefineConfig back = parse_config_yaml(yaml);
  EXPECT_EQ(back.run.prompt, c.run.prompt);
  EXPECT_EQ(back.remote.token_env, c.remote.token_env);
  EXPECT_EQ(config_to_yaml(back), yaml);
}

// Found by fuzz_config: a complex key ("? resolution: 118", a map as a key) threw yaml-cpp's
// bad conversion out of the parser, which the CLI reports as an internal error (exit 2).
TEST(Config, ComplexKeysAreInputErrors) {
  for (const char* yaml : {"run:\n  seed: 7\n? resolution: 118\n", "? [a, b]\n: {seed: 1}\n",
                           "run:\n  ? {a: 1}\n  : 2\n"}) {
    try {
      [[maybe_unused]] const RefineConfig c = parse_config_yaml(yaml);
      ADD_FAILURE() << "accepted " << yaml;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("plain names"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("line "), std::string::npos) << e.what();
    }
  }
}

TEST(Config, PartialFileKeepsOtherValues) {
  const RefineConfig c = parse_config_yaml("views:\n  tau: 0.25\nfusion:\n  octree_depth: 8\n");
  EXPECT_DOUBLE_EQ(c.views.planner.mask.tau, 0.25);
  EXPECT_EQ(c.fusion.poisson.octree_depth, 8);
  EXPECT_DOUBLE_EQ(c.geometry.bini.lambda1, 0.008);
  EXPECT_EQ(parse_config_yaml("").run.resolution, 512);
}

TEST(Config, OptionalBackToBackend) {
  RefineConfig c;
  apply_override(c, "sampler.steps=20");
  ASSERT_TRUE(c.sampler.steps.has_value());
  apply_override(c, "sampler.steps=backend");
  EXPECT_FALSE(c.sampler.steps.has_value());
}

TEST(Config, BadInputNamesTheKey) {
  RefineConfig c;
  EXPECT_TRUE(message_contains([&] { apply_override(c, "views.tua=0.4"); }, "views.tau"));
  EXPECT_TRUE(message_contains([&] { apply_override(c, "views.tau"); }, "key=value"));
  EXPECT_TRUE(message_contains([&] { apply_override(c, "views.tau=abc"); }, "finite number"));
  EXPECT_TRUE(message_contains([&] { apply_override(c, "views.tau=nan"); }, "finite number"));
  EXPECT_TRUE(message_contains([&] { apply_override(c, "views.tau=1.5"); }, "[0, 1]"));
  EXPECT_TRUE(message_contains([&] { apply_override(c, "fusion.points=1e6"); }, "integer"));
  EXPECT_TRUE(message_contains([&] { apply_override(c, "run.method=ddim"); }, "hfs|sdedit"));
  EXPECT_TRUE(message_contains([&] { apply_override(c, "run.texture_only=maybe"); }, "true"));
  EXPECT_THROW(parse_config_yaml("views: [1, 2"), InputError);
  EXPECT_THROW(parse_config_yaml("views: 3"), InputError);
  EXPECT_THROW(parse_config_yaml("- a\n- b\n"), InputError);
  EXPECT_THROW(parse_config_yaml("views:\n  tau: [1, 2]\n"), InputError);
  EXPECT_TRUE(message_contains(
      [] { (void)parse_config_yaml("run:\n  texture_only: true\n  geometry_only: true\n"); },
      "exclude"));
  EXPECT_TRUE(
      message_contains([] { (void)parse_config_yaml("run:\n  resolution: 500\n"); }, "multiple"));
  RefineConfig d;
  EXPECT_THROW(load_config(d, "/nonexistent/config.yaml"), IoError);
}

}  // namespace
}  // namespace e3d

namespace e3d {
namespace {

// The remote backend's keys (issue 8): defaults are the contract's model names, values parse and
// round-trip, and a remote run without an endpoint is refused with the key named.
TEST(Config, RemoteBackendKeys) {
  RefineConfig c;
  EXPECT_EQ(config_value(c, "remote.velocity"), "flux_velocity");
  EXPECT_EQ(config_value(c, "remote.guidance"), "10");
  EXPECT_EQ(config_value(c, "run.endpoint"), "");
  set_config_value(c, "run.backend", "remote");
  EXPECT_TRUE(message_contains([&] { validate_config(c); }, "run.endpoint"));
  apply_override(c, "run.endpoint=http://127.0.0.1:8000");
  apply_override(c, "remote.timeout=30");
  apply_override(c, "remote.retries=0");
  apply_override(c, "remote.binary=false");
  apply_override(c, "remote.token_env=E3D_TOKEN");
  EXPECT_NO_THROW(validate_config(c));
  const RefineConfig back = parse_config_yaml(config_to_yaml(c));
  EXPECT_EQ(back.run.backend, "remote");
  EXPECT_EQ(back.run.endpoint, "http://127.0.0.1:8000");
  EXPECT_EQ(back.remote.options.client.call_timeout_s, 30.0);
  EXPECT_EQ(back.remote.options.client.retries, 0);
  EXPECT_FALSE(back.remote.options.client.binary);
  EXPECT_EQ(back.remote.token_env, "E3D_TOKEN");
  ::setenv("E3D_TOKEN", "abc", 1);
  const RemoteOptions ro = remote_options(back);
  EXPECT_EQ(ro.client.endpoint, "http://127.0.0.1:8000");
  EXPECT_EQ(ro.client.call_timeout_s, 30.0);
  EXPECT_FALSE(ro.client.binary);
  EXPECT_EQ(ro.names.velocity, "flux_velocity");
  EXPECT_EQ(ro.client.bearer_token, "abc");
  ::unsetenv("E3D_TOKEN");
  EXPECT_TRUE(message_contains([&] { (void)remote_options(back); }, "E3D_TOKEN"));
  EXPECT_TRUE(
      message_contains([&] { set_config_value(c, "remote.timeout", "0"); }, "remote.timeout"));
  EXPECT_TRUE(
      message_contains([&] { set_config_value(c, "run.backend", "flux"); }, "builtin|remote"));
}

}  // namespace
}  // namespace e3d
