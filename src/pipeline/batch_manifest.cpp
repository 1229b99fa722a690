// The manifest, the shards and the input fingerprint of `elevate3d batch` (pipeline/batch.hpp).
#include <algorithm>
#include <array>
#include <cctype>
#include <cstdio>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "pipeline/batch.hpp"

namespace e3d {
namespace {

namespace fs = std::filesystem;

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return {};
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string folder_safe(std::string s) {
  for (char& c : s) {
    const bool ok =
        std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '-' || c == '_' || c == '.';
    if (!ok) c = '_';
  }
  if (s.empty() || s == "." || s == "..") s = "object";
  return s;
}

// One CSV record (RFC 4180 quoting within the line; a manifest's fields hold no line breaks).
std::vector<std::string> csv_fields(const std::string& line, const std::string& where) {
  std::vector<std::string> out;
  std::string field;
  bool quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        field += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        field += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      out.push_back(trim(field));
      field.clear();
    } else {
      field += c;
    }
  }
  if (quoted) throw InputError(where + ": a quoted field is not closed (\")");
  out.push_back(trim(field));
  return out;
}

// Space-separated fields; double quotes group (prompt="a red cow"), \" is a quote.
std::vector<std::string> text_fields(const std::string& line, const std::string& where) {
  std::vector<std::string> out;
  std::string field;
  bool quoted = false, any = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (c == '\\' && i + 1 < line.size() && line[i + 1] == '"') {
      field += '"';
      any = true;
      ++i;
    } else if (c == '"') {
      quoted = !quoted;
      any = true;
    } else if (!quoted && (c == ' ' || c == '\t' || c == '\r')) {
      if (any) out.push_back(field);
      field.clear();
      any = false;
    } else {
      field += c;
      any = true;
    }
  }
  if (quoted) throw InputError(where + ": a quoted field is not closed (\")");
  if (any) out.push_back(field);
  return out;
}

// Applies `key=value` of an entry: id, prompt, path, or a config key (checked on a scratch
// config, so that a bad value names the line now rather than fails the object later).
void set_field(BatchObject& o, const std::string& key, const std::string& value,
               const std::string& where) {
  if (key == "id") {
    o.id = value;
  } else if (key == "prompt" || key == "run.prompt") {
    o.prompt = value;
  } else if (key == "path") {
    o.path = value;
  } else {
    RefineConfig scratch;
    try {
      set_config_value(scratch, key, value);
    } catch (const InputError& e) {
      throw InputError(where + ": " + e.what());
    }
    o.overrides.push_back(key + "=" + value);
  }
}

void add_settings(BatchObject& o, const std::string& text, const std::string& where) {
  std::string t = text;
  std::replace(t.begin(), t.end(), ';', ' ');
  for (const std::string& f : text_fields(t, where)) {
    const std::size_t eq = f.find('=');
    if (eq == std::string::npos || eq == 0) {
      throw InputError(where + ": setting '" + f + "' is not key=value");
    }
    set_field(o, f.substr(0, eq), f.substr(eq + 1), where);
  }
}

std::vector<BatchObject> read_list(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw IoError("batch: cannot read the manifest '" + file.string() + "'");
  const bool csv = lower(file.extension().string()) == ".csv";
  std::vector<BatchObject> out;
  std::vector<std::string> header;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    const std::string where = file.filename().string() + " line " + std::to_string(number);
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    BatchObject o;
    o.where = where;
    if (csv) {
      const std::vector<std::string> f = csv_fields(t, where);
      if (header.empty()) {
        header = f;
        if (std::find(header.begin(), header.end(), "path") == header.end()) {
          throw InputError(where +
                           ": the CSV header names no 'path' column (columns: path, "
                           "id, prompt, settings, or a config key such as "
                           "run.resolution)");
        }
        continue;
      }
      if (f.size() > header.size()) {
        throw InputError(where + ": " + std::to_string(f.size()) + " fields, the header has " +
                         std::to_string(header.size()));
      }
      for (std::size_t i = 0; i < f.size(); ++i) {
        if (f[i].empty()) continue;
        if (header[i] == "settings") {
          add_settings(o, f[i], where);
        } else {
          set_field(o, header[i], f[i], where);
        }
      }
    } else {
      const std::vector<std::string> f = text_fields(t, where);
      o.path = f.front();
      for (std::size_t i = 1; i < f.size(); ++i) {
        const std::size_t eq = f[i].find('=');
        if (eq == std::string::npos || eq == 0) {
          throw InputError(where + ": '" + f[i] + "' is not key=value (after the path: id=ID, " +
                           "prompt=TEXT or a config key such as run.resolution=256)");
        }
        set_field(o, f[i].substr(0, eq), f[i].substr(eq + 1), where);
      }
    }
    if (o.path.empty()) throw InputError(where + ": no model path");
    if (o.path.is_relative()) o.path = file.parent_path() / o.path;
    std::error_code ec;
    if (!fs::is_regular_file(o.path, ec)) {
      throw InputError(where + ": the model file '" + o.path.string() +
                       "' does not exist (relative paths are relative to the manifest's folder)");
    }
    if (o.id.empty()) o.id = o.path.stem().string();
    o.id = folder_safe(o.id);
    out.push_back(std::move(o));
  }
  return out;
}

