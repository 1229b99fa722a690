// The key table of the run configuration (pipeline/config.hpp): every YAML key, the field of the
// stages' option structs it sets, its range, and its one-line description with its source.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "backends/registry.hpp"
#include "core/error.hpp"
#include "pipeline/config_detail.hpp"

namespace e3d::config_detail {
namespace {

[[noreturn]] void bad_value(const std::string& key, const std::string& value,
                            const std::string& expected) {
  throw InputError("config key '" + key + "' = '" + value + "': expected " + expected);
}

double parse_float(const std::string& key, const std::string& text, double lo, double hi) {
  double v = 0.0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, v);
  if (ec != std::errc() || ptr != end || !std::isfinite(v)) bad_value(key, text, "a finite number");
  if (v < lo || v > hi) {
    std::ostringstream range;
    range << "a number in [" << lo << ", " << hi << "]";
    bad_value(key, text, range.str());
  }
  return v;
}

std::int64_t parse_integer(const std::string& key, const std::string& text, std::int64_t lo,
                           std::int64_t hi) {
  std::int64_t v = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, v);
  if (ec != std::errc() || ptr != end) bad_value(key, text, "an integer");
  if (v < lo || v > hi) {
    bad_value(key, text, "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return v;
}

bool parse_bool(const std::string& key, const std::string& text) {
  std::string t = text;
  std::transform(t.begin(), t.end(), t.begin(), [](unsigned char c) { return std::tolower(c); });
  if (t == "true" || t == "yes" || t == "on" || t == "1") return true;
  if (t == "false" || t == "no" || t == "off" || t == "0") return false;
  bad_value(key, text, "true or false");
}

std::string format_float(double v) {
  // Shortest text that reads back to the same double, preferring plain notation ("10", "600",
  // "100000") over an exponent of the same digits ("1e+01"), which reads badly in a config file.
  std::string shortest;
  for (int p = 1; p <= 17; ++p) {
    std::ostringstream t;
    t.precision(p);
    t << v;
    if (std::stod(t.str()) != v) continue;
    if (t.str().find('e') == std::string::npos) return t.str();
    if (shortest.empty()) shortest = t.str();
  }
  if (!shortest.empty()) return shortest;
  std::ostringstream s;
  s.precision(std::numeric_limits<double>::max_digits10);
  s << v;
  return s.str();
}

bool is_unset(const std::string& text) {
  return text == "backend" || text == "~" || text == "null" || text.empty();
}

using Config = RefineConfig;

template <class Access>
Entry float_entry(std::string key, Access access, double lo, double hi, std::string doc) {
  Entry e{{key, "float", std::move(doc)}, {}, {}};
  e.get = [access](const Config& c) { return format_float(access(const_cast<Config&>(c))); };
  e.set = [access, key, lo, hi](Config& c, const std::string& v) {
    access(c) = parse_float(key, v, lo, hi);
  };
  return e;
}

template <class Access>
Entry int_entry(std::string key, Access access, std::int64_t lo, std::int64_t hi, std::string doc) {
  Entry e{{key, "int", std::move(doc)}, {}, {}};
  e.get = [access](const Config& c) { return std::to_string(access(const_cast<Config&>(c))); };
  e.set = [access, key, lo, hi](Config& c, const std::string& v) {
    using T = std::remove_reference_t<decltype(access(c))>;
    access(c) = static_cast<T>(parse_integer(key, v, lo, hi));
  };
  return e;
}

template <class Access>
Entry bool_entry(std::string key, Access access, std::string doc) {
  Entry e{{key, "bool", std::move(doc)}, {}, {}};
  e.get = [access](const Config& c) {
    return std::string(access(const_cast<Config&>(c)) ? "true" : "false");
  };
  e.set = [access, key](Config& c, const std::string& v) { access(c) = parse_bool(key, v); };
  return e;
}

template <class Access>
Entry string_entry(std::string key, Access access, std::string doc) {
  Entry e{{key, "string", std::move(doc)}, {}, {}};
  e.get = [access](const Config& c) { return access(const_cast<Config&>(c)); };
  e.set = [access](Config& c, const std::string& v) { access(c) = v; };
  return e;
}

template <class Access>
Entry choice_entry(std::string key, Access access, std::vector<std::string> choices,
                   std::string doc) {
  std::string type;
  for (const auto& ch : choices) type += (type.empty() ? "" : "|") + ch;
  Entry e{{key, type, std::move(doc)}, {}, {}};
  e.get = [access](const Config& c) { return access(const_cast<Config&>(c)); };
  e.set = [access, key, choices, type](Config& c, const std::string& v) {
    if (std::find(choices.begin(), choices.end(), v) == choices.end()) {
      bad_value(key, v, "one of " + type);
    }
    access(c) = v;
  };
  return e;
}

// A choice among names that stand for a stage's enumerators.
template <class Access, class Enum>
Entry enum_entry(std::string key, Access access, std::vector<std::pair<std::string, Enum>> choices,
                 std::string doc) {
  std::string type;
  for (const auto& ch : choices) type += (type.empty() ? "" : "|") + ch.first;
  Entry e{{key, type, std::move(doc)}, {}, {}};
  e.get = [access, choices](const Config& c) {
    const Enum v = access(const_cast<Config&>(c));
    for (const auto& ch : choices) {
      if (ch.second == v) return ch.first;
    }
    return std::string("?");
  };
  e.set = [access, key, choices, type](Config& c, const std::string& v) {
    for (const auto& ch : choices) {
      if (ch.first == v) {
        access(c) = ch.second;
        return;
      }
    }
    bad_value(key, v, "one of " + type);
  };
  return e;
}

// Optional sampler values: "backend" (unset) or a value.
template <class Access, class Parse, class Format>
Entry optional_entry(std::string key, std::string type, Access access, Parse parse, Format format,
                     std::string doc) {
  Entry e{{key, type + " or backend", std::move(doc)}, {}, {}};
  e.get = [access, format](const Config& c) {
    const auto& o = access(const_cast<Config&>(c));
    return o ? format(*o) : std::string("backend");
  };
  e.set = [access, parse](Config& c, const std::string& v) {
    if (is_unset(v)) {
      access(c).reset();
    } else {
      access(c) = parse(v);
    }
  };
  return e;
}

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr std::int64_t kIntMax = std::numeric_limits<int>::max();

std::vector<Entry> make_entries() {
  std::vector<Entry> t;
  // ---- run
  t.push_back(choice_entry(
      "run.backend", [](Config & c) -> auto& { return c.run.backend; }, backend_names(),
      "model backend (DESIGN.md section 8): builtin needs no weights; remote calls an Open "
      "Inference Protocol server at run.endpoint; identity (the models say \"no change\") and "
      "reference (the target is run.reference's render) measure the loop (issue 15)"));
  t.push_back(string_entry(
      "run.endpoint", [](Config & c) -> auto& { return c.run.endpoint; },
      "remote backend: server URL, e.g. http://127.0.0.1:8000 (elevate3d "
      "serve, deploy/flux-worker, Triton)"));
  t.push_back(string_entry(
      "run.reference", [](Config & c) -> auto& { return c.run.reference; },
      "reference backend: the high-quality model whose renders and normals are the target, "
      "placed in the input's frame"));
  t.push_back(int_entry(
      "run.seed", [](Config & c) -> auto& { return c.run.seed; }, 0,
      std::numeric_limits<std::int64_t>::max(),
      "seed of every random draw (DESIGN.md section 2, randomness)"));
  t.push_back(string_entry(
      "run.prompt", [](Config & c) -> auto& { return c.run.prompt; },
      "object description appended to the fixed prompt (DESIGN.md 5)"));
  t.push_back(int_entry(
      "run.resolution", [](Config & c) -> auto& { return c.run.resolution; }, 32, 4096,
      "pixels per view; the paper uses 1024, builtin defaults to 512"));
  t.push_back(string_entry(
      "run.device", [](Config & c) -> auto& { return c.run.device; },
      "reserved for served backends (builtin runs on the CPU)"));
  t.push_back(choice_entry(
      "run.method", [](Config & c) -> auto& { return c.run.method; },
      {"hfs", "sdedit", "nc-sdedit"},
      "texture sampler: HFS-SDEdit (paper) or the SDEdit / NC-SDEdit baselines"));
  t.push_back(bool_entry(
      "run.texture_only", [](Config & c) -> auto& { return c.run.texture_only; },
      "ablation: no geometry step; the output keeps the input's UVs"));
  t.push_back(bool_entry(
      "run.geometry_only", [](Config & c) -> auto& { return c.run.geometry_only; },
      "ablation: the refined image is replaced by the render"));
  t.push_back(bool_entry(
      "run.depth_prior", [](Config & c) -> auto& { return c.run.depth_prior; },
      "false: λ1 = λ2 = 0 (the paper's Fig. 12 ablation)"));
  t.push_back(int_entry(
      "run.max_views", [](Config & c) -> auto& { return c.run.max_views; }, 0, kIntMax,
      "stop after this many refined views; 0: when the planner stops"));
  t.push_back(int_entry(
      "run.threads", [](Config & c) -> auto& { return c.run.threads; }, 0, 1024,
      "OpenMP threads for the whole run (0: all cores); the result is the same for any count"));
  // ---- remote (issue 8; models/remote/contract.hpp): model names, timeouts, retries, token
  t.push_back(string_entry(
      "remote.vae_encode", [](Config & c) -> auto& { return c.remote.options.names.vae_encode; },
      "served model: image → latent (contract.hpp)"));
  t.push_back(string_entry(
      "remote.vae_decode", [](Config & c) -> auto& { return c.remote.options.names.vae_decode; },
      "served model: latent → image"));
  t.push_back(string_entry(
      "remote.text_encode", [](Config & c) -> auto& { return c.remote.options.names.text_encode; },
      "served model: prompt → T5 and CLIP embeddings"));
  t.push_back(string_entry(
      "remote.velocity", [](Config & c) -> auto& { return c.remote.options.names.velocity; },
      "served model: rectified-flow velocity (FLUX.1-Depth-dev)"));
  t.push_back(string_entry(
      "remote.normals", [](Config & c) -> auto& { return c.remote.options.names.normals; },
      "served model: view-space normals (Marigold-E2E); empty: none"));
  t.push_back(float_entry(
      "remote.connect_timeout",
      [](Config & c) -> auto& { return c.remote.options.client.connect_timeout_s; }, 1e-3, 3600.0,
      "seconds to wait for a connection"));
  t.push_back(float_entry(
      "remote.timeout", [](Config & c) -> auto& { return c.remote.options.client.call_timeout_s; },
      1e-3, 86400.0, "seconds to wait for one model call's answer"));
  t.push_back(int_entry(
      "remote.retries", [](Config & c) -> auto& { return c.remote.options.client.retries; }, 0, 100,
      "retries of a call that failed in transport or got 502/503/504"));
  t.push_back(string_entry(
      "remote.token_env", [](Config & c) -> auto& { return c.remote.token_env; },
      "environment variable holding a bearer token (empty: none)"));
  t.push_back(bool_entry(
      "remote.binary", [](Config & c) -> auto& { return c.remote.options.client.binary; },
      "binary tensor extension (false: plain JSON, slower)"));
  t.push_back(float_entry(
      "remote.guidance", [](Config & c) -> auto& { return c.remote.options.guidance; }, 0.0, 100.0,
      "FLUX guidance sent to a velocity that takes it (authors: 10)"));
  // ---- views (DESIGN.md section 4; supplementary A.3)
  t.push_back(int_entry(
      "views.candidates", [](Config & c) -> auto& { return c.views.planner.pool_size; }, 1, 100000,
      "candidate pool drawn uniformly on the sphere (authors: 100)"));
  t.push_back(float_entry(
      "views.stop_score", [](Config & c) -> auto& { return c.views.planner.stop_score; }, 0.0, 1.0,
      "greedy planning stops when every candidate scores below"));
  t.push_back(int_entry(
      "views.scoring_resolution",
      [](Config & c) -> auto& { return c.views.planner.scoring_resolution; }, 16, 4096,
      "pixels per side when scoring candidates (cheap re-scoring)"));
  t.push_back(float_entry(
      "views.tau", [](Config & c) -> auto& { return c.views.planner.mask.tau; }, 0.0, 1.0,
      "refinement mask: seen-cosine below τ (authors: 0.5)"));
  t.push_back(float_entry(
      "views.min_seen_cosine", [](Config & c) -> auto& { return c.views.planner.min_seen_cosine; },
      0.0, 1.0, "seen-cosine counts a view only where its cosine is at least this"));
  t.push_back(int_entry(
      "views.close", [](Config & c) -> auto& { return c.views.planner.mask.close_size; }, 1, 99,
      "side of the mask's morphological close (authors: 5)"));
  t.push_back(int_entry(
      "views.dilate", [](Config & c) -> auto& { return c.views.planner.mask.dilate_size; }, 1, 99,
      "side of the mask's dilation (authors: 5)"));
  t.push_back(float_entry(
      "views.depth_tolerance",
      [](Config & c) -> auto& { return c.views.planner.relative_depth_tolerance; }, 0.0, 1.0,
      "visibility depth test tolerance, fraction of the box diagonal"));
  t.push_back(float_entry(
      "views.significant",
      [](Config & c) -> auto& { return c.views.planner.thresholds.significant; }, 0.0, 1.0,
      "score ≥ this: significant (full texture + geometry)"));
  t.push_back(float_entry(
      "views.minor", [](Config & c) -> auto& { return c.views.planner.thresholds.minor; }, 0.0, 1.0,
      "score > this: minor (texture inside the mask + geometry)"));
  t.push_back(float_entry(
      "views.negligible", [](Config & c) -> auto& { return c.views.planner.thresholds.negligible; },
      0.0, 1.0, "score > this: negligible (SDEdit inside the mask); else skip"));
  t.push_back(float_entry(
      "views.negligible_strength", [](Config & c) -> auto& { return c.views.negligible_strength; },
      0.0, 1.0, "SDEdit strength of negligible views (authors: 0.4)"));
  // ---- sampler (DESIGN.md section 5); unset: the backend's defaults
  const auto parse_int = [](const std::string& key, std::int64_t lo, std::int64_t hi) {
    return [key, lo, hi](const std::string& v) {
      return static_cast<int>(parse_integer(key, v, lo, hi));
    };
  };
  const auto parse_flt = [](const std::string& key, double lo, double hi) {
    return [key, lo, hi](const std::string& v) { return parse_float(key, v, lo, hi); };
  };
  const auto fmt_int = [](int v) { return std::to_string(v); };
  const auto fmt_flt = [](double v) { return format_float(v); };
  t.push_back(optional_entry(
      "sampler.steps", "int", [](Config & c) -> auto& { return c.sampler.steps; },
      parse_int("sampler.steps", 1, 1000), fmt_int, "Euler steps N (paper: 30)"));
  t.push_back(optional_entry(
      "sampler.strength", "float", [](Config & c) -> auto& { return c.sampler.strength; },
      parse_flt("sampler.strength", 1e-6, 1.0), fmt_flt,
      "SDEdit strength (paper: t_s = 29 of 30; builtin: 0.5)"));
  t.push_back(optional_entry(
      "sampler.swap_until", "int", [](Config & c) -> auto& { return c.sampler.swap_until; },
      parse_int("sampler.swap_until", 0, 1000), fmt_int,
      "HFS swap while N − i > this (paper: t_stop = 18)"));
  t.push_back(optional_entry(
      "sampler.filter_sigma", "float", [](Config & c) -> auto& { return c.sampler.filter_sigma; },
      parse_flt("sampler.filter_sigma", 1e-6, 1e6), fmt_flt,
      "HFS Gaussian σ in latent pixels at latent height 128 (paper: 4)"));
  t.push_back(optional_entry(
      "sampler.color_fix_sigma", "float",
      [](Config & c) -> auto& { return c.sampler.color_fix_sigma; },
      parse_flt("sampler.color_fix_sigma", 0.0, 1e6), fmt_flt,
      "keep the input's colour below this Gaussian σ (latent px at height 128; 0 off, paper)"));
  t.push_back(optional_entry(
      "sampler.blend_until_step", "int",
      [](Config & c) -> auto& { return c.sampler.blend_until_step; },
      parse_int("sampler.blend_until_step", 0, 1000), fmt_int,
      "last masked-blend step (authors: 25)"));
  t.push_back(optional_entry(
      "sampler.time_shift", "bool", [](Config & c) -> auto& { return c.sampler.time_shift; },
      [](const std::string& v) { return parse_bool("sampler.time_shift", v); },
      [](bool v) { return std::string(v ? "true" : "false"); },
      "FLUX's resolution-dependent time shift (builtin: off)"));
  // ---- builtin (the built-in backend's patch prior; models/patch_prior.hpp, builtin_prior.hpp)
  t.push_back(enum_entry(
      "builtin.patch_aggregation", [](Config & c) -> auto& { return c.builtin.aggregation; },
      std::vector<std::pair<std::string, PatchAggregation>>{{"average", PatchAggregation::average},
                                                            {"tent", PatchAggregation::tent},
                                                            {"centre", PatchAggregation::centre}},
      "patch posterior to pixel: trapezoid mean of the covering patches, tent-weighted centres, "
      "or the centred patch's pixel (models/patch_prior.hpp)"));
  t.push_back(int_entry(
      "builtin.patch_stride", [](Config & c) -> auto& { return c.builtin.stride; }, 1, 7,
      "average and tent aggregation: patch positions on a grid of this "
      "stride (tent: ≤ 4)"));
  // ---- normals (built-in luminance-relief predictor)
  t.push_back(float_entry(
      "normals.relief_strength", [](Config & c) -> auto& { return c.normals.strength; }, 0.0, 1e4,
      "luminance relief: pixels of height per unit of luma"));
  t.push_back(float_entry(
      "normals.relief_sigma_fine", [](Config & c) -> auto& { return c.normals.sigma_fine; }, 0.0,
      1e3, "luminance relief: band-pass lower scale (pixels)"));
  t.push_back(float_entry(
      "normals.relief_sigma_coarse", [](Config & c) -> auto& { return c.normals.sigma_coarse; },
      1e-3, 1e4, "luminance relief: band-pass upper scale (pixels)"));
  // ---- geometry (DESIGN.md section 6)
  t.push_back(float_entry(
      "geometry.l0_lambda", [](Config & c) -> auto& { return c.geometry.l0.lambda; }, 0.0, 1e6,
      "L0 smoothing λ of the base normals (supplementary A.3: 0.25)"));
  t.push_back(float_entry(
      "geometry.l0_kappa", [](Config & c) -> auto& { return c.geometry.l0.kappa; }, 1.0001, 100.0,
      "L0 smoothing β growth κ (Xu et al.: 2)"));
  t.push_back(float_entry(
      "geometry.l0_beta_max", [](Config & c) -> auto& { return c.geometry.l0.beta_max; }, 1e-6,
      1e12, "L0 smoothing last β (1e5)"));
  t.push_back(enum_entry(
      "geometry.blend", [](Config & c) -> auto& { return c.geometry.blend.method; },
      std::vector<std::pair<std::string, NormalBlendMethod>>{
          {"udn", NormalBlendMethod::kUdn},
          {"rnm", NormalBlendMethod::kRnm},
          {"whiteout", NormalBlendMethod::kWhiteout}},
      "detail-normal blending (paper: UDN)"));
  t.push_back(float_entry(
      "geometry.bini_k", [](Config & c) -> auto& { return c.geometry.bini.k; }, 1e-6, 1e3,
      "BiNI sigmoid sharpness k (authors: 1; BiNI: 2)"));
  t.push_back(float_entry(
      "geometry.lambda1", [](Config & c) -> auto& { return c.geometry.bini.lambda1; }, 0.0, 1e6,
      "depth-prior weight λ1 on the foreground (eq. 1; authors: 0.008)"));
  t.push_back(float_entry(
      "geometry.lambda2", [](Config & c) -> auto& { return c.geometry.bini.lambda2; }, 0.0, 1e6,
      "extra prior weight λ2 outside the refinement mask (authors: 0.1)"));
  t.push_back(float_entry(
      "geometry.cg_tolerance", [](Config & c) -> auto& { return c.geometry.bini.cg_tolerance; },
      1e-12, 1.0, "BiNI inner CG relative tolerance (1e-3)"));
  t.push_back(float_entry(
      "geometry.outer_tolerance",
      [](Config & c) -> auto& { return c.geometry.bini.outer_tolerance; }, 0.0, 1.0,
      "BiNI stop on relative energy change below (1e-5)"));
  t.push_back(int_entry(
      "geometry.max_outer_iterations",
      [](Config & c) -> auto& { return c.geometry.bini.max_outer_iterations; }, 1, 100000,
      "BiNI outer iteration cap (BiNI: 150)"));
  t.push_back(float_entry(
      "geometry.filter_low", [](Config & c) -> auto& { return c.geometry.filter.low; }, 0.0, 1.0,
      "reliability filter: least kept bilateral weight (0.4)"));
  t.push_back(float_entry(
      "geometry.filter_high", [](Config & c) -> auto& { return c.geometry.filter.high; }, 0.0, 1.0,
      "reliability filter: largest kept bilateral weight (0.6)"));
  t.push_back(int_entry(
      "geometry.filter_erosion", [](Config & c) -> auto& { return c.geometry.filter.erosion; }, 1,
      99, "reliability filter: erosion side, odd (3)"));
  // ---- fusion (DESIGN.md section 6)
  t.push_back(choice_entry(
      "fusion.method", [](Config & c) -> auto& { return c.fusion.method; },
      {"displacement", "poisson"},
      "displacement: only what each view asks changes (geometry/displacement.hpp); poisson: the "
      "paper's whole-mesh screened Poisson (the keys below it)"));
  t.push_back(choice_entry(
      "fusion.detail_surface", [](Config & c) -> auto& { return c.fusion.detail_surface; },
      {"faces", "shading"},
      "displacement: the built-in relief is added to the mesh's faces (a flat relief changes "
      "nothing) or to the surface its shading normals show (removes facets too)"));
  t.push_back(float_entry(
      "fusion.shading_crease_deg", [](Config & c) -> auto& { return c.fusion.shading_crease_deg; },
      0.0, 180.0,
      "displacement, shading: corner normals further than this many degrees from their face "
      "count as a crease and the face keeps its own normal there (30; 180: none)"));
  t.push_back(choice_entry(
      "fusion.detail_null", [](Config & c) -> auto& { return c.fusion.detail_null; },
      {"render", "flat"},
      "displacement: the built-in relief is measured against the relief of the render "
      "the view was refined from (only what the refinement changed) or against flat (all of it)"));
  t.push_back(choice_entry(
      "fusion.detail_residual", [](Config & c) -> auto& { return c.fusion.detail_residual; },
      {"grow", "difference"},
      "displacement, render null: only the relief the refinement added beyond the render's "
      "(grow) or all of its change, lost relief included (difference)"));
  t.push_back(float_entry(
      "fusion.min_cosine", [](Config & c) -> auto& { return c.fusion.displacement.min_cosine; },
      0.0, 1.0, "displacement: a view changes pixels whose camera cosine is at least this (0.35)"));
  t.push_back(int_entry(
      "fusion.margin_pixels",
      [](Config & c) -> auto& { return c.fusion.displacement.margin_pixels; }, 0, 256,
      "displacement: the change region keeps this far from silhouettes and depth steps (3)"));
  t.push_back(int_entry(
      "fusion.feather_pixels",
      [](Config & c) -> auto& { return c.fusion.displacement.feather_pixels; }, 0, 256,
      "displacement: width of the feather across the change region's border (4)"));
  t.push_back(bool_entry(
      "fusion.free_boundary",
      [](Config & c) -> auto& { return c.fusion.displacement.free_boundary; },
      "displacement: the change region's border follows the normals, the input's vertices anchor "
      "(false: depth change 0 around the region)"));
  t.push_back(float_entry(
      "fusion.anchor_weight",
      [](Config & c) -> auto& { return c.fusion.displacement.anchor_weight; }, 0.0, 1e6,
      "displacement: weight pinning the depth change to 0 at the input's vertices (10; 0: none)"));
  t.push_back(float_entry(
      "fusion.epsilon", [](Config & c) -> auto& { return c.fusion.displacement.epsilon; }, 0.0, 1e3,
      "displacement: residual slope or depth (pixels) above which faces are subdivided (0.05)"));
  t.push_back(float_entry(
      "fusion.max_edge_pixels",
      [](Config & c) -> auto& { return c.fusion.displacement.max_edge_pixels; }, 0.25, 1e4,
      "displacement: subdivide until projected edges are at most this long (2)"));
  t.push_back(int_entry(
      "fusion.max_faces", [](Config & c) -> auto& { return c.fusion.displacement.max_faces; }, 4,
      500'000'000,
      "displacement: cap of the refined mesh's faces (2M; the log says when it bites)"));
  t.push_back(float_entry(
      "fusion.phong_shape", [](Config & c) -> auto& { return c.fusion.displacement.phong_shape; },
      0.0, 1.0,
      "displacement: new midpoints on the Phong surface of the normals (0: on the facets)"));
  t.push_back(float_entry(
      "fusion.frontal_cosine", [](Config & c) -> auto& { return c.fusion.poisson.frontal_cosine; },
      0.0, 1.0, "faces seen with |n·d| at least this are replaced (0.1)"));
  t.push_back(float_entry(
      "fusion.min_island_fraction",
      [](Config & c) -> auto& { return c.fusion.poisson.min_island_fraction; }, 0.0, 1.0,
      "patch islands below this fraction of the diagonal dropped (0.05)"));
  t.push_back(float_entry(
      "fusion.merge_distance",
      [](Config & c) -> auto& { return c.fusion.poisson.merge_distance_fraction; }, 0.0, 1.0,
      "merge vertices closer than this fraction of the diagonal (1e-6)"));
  t.push_back(float_entry(
      "fusion.min_component_fraction",
      [](Config & c) -> auto& { return c.fusion.poisson.min_component_fraction; }, 0.0, 1.0,
      "drop components with fewer than this fraction of faces (0.01)"));
  t.push_back(int_entry(
      "fusion.points", [](Config & c) -> auto& { return c.fusion.poisson.sample_points; }, 10,
      100'000'000, "oriented points sampled for Poisson (1M)"));
  t.push_back(int_entry(
      "fusion.octree_depth", [](Config & c) -> auto& { return c.fusion.poisson.octree_depth; }, 1,
      14, "screened Poisson octree depth (9)"));
  t.push_back(float_entry(
      "fusion.density_trim",
      [](Config & c) -> auto& { return c.fusion.poisson.density_trim_quantile; }, 0.0, 1.0,
      "trim vertices below this density quantile (0: off, as the authors)"));
  // ---- texture (DESIGN.md section 7)
  t.push_back(float_entry(
      "texture.cos_low", [](Config & c) -> auto& { return c.texture.cos_low; }, -1.0, 1.0,
      "projection weight smoothstep lower edge (0.3)"));
  t.push_back(float_entry(
      "texture.cos_high", [](Config & c) -> auto& { return c.texture.cos_high; }, -1.0, 1.0,
      "projection weight smoothstep upper edge (1)"));
  t.push_back(float_entry(
      "texture.unrefined_weight", [](Config & c) -> auto& { return c.texture.unrefined_weight; },
      0.0, 1.0, "weight factor of views not refined yet (1e-8)"));
  t.push_back(float_entry(
      "texture.depth_tolerance_pixels",
      [](Config & c) -> auto& { return c.texture.depth_tolerance_pixels; }, 0.0, 1e4,
      "projection occlusion tolerance in pixels of the view"));
  t.push_back(bool_entry(
      "texture.residual", [](Config & c) -> auto& { return c.texture.residual; },
      "over a textured mesh the refined views add their change to its texture (false: their "
      "colours replace it)"));
  t.push_back(float_entry(
      "texture.residual_floor", [](Config & c) -> auto& { return c.texture.residual_floor; }, 0.0,
      1.0, "a pixel's colour change below this counts as none (1/510: half an 8-bit step)"));
  // ---- export (DESIGN.md section 7)
  t.push_back(bool_entry(
      "export.keep_uvs", [](Config & c) -> auto& { return c.output.keep_uvs; },
      "displacement fusion: export the input's UV layout and materials, textures re-baked at "
      "their sizes (false: a new atlas)"));
  t.push_back(int_entry(
      "export.faces", [](Config & c) -> auto& { return c.output.options.export_faces; }, 4,
      100'000'000, "decimate the result to at most this many faces (100k)"));
  {
    // One size for the atlas and the bake (texture/export.hpp takes both).
    Entry e = int_entry(
        "export.resolution", [](Config & c) -> auto& { return c.output.options.atlas.resolution; },
        16, 16384, "baked texture size (4096)");
    e.set = [set = e.set](Config& c, const std::string& v) {
      set(c, v);
      c.output.options.bake.resolution = c.output.options.atlas.resolution;
    };
    t.push_back(std::move(e));
  }
  t.push_back(int_entry(
      "export.gutter", [](Config & c) -> auto& { return c.output.options.atlas.gutter; }, 0, 64,
      "atlas gutter in texels (4)"));
  t.push_back(int_entry(
      "export.padding_passes",
      [](Config & c) -> auto& { return c.output.options.bake.padding_passes; }, 0, 10000,
      "8-neighbour dilation passes into the gutter (100)"));
  return t;
}

}  // namespace

const std::vector<Entry>& entries() {
  static const std::vector<Entry> table = make_entries();
  return table;
}

}  // namespace e3d::config_detail
