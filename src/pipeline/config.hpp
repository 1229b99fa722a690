#pragma once
// The run configuration of `elevate3d refine` (issue 6): every parameter of DESIGN.md with its
// default and its source, as one value type. It is read from YAML (yaml-cpp), changed by
// `--set key=value` overrides, and written back into the run directory, so that a run can be
// repeated exactly. configs/default.yaml is the commented list of every key (default_config_yaml()
// writes it; a test checks the file in the repository is that output).
//
// One definition of each parameter: the run configuration holds the stages' own option structs
// (DisplacementOptions, BiniOptions, PlannerOptions, ...), whose defaults are the parameters'
// defaults; the key table in config.cpp maps each YAML key onto one field of them, with its range
// and its one-line description. What the loop sets per view (seeds, pixel sizes, threads) is set
// where the stage is called, not here.
//
// Keys are "section.name" (YAML: a map per section). Optional sampler keys default to "backend":
// the backend's own sampler defaults (backends/registry.hpp), since the built-in prior needs other
// values than the paper's FLUX settings (DESIGN.md section 8).

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "geometry/bini.hpp"
#include "geometry/displacement.hpp"
#include "geometry/fusion.hpp"
#include "geometry/l0_smoothing.hpp"
#include "geometry/normal_blend.hpp"
#include "geometry/reliability_filter.hpp"
#include "models/builtin_prior.hpp"
#include "models/luminance_relief.hpp"
#include "models/patch_prior.hpp"
#include "models/remote/remote_backend.hpp"
#include "texture/export.hpp"
#include "texture/projection_texture.hpp"
#include "views/planner.hpp"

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
  struct Remote {
    // Model names, timeouts, retries, transport and guidance; the endpoint comes from
    // run.endpoint and the bearer token from the variable token_env names (remote_options()).
    RemoteOptions options;
    // Name of the environment variable that holds a bearer token (the token itself never goes
    // into the config, which is written into the run directory).
    std::string token_env;
  } remote;
  struct Views {
    PlannerOptions planner;            // its seed is run.seed (set where the planner is built)
    double negligible_strength = 0.4;  // SDEdit strength of negligible views (DESIGN.md 4)
  } views;
  struct Sampler {  // empty: the backend's default
    std::optional<int> steps;
    std::optional<double> strength;
    std::optional<int> swap_until;
    std::optional<double> filter_sigma;
    std::optional<double> color_fix_sigma;
    std::optional<int> blend_until_step;
    std::optional<bool> time_shift;
  } sampler;
  // The built-in backend's patch prior (models/patch_prior.hpp; its defaults, builtin_prior.hpp).
  PatchPriorOptions builtin = builtin_patch_defaults();
  LuminanceReliefOptions normals;  // the built-in normal predictor (models/luminance_relief.hpp)
  struct Geometry {
    L0Options l0;              // base normals (geometry/l0_smoothing.hpp)
    NormalBlendOptions blend;  // detail-normal blend (geometry/normal_blend.hpp)
    // Regularized BiNI (geometry/bini.hpp); the loop sets pixel_size per view, and λ1 = λ2 = 0
    // without run.depth_prior.
    BiniOptions bini;
    ReliabilityOptions filter;  // reliability filter of the BiNI depth (reliability_filter.hpp)
  } geometry;
  struct Fusion {
    // displacement (default): residual displacement of the views' changes only
    // (geometry/displacement.hpp); poisson: the paper's whole-mesh screened Poisson.
    std::string method = "displacement";
    // Detail normals (the built-in relief) are relief on the mesh's faces ("faces": a flat relief
    // changes nothing) or on the surface its shading normals show ("shading": the facets of a
    // coarse mesh go too, a view asks for that change even where its image did not change).
    // Built-in full at 256 px, Chamfer against LQ's, spot / fuze / the truck: faces +0.1 / 0.0 /
    // +0.9%, shading −21 / −47 / +68% (the truck is low-poly by design, its normals smooth over
    // flat panels, and the eval's HQ is those panels; bench/RESULTS.md). Faces stays the default.
    std::string detail_surface = "faces";
    // With detail_surface "shading", the crease angle of the shading surface (degrees, [0, 180]): a
    // corner normal further than this from its face's normal counts as the other side of an edge
    // and the face keeps its own normal there (render/gbuffer.hpp crease_limited_normal_image).
    // 180 interpolates every corner: fuze's flat caps, whose rim normals average cap and side,
    // became domes (Chamfer +23% against −47% at 30).
    double shading_crease_deg = 30.0;
    // What a view's detail normals are measured against (either surface): "render",
    // the model's detail normals of the render the view was refined from (the relief of what the
    // refinement changed: a view whose texture did not change asks for no height, and decals the
    // input already had are not embossed); "flat", the flat normal (the refined image's whole
    // relief is added). Built-in full at 256 px on spot / fuze / the truck, Chamfer above LQ's:
    // flat +0.3 / +1.2 / +4.9%, render +0.0 / +0.4 / +0.8% (bench/RESULTS.md).
    std::string detail_null = "render";
    // With detail_null "render", how the two reliefs make the residual: "grow", only the relief
    // the refined image has beyond the render's (where the refinement smoothed a painted line the
    // mesh keeps its shape), or "difference", all of the change (a lost line became a groove of
    // the opposite sign: the truck's painted chassis at 512 px, bench/RESULTS.md).
    std::string detail_residual = "grow";
    DisplacementOptions displacement;
    FusionOptions poisson;  // the loop sets its seed per view and one thread (refine.cpp)
  } fusion;
  ProjectionOptions texture;  // the projection texture (texture/projection_texture.hpp)
  struct Export {
    // With the displacement fusion, export the input's own UV layout and materials (decimated,
    // textures re-baked at their sizes) instead of a new atlas.
    bool keep_uvs = true;
    // Decimation, atlas and bake (texture/export.hpp); the key export.resolution sets the atlas's
    // and the bake's size together.
    ExportOptions options;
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
[[nodiscard]] RefineConfig parse_config_yaml(const std::string& text, RefineConfig base);
// Over the defaults.
[[nodiscard]] RefineConfig parse_config_yaml(const std::string& text);

// The YAML text of `config`, one commented key per line, sections in config_keys() order.
[[nodiscard]] std::string config_to_yaml(const RefineConfig& config);
[[nodiscard]] std::string default_config_yaml();

// Every key with its default, type and one-line description, one per line, for `--help`.
[[nodiscard]] std::string config_keys_help();

// The remote backend's options (models/remote/remote_backend.hpp) from run.endpoint and the
// remote.* keys — the one place they are built (refine puts them into BackendConfig::remote).
// The bearer token is read from the environment variable remote.token_env names. Throws
// InputError when that variable is named but unset.
[[nodiscard]] RemoteOptions remote_options(const RefineConfig& config);

// Cross-key checks (texture_only with geometry_only; tau and thresholds ordered; ...). Throws
// InputError naming the keys.
void validate_config(const RefineConfig& config);

}  // namespace e3d