// The references of a model file to other files (relative to its folder).
std::vector<std::string> referenced_files(const fs::path& model) {
  std::vector<std::string> refs;
  const std::string ext = lower(model.extension().string());
  std::ifstream in(model, std::ios::binary);
  if (ext == ".gltf") {
    try {
      const nlohmann::json j = nlohmann::json::parse(in);
      for (const char* list : {"buffers", "images"}) {
        if (!j.contains(list) || !j[list].is_array()) continue;
        for (const nlohmann::json& e : j[list]) {
          if (!e.contains("uri") || !e["uri"].is_string()) continue;
          const std::string uri = e["uri"].get<std::string>();
          if (uri.rfind("data:", 0) != 0) refs.push_back(uri);
        }
      }
    } catch (const nlohmann::json::exception&) {
      // A damaged file: loading it reports the problem; its bytes alone are hashed.
    }
  } else if (ext == ".obj" || ext == ".mtl") {
    std::string line;
    while (std::getline(in, line)) {
      std::istringstream ls(line);
      std::string key;
      ls >> key;
      const bool lib = ext == ".obj" && key == "mtllib";
      const bool map = ext == ".mtl" && (key.rfind("map_", 0) == 0 || key == "bump" ||
                                         key == "disp" || key == "norm" || key == "refl");
      if (!lib && !map) continue;
      std::string last, word;
      while (ls >> word) last = word;  // options (-bm 1) come before the file name
      if (!last.empty()) refs.push_back(last);
    }
  }
  return refs;
}

constexpr std::uint64_t kFnvOffset = 1469598103934665603ull;

std::uint64_t fnv(std::uint64_t h, const char* data, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i)
    h = (h ^ static_cast<unsigned char>(data[i])) * 1099511628211ull;
  return h;
}

std::uint64_t hash_file(std::uint64_t h, const fs::path& file, const std::string& name) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return h;
  h = fnv(h, name.data(), name.size() + 1);
  std::array<char, 1 << 16> buf{};
  while (in) {
    in.read(buf.data(), buf.size());
    h = fnv(h, buf.data(), static_cast<std::size_t>(in.gcount()));
  }
  return h;
}

std::optional<long long> parse_int(const std::string& text) {
  try {
    std::size_t used = 0;
    const long long v = std::stoll(text, &used);
    if (used == text.size()) return v;
  } catch (const std::exception&) {
  }
  return std::nullopt;
}

long long env_int(const std::function<std::optional<std::string>(const std::string&)>& env,
                  const std::string& name, long long fallback) {
  const std::optional<std::string> v = env(name);
  if (!v || v->empty()) return fallback;
  const std::optional<long long> n = parse_int(*v);
  if (!n) throw InputError("batch: " + name + "='" + *v + "' is not an integer");
  return *n;
}

BatchShard checked(long long index, long long count, std::string source) {
  if (count < 1) throw InputError("batch: the shard count must be at least 1 (" + source + ")");
  if (index < 0 || index >= count) {
    throw InputError("batch: shard index " + std::to_string(index) + " is outside 0 … " +
                     std::to_string(count - 1) + " (" + source + ")");
  }
  return {static_cast<int>(index), static_cast<int>(count), std::move(source)};
}

}  // namespace

