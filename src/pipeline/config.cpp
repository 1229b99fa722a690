#include "pipeline/config.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>
#include <type_traits>
#include <utility>
#include <vector>

#include "backends/registry.hpp"
#include "core/error.hpp"
#include "pipeline/config_detail.hpp"

namespace e3d {
namespace {

using config_detail::Entry;
using config_detail::entries;

// Levenshtein distance, for "did you mean" in the unknown-key message.
std::size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] != b[j - 1])});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

const Entry& find_entry(const std::string& key) {
  const auto& t = entries();
  for (const auto& e : t) {
    if (e.info.key == key) return e;
  }
  const Entry* best = &t.front();
  std::size_t best_d = std::numeric_limits<std::size_t>::max();
  for (const auto& e : t) {
    const std::size_t d = edit_distance(key, e.info.key);
    if (d < best_d) {
      best_d = d;
      best = &e;
    }
  }
  throw InputError("unknown config key '" + key + "' (did you mean '" + best->info.key +
                   "'? configs/default.yaml lists every key)");
}

std::string section_of(const std::string& key) { return key.substr(0, key.find('.')); }

}  // namespace

const std::vector<ConfigKey>& config_keys() {
  static const std::vector<ConfigKey> keys = [] {
    std::vector<ConfigKey> k;
    for (const auto& e : entries()) k.push_back(e.info);
    return k;
  }();
  return keys;
}

std::string config_value(const RefineConfig& config, const std::string& key) {
  return find_entry(key).get(config);
}

void set_config_value(RefineConfig& config, const std::string& key, const std::string& value) {
  find_entry(key).set(config, value);
}

void apply_override(RefineConfig& config, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw InputError("--set '" + assignment + "': expected key=value, e.g. --set views.tau=0.4");
  }
  set_config_value(config, assignment.substr(0, eq), assignment.substr(eq + 1));
}

RefineConfig parse_config_yaml(const std::string& text, RefineConfig base) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw InputError("config YAML: " + std::string(e.what()));
  }
  if (!root || root.IsNull()) return base;
  if (!root.IsMap()) throw InputError("config YAML: the top level must be a map of sections");
  for (const auto& section : root) {
    // A complex key ("? a: b") is a map or a list, which as<std::string> would throw on.
    if (!section.first.IsScalar()) {
      throw InputError("config YAML: section names must be plain names (a complex key at line " +
                       std::to_string(section.first.Mark().line + 1) + ")");
    }
    const std::string name = section.first.as<std::string>();
    if (!section.second.IsMap()) {
      throw InputError("config YAML: section '" + name + "' must be a map of keys");
    }
    for (const auto& kv : section.second) {
      if (!kv.first.IsScalar()) {
        throw InputError("config YAML: the keys of section '" + name +
                         "' must be plain names (a complex key at line " +
                         std::to_string(kv.first.Mark().line + 1) + ")");
      }
      const std::string key = name + "." + kv.first.as<std::string>();
      if (!kv.second.IsScalar() && !kv.second.IsNull()) {
        throw InputError("config key '" + key + "' must have a single value");
      }
      set_config_value(base, key, kv.second.IsNull() ? std::string() : kv.second.Scalar());
    }
  }
  validate_config(base);
  return base;
}

RefineConfig parse_config_yaml(const std::string& text) {
  // A named default, not a temporary default argument: GCC 12 at -O3 warns (maybe-uninitialized,
  // a false positive) on the destruction of a temporary RefineConfig's nested strings.
  RefineConfig defaults;
  return parse_config_yaml(text, std::move(defaults));
}

void load_config(RefineConfig& config, const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot read the config file '" + path.string() + "'");
  std::ostringstream text;
  text << in.rdbuf();
  try {
    config = parse_config_yaml(text.str(), config);
  } catch (const InputError& e) {
    throw InputError(path.string() + ": " + e.what());
  }
}

