// The variants and assets of `elevate3d benchmark` (pipeline/benchmark.hpp): parsing variant
// names into config overrides, and finding the model files of an assets folder.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <exception>
#include <limits>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "io/mesh_io.hpp"
#include "pipeline/benchmark.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return {};
  const auto e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

std::string valid_variants_text() {
  std::string s;
  for (const std::string& n : default_variant_names()) s += (s.empty() ? "" : ", ") + n;
  return s + " (sdedit-S takes any strength S in (0, 1]), and the loop's instruments identity, " +
         "reference-texture, reference-geometry, reference-full";
}

std::string folder_safe(std::string s) {
  for (char& c : s) {
    const bool ok =
        std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '-' || c == '_' || c == '.';
    if (!ok) c = '_';
  }
  return s;
}

bool is_model_file(const fs::path& p) {
  const std::string ext = lower(p.extension().string());
  return ext == ".obj" || ext == ".gltf" || ext == ".glb" || ext == ".ply";
}

bool is_under(const fs::path& p, const fs::path& root) {
  if (root.empty()) return false;
  std::error_code ec;
  const fs::path a = fs::weakly_canonical(p, ec);
  if (ec) return false;
  const fs::path b = fs::weakly_canonical(root, ec);
  if (ec) return false;
  auto ia = a.begin();
  for (auto ib = b.begin(); ib != b.end(); ++ib, ++ia) {
    if (ib->empty()) continue;  // a trailing separator
    if (ia == a.end() || *ia != *ib) return false;
  }
  return true;
}

}  // namespace

const std::vector<std::string>& default_variant_names() {
  static const std::vector<std::string> names{"full",       "texture-only", "geometry-only",
                                              "sdedit-0.4", "sdedit-0.8",   "nc-sdedit"};
  return names;
}

BenchmarkVariant benchmark_variant(const std::string& name) {
  if (name == "full") return {name, {}};
  if (name == "identity") return {name, {"run.backend=identity"}, true};
  const std::string reference = "run.reference=" + std::string(kHqPlaceholder);
  if (name == "reference-texture") {
    return {name, {"run.backend=reference", reference, "run.texture_only=true"}};
  }
  if (name == "reference-geometry") {
    return {name, {"run.backend=reference", reference, "run.geometry_only=true"}};
  }
  if (name == "reference-full") return {name, {"run.backend=reference", reference}};
  if (name == "texture-only") return {name, {"run.texture_only=true"}};
  if (name == "geometry-only") return {name, {"run.geometry_only=true"}};
  if (name == "nc-sdedit") return {name, {"run.method=nc-sdedit"}};
  const std::string prefix = "sdedit-";
  if (name.rfind(prefix, 0) == 0) {
    const std::string s = name.substr(prefix.size());
    double strength = std::numeric_limits<double>::quiet_NaN();
    std::size_t used = 0;
    try {
      strength = std::stod(s, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == s.size() && !s.empty() && std::isfinite(strength) && strength > 0.0 &&
        strength <= 1.0) {
      return {name, {"run.method=sdedit", "sampler.strength=" + s}};
    }
    throw InputError("benchmark: variant '" + name + "': the SDEdit strength '" + s +
                     "' must be a number in (0, 1], e.g. sdedit-0.4");
  }
  throw InputError("benchmark: unknown variant '" + name +
                   "'; valid variants: " + valid_variants_text());
}

std::vector<BenchmarkVariant> parse_variants(const std::string& list) {
  std::vector<BenchmarkVariant> out;
  std::set<std::string> seen;
  std::stringstream ss(list);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const std::string name = trim(item);
    if (name.empty()) continue;
    if (!seen.insert(name).second) {
      throw InputError("benchmark: variant '" + name + "' is listed twice in --variants");
    }
    out.push_back(benchmark_variant(name));
  }
  if (out.empty()) {
    throw InputError("benchmark: --variants names no variant; valid variants: " +
                     valid_variants_text());
  }
  return out;
}

RefineConfig variant_config(const RefineConfig& base, const BenchmarkVariant& variant,
                            const fs::path& hq) {
  RefineConfig c = base;
  for (std::string o : variant.overrides) {
    const std::size_t at = o.find(kHqPlaceholder);
    if (at != std::string::npos) o.replace(at, std::string(kHqPlaceholder).size(), hq.string());
    apply_override(c, o);
  }
  try {
    validate_config(c);
  } catch (const InputError& e) {
    throw InputError("benchmark: variant '" + variant.name +
                     "' with the given settings: " + e.what());
  }
  return c;
}

std::vector<BenchmarkAsset> find_benchmark_assets(const fs::path& dir, const fs::path& exclude) {
  if (!fs::exists(dir)) {
    throw InputError("benchmark: the assets folder '" + dir.string() + "' does not exist");
  }
  if (!fs::is_directory(dir)) {
    throw InputError("benchmark: '" + dir.string() +
                     "' is not a folder; give a folder of model files (" +
                     supported_mesh_extensions() + ")");
  }
  std::vector<fs::path> files;
  auto scan = [&](const fs::path& d, bool descend) {
    std::vector<fs::path> entries;
    try {
      for (const fs::directory_entry& e : fs::directory_iterator(d)) entries.push_back(e.path());
    } catch (const fs::filesystem_error& e) {
      throw InputError("benchmark: cannot list the folder '" + d.string() +
                       "': " + e.code().message());
    }
    std::sort(entries.begin(), entries.end());
    std::vector<fs::path> subdirs;
    for (const fs::path& p : entries) {
      if (is_under(p, exclude)) continue;
      std::error_code ec;
      if (fs::is_regular_file(p, ec) && is_model_file(p)) {
        files.push_back(p);
      } else if (descend && fs::is_directory(p, ec)) {
        subdirs.push_back(p);
      }
    }
    return subdirs;
  };
  for (const fs::path& sub : scan(dir, true)) scan(sub, false);
  if (files.empty()) {
    throw InputError("benchmark: no model file (" + std::string(supported_mesh_extensions()) +
                     ") in '" + dir.string() + "' or its subfolders");
  }
  std::sort(files.begin(), files.end());

  // Names: the stem; where stems collide, the subfolder and then the extension are added.
  auto stem_of = [](const fs::path& p) { return folder_safe(p.stem().string()); };
  auto with_folder = [&](const fs::path& p) {
    const fs::path rel = p.lexically_relative(dir);
    return rel.has_parent_path() && rel.parent_path() != "."
               ? folder_safe(rel.parent_path().string()) + "-" + stem_of(p)
               : stem_of(p);
  };
  std::map<std::string, int> stems, folders;
  for (const fs::path& p : files) {
    ++stems[stem_of(p)];
    ++folders[with_folder(p)];
  }
  std::vector<BenchmarkAsset> assets;
  for (const fs::path& p : files) {
    std::string name = stem_of(p);
    if (stems[name] > 1) {
      name = with_folder(p);
      if (folders[name] > 1) name += "-" + folder_safe(lower(p.extension().string().substr(1)));
    }
    if (name == "." || name == "..") name = "asset";
    assets.push_back({name, p});
  }
  return assets;
}

}  // namespace e3d
