#pragma once
// The run configuration of `elevate3d refine` (issue 6): every parameter of DESIGN.md with its
// default and its source, as one value type. It is read from YAML (yaml-cpp), changed by
// `--set key=value` overrides, and written back into the run directory, so that a run can be
// repeated exactly. configs/default.yaml is the commented list of every key (default_config_yaml()
// writes it; a test checks the file in the repository is that output).
//
// Keys are "section.name" (YAML: a map per section). Optional sampler keys default to "backend":
// the backend's own sampler defaults (backends/registry.hpp), since the built-in prior needs other
// values than the paper's FLUX settings (DESIGN.md section 8).

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "models/remote/remote_backend.hpp"

namespace e3d {

struct RefineConfig {
  struct Run {
    std::string backend = "builtin";  // builtin | remote | identity | reference
    // The remote backend's Open Inference Protocol server ("http://HOST:PORT"); required for it.
    std::string endpoint;
    // The reference backend's high-quality model (a file path); required for it.
    std::string reference;
    std::uint64_t seed = 0;
    std::string prompt;
    int resolution = 512;        // pixels per view (the grid is resolution × 2·resolution)
    std::string device = "cpu";  // reserved for served backends
    std::string method = "hfs";  // hfs | sdedit | nc-sdedit
    bool texture_only = false;
    bool geometry_only = false;
    bool depth_prior = true;  // false: λ1 = λ2 = 0 (the paper's Fig. 12 ablation)
    int max_views = 0;        // 0: until the planner stops
    int threads = 0;          // OpenMP threads for the whole run (0: all cores); same bytes
  } run;
  struct Remote {  // the remote backend (models/remote/remote_backend.hpp, issue 8)
    std::string vae_encode = "flux_vae_encode";
    std::string vae_decode = "flux_vae_decode";
    std::string text_encode = "flux_text_encode";
    std::string velocity = "flux_velocity";
    std::string normals = "normals";
    double connect_timeout = 10.0;  // seconds
    double timeout = 600.0;         // seconds per model call
    int retries = 2;
    // Name of the environment variable that holds a bearer token (the token itself never goes
    // into the config, which is written into the run directory).
    std::string token_env;
    bool binary = true;      // binary tensor extension (false: JSON)
    double guidance = 10.0;  // FLUX guidance (authors: 10)
  } remote;
  struct Views {
    int candidates = 100;
    double stop_score = 0.02;
    int scoring_resolution = 256;
    double tau = 0.5;
    double min_seen_cosine = 0.3;
    int close = 5;
    int dilate = 5;
    double depth_tolerance = 1e-3;  // fraction of the bounding-box diagonal
    double significant = 0.5;
    double minor = 0.1;
    double negligible = 0.02;
    double negligible_strength = 0.4;
  } views;
  struct Sampler {  // empty: the backend's default
    std::optional<int> steps;
    std::optional<double> strength;
    std::optional<int> swap_until;
    std::optional<double> filter_sigma;
    std::optional<int> blend_until_step;
    std::optional<bool> time_shift;
  } sampler;
  struct Builtin {  // the built-in backend's patch prior (models/patch_prior.hpp,
                    // builtin_prior.hpp)
    std::string patch_aggregation = "tent";  // average | tent | centre
    int patch_stride = 3;                    // average and tent aggregation
  } builtin;
  struct Normals {
    double relief_strength = 4.0;
    double relief_sigma_fine = 0.8;
    double relief_sigma_coarse = 6.0;
  } normals;
  struct Geometry {
    double l0_lambda = 0.25;
    double l0_kappa = 2.0;
    double l0_beta_max = 1e5;
    std::string blend = "udn";  // udn | rnm | whiteout
    double bini_k = 1.0;
    double lambda1 = 0.008;
    double lambda2 = 0.1;
    double cg_tolerance = 1e-3;
    double outer_tolerance = 1e-5;
    int max_outer_iterations = 150;
    double filter_low = 0.4;
    double filter_high = 0.6;
    int filter_erosion = 3;
  } geometry;
  struct Fusion {
    // displacement (default): residual displacement of the views' changes only
    // (geometry/displacement.hpp); poisson: the paper's whole-mesh screened Poisson.
    std::string method = "displacement";
    double min_cosine = 0.35;            // displacement: change region's least camera cosine
    int margin_pixels = 3;               // displacement: distance from silhouettes and steps
    int feather_pixels = 4;              // displacement: feather of the region's border
    double epsilon = 0.05;               // displacement: residual (pixels) that asks for resolution
    double max_edge_pixels = 2.0;        // displacement: subdivision until edges are this long
    std::int64_t max_faces = 2'000'000;  // displacement: cap of the mesh's faces
    double phong_shape = 0.0;            // displacement: Phong midpoints (0: on the facets)
    double frontal_cosine = 0.1;
    double min_island_fraction = 0.05;
    double merge_distance = 1e-6;
    double min_component_fraction = 0.01;
    std::int64_t points = 1'000'000;
    int octree_depth = 9;
    double density_trim = 0.0;
  } fusion;
  struct Texture {
    double cos_low = 0.3;
    double cos_high = 1.0;
    double unrefined_weight = 1e-8;
    double depth_tolerance_pixels = 2.0;
  } texture;
  struct Export {
    // With the displacement fusion, export the input's own UV layout and materials (decimated,
    // textures re-baked at their sizes) instead of a new atlas.
    bool keep_uvs = true;
    std::int64_t faces = 100'000;
    int resolution = 4096;
    int gutter = 4;
    int padding_passes = 100;
  } output;  // YAML section "export"
};

// One documented key.
struct ConfigKey {
  std::string key;   // "section.name"
  std::string type;  // "int", "float", "bool", "string", or "a|b|c" for a choice
  std::string doc;   // one line: meaning and source
};

// Every key, in the order of configs/default.yaml.
[[nodiscard]] const std::vector<ConfigKey>& config_keys();

// The value of `key` in `config` as YAML scalar text ("backend" for an unset optional).
[[nodiscard]] std::string config_value(const RefineConfig& config, const std::string& key);

// Sets `key` from text. Throws InputError for an unknown key (naming the closest known one), a
// value that does not parse as the key's type, or one out of its range (the message gives both).
void set_config_value(RefineConfig& config, const std::string& key, const std::string& value);

// Applies "key=value" (the --set syntax). Throws InputError for text without '='.
void apply_override(RefineConfig& config, const std::string& assignment);

// Reads a YAML file over `config` (keys not in the file keep their values). Throws IoError when
// the file cannot be read, InputError for YAML syntax errors (with the line), unknown keys,
// non-scalar values or bad values.
void load_config(RefineConfig& config, const std::filesystem::path& path);
[[nodiscard]] RefineConfig parse_config_yaml(const std::string& text, RefineConfig base = {});

// The YAML text of `config`, one commented key per line, sections in config_keys() order.
[[nodiscard]] std::string config_to_yaml(const RefineConfig& config);
[[nodiscard]] std::string default_config_yaml();

// The remote backend's options (models/remote/remote_backend.hpp) from run.endpoint and the
// remote.* keys — the one place they are built (refine puts them into BackendConfig::remote).
// The bearer token is read from the environment variable remote.token_env names. Throws
// InputError when that variable is named but unset.
[[nodiscard]] RemoteOptions remote_options(const RefineConfig& config);

// Cross-key checks (texture_only with geometry_only; tau and thresholds ordered; ...). Throws
// InputError naming the keys.
void validate_config(const RefineConfig& config);

}  // namespace e3d