BatchManifest read_batch_manifest(const fs::path& manifest, const fs::path& exclude) {
  std::error_code ec;
  if (!fs::exists(manifest, ec)) {
    throw InputError("batch: the manifest '" + manifest.string() +
                     "' does not exist (give a folder of models, or a .csv or text file listing "
                     "them)");
  }
  BatchManifest m;
  m.source = manifest;
  if (fs::is_directory(manifest, ec)) {
    for (const BenchmarkAsset& a : find_benchmark_assets(manifest, exclude)) {
      BatchObject o;
      o.id = a.name;
      o.path = a.path;
      o.where = manifest.string();
      m.objects.push_back(std::move(o));
    }
    return m;
  }
  m.objects = read_list(manifest);
  if (m.objects.empty()) {
    throw InputError("batch: the manifest '" + manifest.string() + "' lists no object");
  }
  std::map<std::string, std::string> seen;
  for (const BatchObject& o : m.objects) {
    const auto [it, fresh] = seen.emplace(o.id, o.where);
    if (!fresh) {
      throw InputError("batch: id '" + o.id + "' is used by " + it->second + " and " + o.where +
                       "; give one of them another id (id=NAME)");
    }
  }
  return m;
}

BatchShard resolve_shard(const std::string& flag,
                         const std::function<std::optional<std::string>(const std::string&)>& env) {
  if (!flag.empty()) {
    const std::size_t slash = flag.find('/');
    const std::optional<long long> i =
        slash == std::string::npos ? std::nullopt : parse_int(flag.substr(0, slash));
    const std::optional<long long> n =
        slash == std::string::npos ? std::nullopt : parse_int(flag.substr(slash + 1));
    if (!i || !n) {
      throw InputError("batch: --shard '" + flag + "' is not INDEX/COUNT (e.g. 0/4)");
    }
    return checked(*i, *n, "--shard " + flag);
  }
  if (const std::optional<std::string> id = env("SLURM_ARRAY_TASK_ID"); id && !id->empty()) {
    const std::optional<std::string> count = env("SLURM_ARRAY_TASK_COUNT");
    if (!count || count->empty()) {
      throw InputError(
          "batch: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not; give --shard "
          "INDEX/COUNT");
    }
    const long long task = env_int(env, "SLURM_ARRAY_TASK_ID", 0);
    const long long min = env_int(env, "SLURM_ARRAY_TASK_MIN", 0);
    const long long step = env_int(env, "SLURM_ARRAY_TASK_STEP", 1);
    const long long n = env_int(env, "SLURM_ARRAY_TASK_COUNT", 1);
    if (step < 1) throw InputError("batch: SLURM_ARRAY_TASK_STEP must be at least 1");
    if ((task - min) % step != 0) {
      throw InputError("batch: SLURM_ARRAY_TASK_ID " + std::to_string(task) +
                       " is not on the array's step");
    }
    return checked((task - min) / step, n,
                   "SLURM_ARRAY_TASK_ID=" + *id + ", SLURM_ARRAY_TASK_COUNT=" + *count);
  }
  if (const std::optional<std::string> idx = env("JOB_COMPLETION_INDEX"); idx && !idx->empty()) {
    const std::optional<std::string> count = env(kShardCountEnv);
    if (!count || count->empty()) {
      throw InputError(std::string("batch: JOB_COMPLETION_INDEX is set (a Kubernetes Indexed "
                                   "Job) but ") +
                       kShardCountEnv +
                       " is not; set it to the Job's spec.completions, or give --shard");
    }
    return checked(env_int(env, "JOB_COMPLETION_INDEX", 0), env_int(env, kShardCountEnv, 1),
                   "JOB_COMPLETION_INDEX=" + *idx + ", " + kShardCountEnv + "=" + *count);
  }
  return {0, 1, "no --shard, SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX: one shard, every object"};
}

int shard_of(const std::string& id, int count) {
  const std::uint64_t h = fnv(kFnvOffset, id.data(), id.size());
  return static_cast<int>(h % static_cast<std::uint64_t>(std::max(1, count)));
}

std::string input_fingerprint(const fs::path& model) {
  {
    std::ifstream probe(model, std::ios::binary);
    if (!probe) throw IoError("batch: cannot read the model file '" + model.string() + "'");
  }
  std::uint64_t h = hash_file(kFnvOffset, model, model.filename().string());
  std::set<std::string> done;
  std::vector<std::pair<fs::path, std::string>> pending;  // (file, name relative to the model)
  for (const std::string& r : referenced_files(model))
    pending.emplace_back(model.parent_path() / r, r);
  while (!pending.empty()) {
    const auto [file, name] = pending.back();
    pending.pop_back();
    if (!done.insert(name).second) continue;
    h = hash_file(h, file, name);
    if (lower(file.extension().string()) == ".mtl") {
      for (const std::string& r : referenced_files(file)) {
        pending.emplace_back(file.parent_path() / r,
                             (fs::path(name).parent_path() / r).generic_string());
      }
    }
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

}  // namespace e3d
