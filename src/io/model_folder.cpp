#include "io/model_folder.hpp"

#include <algorithm>
#include <cctype>
#include <system_error>

#include "core/error.hpp"

namespace e3d::io_detail {

namespace fs = std::filesystem;

namespace {

// Both absolute and lexically normal: `p` is `folder` or below it.
bool lexically_inside(const fs::path& p, const fs::path& folder) {
  const fs::path rel = p.lexically_relative(folder);
  return !rel.empty() && *rel.begin() != "..";
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// For messages: references can be long (a hostile file may write megabytes).
std::string shown(const std::string& s) { return s.size() <= 200 ? s : s.substr(0, 200) + "..."; }

bool is_file(const fs::path& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}

}  // namespace

std::optional<std::string> decode_uri(const std::string& uri) {
  std::string out;
  out.reserve(uri.size());
  for (std::size_t i = 0; i < uri.size(); ++i) {
    const char c = uri[i];
    if (c == '+') {
      out += ' ';
    } else if (c == '%') {
      if (i + 2 >= uri.size()) return std::nullopt;
      const int hi = hex_value(uri[i + 1]);
      const int lo = hex_value(uri[i + 2]);
      if (hi < 0 || lo < 0 || (hi == 0 && lo == 0)) return std::nullopt;
      out += static_cast<char>(hi * 16 + lo);
      i += 2;
    } else {
      out += c;
    }
  }
  return out;
}

std::string uri_scheme(const std::string& uri) {
  if (uri.empty() || !std::isalpha(static_cast<unsigned char>(uri[0]))) return "";
  for (std::size_t i = 1; i < uri.size(); ++i) {
    const auto c = static_cast<unsigned char>(uri[i]);
    if (c == ':') {
      std::string scheme = uri.substr(0, i);
      std::transform(scheme.begin(), scheme.end(), scheme.begin(),
                     [](unsigned char x) { return static_cast<char>(std::tolower(x)); });
      return scheme;
    }
    if (!std::isalnum(c) && c != '+' && c != '-' && c != '.') return "";
  }
  return "";
}

ModelFolder::ModelFolder(const fs::path& model, const ReadOptions& options)
    : model_(model), confined_(!options.allow_external_files) {
  std::error_code ec;
  folder_ = fs::absolute(model.parent_path().empty() ? fs::path(".") : model.parent_path(), ec)
                .lexically_normal();
  if (!ec) canonical_folder_ = fs::canonical(folder_, ec);
  if (ec) {
    throw IoError("cannot resolve the folder of '" + model.string() + "': " + ec.message());
  }
  // lexically_normal keeps a trailing separator ("a/b/" for "a/b/."); relative paths need none.
  if (!folder_.has_filename()) folder_ = folder_.parent_path();
}

bool ModelFolder::contains(const fs::path& path) const {
  if (!confined_) return true;
  std::error_code ec;
  const fs::path abs = fs::absolute(path, ec).lexically_normal();
  if (ec || !lexically_inside(abs, folder_)) return false;
  // Symbolic links in the part that exists are resolved; the rest is taken as written.
  const fs::path real = fs::weakly_canonical(abs, ec);
  return !ec && lexically_inside(real, canonical_folder_);
}

void ModelFolder::refuse(const std::string& what, const std::string& reference,
                         const std::string& reason) const {
  throw InputError(model_.string() + ": " + what + " '" + shown(reference) + "' " + reason +
                   "; a model's files are read only inside its folder '" + folder_.string() +
                   "' (--allow-external-files, or the read option allow_external_files, follows "
                   "references anywhere)");
}

fs::path ModelFolder::resolve(const std::string& reference, Kind kind, const fs::path& base,
                              const std::string& what, bool beside_fallback) const {
  std::error_code ec;
  const fs::path dir = base.is_absolute() ? base : fs::absolute(base, ec);
  std::string p = reference;
  if (kind == Kind::kUri) {
    if (confined_) {
      const std::string scheme = uri_scheme(reference);
      if (scheme.size() == 1) refuse(what, reference, "is an absolute Windows path");
      if (!scheme.empty()) {
        refuse(what, reference,
               "is a URI with the scheme '" + scheme +
                   ":'; only relative references and data: URIs are read");
      }
    }
    const std::optional<std::string> decoded = decode_uri(reference);
    if (!decoded && confined_) {
      refuse(what, reference,
             "has a malformed percent-escape ('%' not followed by two hex digits)");
    }
    p = decoded.value_or(reference);
  }
  std::replace(p.begin(), p.end(), '\\', '/');
  const bool drive = p.size() >= 2 && std::isalpha(static_cast<unsigned char>(p[0])) && p[1] == ':';
  const bool absolute = (!p.empty() && p[0] == '/') || drive;
  // Exporters write absolute texture paths of their own machine; the file is often shipped beside.
  const auto beside = [&](const fs::path& file) -> std::optional<fs::path> {
    if (!beside_fallback || !file.has_filename()) return std::nullopt;
    const fs::path b = (dir / file.filename()).lexically_normal();
    if (is_file(b) && contains(b)) return b;
    return std::nullopt;
  };
  if (absolute) {
    const fs::path file(p);
    if (!confined_) {
      if (is_file(file)) return file;
      return beside(file).value_or(file);
    }
    if (const auto b = beside(file)) return *b;
    refuse(what, reference, "is an absolute path");
  }
  const fs::path joined = (dir / p).lexically_normal();
  if (confined_) {
    if (!lexically_inside(joined, folder_)) {
      refuse(what, reference, "leads out of the model's folder through '..'");
    }
    if (!contains(joined)) {
      refuse(what, reference,
             "leads through a symbolic link to '" + fs::weakly_canonical(joined, ec).string() +
                 "', outside the model's folder");
    }
  }
  if (!is_file(joined)) {
    if (const auto b = beside(joined)) return *b;
  }
  return joined;
}

}  // namespace e3d::io_detail