std::string config_to_yaml(const RefineConfig& config) {
  std::ostringstream out;
  out << "# elevate3d refine configuration. Every key with its default; see DESIGN.md for the\n"
         "# sources. Override on the command line with --set section.key=value.\n";
  std::string current;
  for (const auto& e : entries()) {
    const std::string section = section_of(e.info.key);
    if (section != current) {
      out << "\n" << section << ":\n";
      current = section;
    }
    const std::string name = e.info.key.substr(section.size() + 1);
    std::string value = e.get(config);
    if (e.info.type == "string") {
      // Quote strings so that YAML keeps them as text (an empty prompt, "yes", "1"), with
      // control characters escaped: a raw line break would be folded into a space on reading.
      std::string q = "\"";
      for (const char ch : value) {
        const auto u = static_cast<unsigned char>(ch);
        if (ch == '"' || ch == '\\') {
          q += '\\';
          q += ch;
        } else if (u < 0x20 || u == 0x7F) {
          constexpr char kHex[] = "0123456789abcdef";
          q += "\\x";
          q += kHex[u >> 4];
          q += kHex[u & 15];
        } else {
          q += ch;
        }
      }
      value = q + "\"";
    }
    out << "  " << name << ": " << value << "  # " << e.info.type << ": " << e.info.doc << "\n";
  }
  return out.str();
}

std::string default_config_yaml() {
  const RefineConfig defaults;  // named: see parse_config_yaml(text)
  return config_to_yaml(defaults);
}

std::string config_keys_help() {
  const RefineConfig defaults;
  std::string out =
      "Config keys (--set KEY=VALUE, or a --config YAML file; the default, the type, what it "
      "is):\n";
  for (const auto& e : entries()) {
    out += "  " + e.info.key + " = " + e.get(defaults) + "  (" + e.info.type + ") " + e.info.doc +
           "\n";
  }
  return out;
}

RemoteOptions remote_options(const RefineConfig& c) {
  RemoteOptions o = c.remote.options;
  o.client.endpoint = c.run.endpoint;
  if (!c.remote.token_env.empty()) {
    const char* token = std::getenv(c.remote.token_env.c_str());
    if (token == nullptr || *token == '\0') {
      throw InputError("config: remote.token_env names the environment variable " +
                       c.remote.token_env + ", which is not set; export it or clear the key");
    }
    o.client.bearer_token = token;
  }
  return o;
}

void validate_config(const RefineConfig& c) {
  if (c.run.backend == "remote" && c.run.endpoint.empty()) {
    throw InputError("config: run.backend = remote needs run.endpoint (http://HOST:PORT)");
  }
  if (c.run.backend == "reference" && c.run.reference.empty()) {
    throw InputError(
        "config: run.backend = reference needs run.reference (the high-quality model, "
        "--reference FILE)");
  }
  if (c.run.texture_only && c.run.geometry_only) {
    throw InputError("config: run.texture_only and run.geometry_only exclude each other");
  }
  if (!(c.views.planner.thresholds.negligible <= c.views.planner.thresholds.minor &&
        c.views.planner.thresholds.minor <= c.views.planner.thresholds.significant)) {
    throw InputError("config: views.negligible ≤ views.minor ≤ views.significant must hold");
  }
  if (c.geometry.filter.low > c.geometry.filter.high) {
    throw InputError("config: geometry.filter_low must not exceed geometry.filter_high");
  }
  if (c.geometry.filter.erosion % 2 == 0 || c.views.planner.mask.close_size % 2 == 0 ||
      c.views.planner.mask.dilate_size % 2 == 0) {
    throw InputError(
        "config: geometry.filter_erosion, views.close and views.dilate must be odd sizes");
  }
  if (c.texture.cos_low >= c.texture.cos_high) {
    throw InputError("config: texture.cos_low must be below texture.cos_high");
  }
  if (c.run.resolution % 16 != 0) {
    throw InputError("config: run.resolution = " + std::to_string(c.run.resolution) +
                     " must be a multiple of 16");
  }
}

}  // namespace e3d
