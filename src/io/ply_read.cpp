// PLY reader (ASCII, binary little- and big-endian).
//
// Written here rather than through Open3D 0.16, whose PLY reader was checked on these machines
// and found unfit for untrusted input and for our data: it ignores texture coordinates (vertex
// s/t and face texcoord lists both read back as no UVs), it sizes its arrays from the header's
// counts before reading (a 100-byte file claiming 2·10⁹ vertices ends in std::bad_alloc, i.e.
// abort), and its polygon triangulation indexes vertices with unchecked file indices (a quad with
// index 10⁹ is a segmentation fault). This reader checks the header's counts against the file
// size before allocating, reads every value through a bounds-checked cursor and leaves index
// checks to sanitize_mesh().
//
// Read: vertex x y z, nx ny nz, red green blue (uchar, ushort or float), texture coordinates as
// vertex s/t, u/v, texture_u/texture_v or texture_s/texture_t, or per corner as the face list
// `texcoord` (MeshLab); faces as the list vertex_indices / vertex_index, polygons fan-triangulated;
// the texture named by a `comment TextureFile <name>` line (MeshLab), relative to the PLY.
// PLY texture coordinates have v upward, like OBJ; they are flipped to our v-down convention.

#include <algorithm>
#include <charconv>
#include <cstring>
#include <limits>
#include <optional>
#include <system_error>

#include "core/error.hpp"
#include "io/io_common.hpp"
#include "io/mesh_io.hpp"
#include "io/model_folder.hpp"

namespace e3d {

namespace fs = std::filesystem;
using io_detail::add_warning;

namespace {

constexpr std::size_t kMaxHeaderBytes = std::size_t{1} << 20;

enum class Format { kAscii, kLittle, kBig };
enum class Type { kInt8, kUInt8, kInt16, kUInt16, kInt32, kUInt32, kFloat32, kFloat64 };

std::optional<Type> parse_type(const std::string& s) {
  if (s == "char" || s == "int8") return Type::kInt8;
  if (s == "uchar" || s == "uint8") return Type::kUInt8;
  if (s == "short" || s == "int16") return Type::kInt16;
  if (s == "ushort" || s == "uint16") return Type::kUInt16;
  if (s == "int" || s == "int32") return Type::kInt32;
  if (s == "uint" || s == "uint32") return Type::kUInt32;
  if (s == "float" || s == "float32") return Type::kFloat32;
  if (s == "double" || s == "float64") return Type::kFloat64;
  return std::nullopt;
}

std::size_t type_size(Type t) {
  switch (t) {
    case Type::kInt8:
    case Type::kUInt8:
      return 1;
    case Type::kInt16:
    case Type::kUInt16:
      return 2;
    case Type::kInt32:
    case Type::kUInt32:
    case Type::kFloat32:
      return 4;
    case Type::kFloat64:
      return 8;
  }
  return 1;
}

struct Property {
  std::string name;
  bool is_list = false;
  Type count_type = Type::kUInt8;
  Type type = Type::kFloat32;
};

struct Element {
  std::string name;
  std::size_t count = 0;
  std::vector<Property> properties;
};

struct Header {
  Format format = Format::kAscii;
  std::vector<Element> elements;
  std::vector<std::string> texture_files;
  std::size_t body_offset = 0;
};

std::vector<std::string> split_words(const std::string& line) {
  std::vector<std::string> words;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    const std::size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t' && line[i] != '\r') ++i;
    if (i > start) words.push_back(line.substr(start, i - start));
  }
  return words;
}

Header parse_header(const std::vector<std::uint8_t>& bytes, const std::string& source) {
  auto bad = [&](const std::string& what) -> InputError {
    return InputError(source + ": not a valid PLY file: " + what);
  };
  if (bytes.size() < 4 || std::memcmp(bytes.data(), "ply", 3) != 0 ||
      (bytes[3] != '\n' && bytes[3] != '\r')) {
    throw bad("it does not start with 'ply'");
  }
  Header h;
  std::size_t pos = 0;
  bool have_format = false, done = false;
  while (!done) {
    if (pos >= bytes.size() || pos > kMaxHeaderBytes) throw bad("no 'end_header' line");
    const auto* begin = bytes.data() + pos;
    const auto* nl = static_cast<const std::uint8_t*>(std::memchr(begin, '\n', bytes.size() - pos));
    if (nl == nullptr) throw bad("no 'end_header' line (truncated?)");
    std::string line(reinterpret_cast<const char*>(begin), static_cast<std::size_t>(nl - begin));
    pos += line.size() + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::vector<std::string> w = split_words(line);
    if (w.empty()) continue;
    if (w[0] == "ply" || w[0] == "obj_info") continue;
    if (w[0] == "comment") {
      if (w.size() >= 3 && w[1] == "TextureFile") {
        const std::size_t at = line.find("TextureFile") + std::strlen("TextureFile");
        std::string name = line.substr(at);
        const auto b = name.find_first_not_of(" \t");
        h.texture_files.push_back(b == std::string::npos ? "" : name.substr(b));
      }
    } else if (w[0] == "format") {
      if (w.size() < 2) throw bad("malformed format line");
      if (w[1] == "ascii") {
        h.format = Format::kAscii;
      } else if (w[1] == "binary_little_endian") {
        h.format = Format::kLittle;
      } else if (w[1] == "binary_big_endian") {
        h.format = Format::kBig;
      } else {
        throw bad("unknown format '" + w[1] + "'");
      }
      have_format = true;
    } else if (w[0] == "element") {
      if (w.size() != 3) throw bad("malformed element line '" + line + "'");
      Element e;
      e.name = w[1];
      std::uint64_t count = 0;
      const auto r = std::from_chars(w[2].data(), w[2].data() + w[2].size(), count);
      if (r.ec != std::errc{} || r.ptr != w[2].data() + w[2].size()) {
        throw bad("element '" + w[1] + "' has count '" + w[2] + "'");
      }
      e.count = static_cast<std::size_t>(count);
      h.elements.push_back(e);
    } else if (w[0] == "property") {
      if (h.elements.empty()) throw bad("a property comes before any element");
      Property p;
      if (w.size() == 5 && w[1] == "list") {
        const auto ct = parse_type(w[2]);
        const auto t = parse_type(w[3]);
        if (!ct || !t || *ct == Type::kFloat32 || *ct == Type::kFloat64) {
          throw bad("malformed list property '" + line + "'");
        }
        p.is_list = true;
        p.count_type = *ct;
        p.type = *t;
        p.name = w[4];
      } else if (w.size() == 3) {
        const auto t = parse_type(w[1]);
        if (!t) throw bad("unknown property type '" + w[1] + "'");
        p.type = *t;
        p.name = w[2];
      } else {
        throw bad("malformed property line '" + line + "'");
      }
      h.elements.back().properties.push_back(p);
    } else if (w[0] == "end_header") {
      done = true;
    } else {
      throw bad("unknown header line '" + line + "'");
    }
  }
  if (!have_format) throw bad("no format line");
  h.body_offset = pos;

  // Every element needs at least this many bytes: refuse counts the file cannot hold before
  // allocating anything for them.
  const std::size_t body = bytes.size() - pos;
  double needed = 0.0;
  for (const Element& e : h.elements) {
    std::size_t min_bytes = 0;
    for (const Property& p : e.properties) {
      min_bytes += h.format == Format::kAscii ? 2 : type_size(p.is_list ? p.count_type : p.type);
    }
    if (e.properties.empty() && e.count > 0) {
      throw bad("element '" + e.name + "' has no properties");
    }
    needed += static_cast<double>(e.count) * static_cast<double>(min_bytes);
  }
  if (needed > static_cast<double>(body) + 1.0) {
    throw InputError(source + ": the header announces more data than the file holds (" +
                     std::to_string(body) +
                     " bytes after the header); the file is truncated or "
                     "corrupt");
  }
  return h;
}

// Bounds-checked reading of one value at a time.
class Cursor {
 public:
  Cursor(const std::vector<std::uint8_t>& bytes, std::size_t offset, Format format,
         const std::string& source)
      : p_(bytes.data() + offset),
        end_(bytes.data() + bytes.size()),
        format_(format),
        source_(source) {}

  double read(Type t) {
    if (format_ == Format::kAscii) return read_ascii();
    const std::size_t n = type_size(t);
    if (static_cast<std::size_t>(end_ - p_) < n) {
      throw InputError(source_ + ": the file ends before its last element (truncated)");
    }
    std::uint8_t b[8];
    std::memcpy(b, p_, n);
    p_ += n;
    if (format_ == Format::kBig) std::reverse(b, b + n);
    switch (t) {
      case Type::kInt8: {
        std::int8_t v;
        std::memcpy(&v, b, 1);
        return v;
      }
      case Type::kUInt8:
        return b[0];
      case Type::kInt16: {
        std::int16_t v;
        std::memcpy(&v, b, 2);
        return v;
      }
      case Type::kUInt16: {
        std::uint16_t v;
        std::memcpy(&v, b, 2);
        return v;
      }
      case Type::kInt32: {
        std::int32_t v;
        std::memcpy(&v, b, 4);
        return v;
      }
      case Type::kUInt32: {
        std::uint32_t v;
        std::memcpy(&v, b, 4);
        return v;
      }
      case Type::kFloat32: {
        float v;
        std::memcpy(&v, b, 4);
        return v;
      }
      case Type::kFloat64: {
        double v;
        std::memcpy(&v, b, 8);
        return v;
      }
    }
    return 0.0;
  }

 private:
  double read_ascii() {
    while (p_ < end_ && (*p_ == ' ' || *p_ == '\t' || *p_ == '\r' || *p_ == '\n')) ++p_;
    if (p_ >= end_)
      throw InputError(source_ + ": the file ends before its last element (truncated)");
    const char* b = reinterpret_cast<const char*>(p_);
    double v = 0.0;
    const auto r = std::from_chars(b, reinterpret_cast<const char*>(end_), v);
    if (r.ec == std::errc::result_out_of_range) {
      v = std::numeric_limits<double>::infinity();  // left for sanitize_mesh to report
    } else if (r.ec != std::errc{}) {
      std::string token(b, std::min<std::size_t>(20, static_cast<std::size_t>(end_ - p_)));
      token = token.substr(0, token.find_first_of(" \t\r\n"));
      // "nan"/"inf" spellings from_chars does not take are still non-finite, not malformed.
      if (token == "nan" || token == "-nan" || token == "NaN") {
        v = std::numeric_limits<double>::quiet_NaN();
        p_ += token.size();
        return v;
      }
      throw InputError(source_ + ": malformed number '" + token + "' in the PLY data");
    }
    // Skip any remainder of the token (e.g. "1.0f") so that the next read starts cleanly.
    p_ = reinterpret_cast<const std::uint8_t*>(r.ptr);
    while (p_ < end_ && *p_ != ' ' && *p_ != '\t' && *p_ != '\r' && *p_ != '\n') ++p_;
    return v;
  }

  const std::uint8_t* p_;
  const std::uint8_t* end_;
  Format format_;
  const std::string& source_;
};

int to_index(double v) {
  // Out-of-range and negative values become −1, which sanitize_mesh reports as out of range.
  if (!(v >= 0.0) || v > static_cast<double>(std::numeric_limits<int>::max())) return -1;
  return static_cast<int>(v);
}

float color_scale(Type t) {
  switch (t) {
    case Type::kUInt8:
    case Type::kInt8:
      return 1.0f / 255.0f;
    case Type::kUInt16:
    case Type::kInt16:
      return 1.0f / 65535.0f;
    default:
      return 1.0f;
  }
}

}  // namespace

Mesh read_ply(const fs::path& path, ReadReport* report, const ReadOptions& options) {
  const std::string source = path.string();
  const ReadLimits& limits = options.limits;
  const std::vector<std::uint8_t> bytes = io_detail::read_file_bytes(path, limits.max_file_bytes);
  const io_detail::ModelFolder folder(path, options);
  const Header h = parse_header(bytes, source);
  Cursor cur(bytes, h.body_offset, h.format, source);

  Mesh mesh;
  std::vector<Eigen::Vector2f> vertex_uv;
  std::vector<Eigen::Vector2f> corner_uv;  // three per triangle, when faces carry texcoord
  bool have_vertices = false, have_normals = false, have_vertex_uv = false;
  std::size_t small_polygons = 0, bad_texcoord_lists = 0;
  bool faces_have_texcoord = false;

  for (const Element& e : h.elements) {
    if (e.name == "vertex") {
      if (e.count > io_detail::max_vertices(limits)) {
        throw io_detail::over_limit(
            source, "the header declares " + std::to_string(e.count) + " vertices",
            io_detail::max_vertices(limits), "three per face: max_faces, --max-faces");
      }
      // Slots: 0-2 position, 3-5 normal, 6-8 colour, 9-10 uv.
      std::vector<int> slot(e.properties.size(), -1);
      bool has_xyz[3] = {false, false, false};
      bool has_color = false, has_n = false, has_uv = false;
      Type color_type = Type::kUInt8;
      for (std::size_t i = 0; i < e.properties.size(); ++i) {
        const Property& p = e.properties[i];
        if (p.is_list) continue;
        const std::string& n = p.name;
        int s = -1;
        if (n == "x")
          s = 0;
        else if (n == "y")
          s = 1;
        else if (n == "z")
          s = 2;
        else if (n == "nx")
          s = 3;
        else if (n == "ny")
          s = 4;
        else if (n == "nz")
          s = 5;
        else if (n == "red" || n == "r" || n == "diffuse_red")
          s = 6;
        else if (n == "green" || n == "g" || n == "diffuse_green")
          s = 7;
        else if (n == "blue" || n == "b" || n == "diffuse_blue")
          s = 8;
        else if (n == "s" || n == "u" || n == "texture_u" || n == "texture_s")
          s = 9;
        else if (n == "t" || n == "v" || n == "texture_v" || n == "texture_t")
          s = 10;
        slot[i] = s;
        if (s >= 0 && s < 3) has_xyz[s] = true;
        if (s >= 3 && s < 6) has_n = true;
        if (s >= 6 && s < 9) {
          has_color = true;
          color_type = p.type;
        }
        if (s >= 9) has_uv = true;
      }
      if (!(has_xyz[0] && has_xyz[1] && has_xyz[2])) {
        throw InputError(source + ": the vertex element has no x, y, z properties");
      }
      const float cscale = color_scale(color_type);
      mesh.positions.resize(e.count, Eigen::Vector3f::Zero());
      if (has_n) mesh.normals.resize(e.count, Eigen::Vector3f::Zero());
      if (has_color) mesh.colors.resize(e.count, Eigen::Vector3f::Ones());
      if (has_uv) vertex_uv.resize(e.count, Eigen::Vector2f::Zero());
      for (std::size_t v = 0; v < e.count; ++v) {
        for (std::size_t i = 0; i < e.properties.size(); ++i) {
          const Property& p = e.properties[i];
          if (p.is_list) {
            const double n = cur.read(p.count_type);
            if (!(n >= 0.0) || n > 1e9) throw InputError(source + ": malformed list length");
            for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) cur.read(p.type);
            continue;
          }
          const double value = cur.read(p.type);
          const int s = slot[i];
          if (s < 0) continue;
          const auto f = static_cast<float>(value);
          if (s < 3)
            mesh.positions[v][s] = f;
          else if (s < 6)
            mesh.normals[v][s - 3] = f;
          else if (s < 9)
            mesh.colors[v][s - 6] = f * cscale;
          else
            vertex_uv[v][s - 9] = f;
        }
      }
      have_vertices = true;
      have_normals = has_n;
      have_vertex_uv = has_uv;
    } else if (e.name == "face") {
      if (e.count > limits.max_faces) {
        throw io_detail::over_limit(source,
                                    "the header declares " + std::to_string(e.count) + " faces",
                                    limits.max_faces, "max_faces, --max-faces");
      }
      int index_prop = -1, texcoord_prop = -1;
      for (std::size_t i = 0; i < e.properties.size(); ++i) {
        const Property& p = e.properties[i];
        if (p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index")) {
          index_prop = static_cast<int>(i);
        }
        if (p.is_list && p.name == "texcoord") texcoord_prop = static_cast<int>(i);
      }
      if (index_prop < 0) {
        throw InputError(source + ": the face element has no vertex_indices list");
      }
      faces_have_texcoord = texcoord_prop >= 0;
      std::vector<int> poly;
      std::vector<float> tc;
      for (std::size_t f = 0; f < e.count; ++f) {
        poly.clear();
        tc.clear();
        for (std::size_t i = 0; i < e.properties.size(); ++i) {
          const Property& p = e.properties[i];
          if (!p.is_list) {
            cur.read(p.type);
            continue;
          }
          const double n = cur.read(p.count_type);
          if (!(n >= 0.0) || n > 1e9) throw InputError(source + ": malformed list length");
          const auto count = static_cast<std::size_t>(n);
          for (std::size_t k = 0; k < count; ++k) {
            const double value = cur.read(p.type);
            if (static_cast<int>(i) == index_prop) {
              poly.push_back(to_index(value));
            } else if (static_cast<int>(i) == texcoord_prop) {
              tc.push_back(static_cast<float>(value));
            }
          }
        }
        if (poly.size() < 3) {
          ++small_polygons;
          continue;
        }
        const bool tc_ok = tc.size() == 2 * poly.size();
        if (faces_have_texcoord && !tc_ok) ++bad_texcoord_lists;
        for (std::size_t k = 1; k + 1 < poly.size(); ++k) {
          if (mesh.faces.size() >= limits.max_faces) {
            throw io_detail::over_limit(source, "the polygons make more triangles",
                                        limits.max_faces, "max_faces, --max-faces");
          }
          mesh.faces.emplace_back(poly[0], poly[k], poly[k + 1]);
          if (faces_have_texcoord) {
            for (const std::size_t c : {std::size_t{0}, k, k + 1}) {
              corner_uv.push_back(tc_ok ? Eigen::Vector2f(tc[2 * c], 1.0f - tc[2 * c + 1])
                                        : Eigen::Vector2f::Zero());
            }
          }
        }
      }
    } else {
      // Skip elements we do not use (edges, materials, ...), reading them value by value.
      for (std::size_t k = 0; k < e.count; ++k) {
        for (const Property& p : e.properties) {
          if (!p.is_list) {
            cur.read(p.type);
            continue;
          }
          const double n = cur.read(p.count_type);
          if (!(n >= 0.0) || n > 1e9) throw InputError(source + ": malformed list length");
          for (std::size_t i = 0; i < static_cast<std::size_t>(n); ++i) cur.read(p.type);
        }
      }
    }
  }
  if (!have_vertices) throw InputError(source + ": the PLY file has no vertex element");
  if (small_polygons > 0) {
    add_warning(report, source,
                "skipped " + std::to_string(small_polygons) + " faces with fewer than 3 vertices");
  }
  if (bad_texcoord_lists > 0) {
    add_warning(report, source,
                std::to_string(bad_texcoord_lists) +
                    " faces have a texcoord list of the wrong length; their UVs are set to 0");
  }

  if (have_normals) {
    for (auto& n : mesh.normals) n = n.normalized();
    mesh.normal_faces = mesh.faces;
  }
  if (faces_have_texcoord) {
    mesh.uvs = std::move(corner_uv);
    mesh.uv_faces.resize(mesh.faces.size());
    for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
      const int b = static_cast<int>(3 * f);
      mesh.uv_faces[f] = Eigen::Vector3i(b, b + 1, b + 2);
    }
  } else if (have_vertex_uv) {
    mesh.uvs.resize(vertex_uv.size());
    for (std::size_t i = 0; i < vertex_uv.size(); ++i) {
      mesh.uvs[i] = Eigen::Vector2f(vertex_uv[i].x(), 1.0f - vertex_uv[i].y());
    }
    mesh.uv_faces = mesh.faces;
  }

  Material m;
  m.name = "default";
  if (!h.texture_files.empty()) {
    if (h.texture_files.size() > 1) {
      add_warning(report, source,
                  std::to_string(h.texture_files.size()) +
                      " TextureFile comments; only the first texture is used");
    }
    std::string rel = h.texture_files.front();
    std::replace(rel.begin(), rel.end(), '\\', '/');
    m.texture_name = rel;
    const fs::path file =
        folder.resolve(h.texture_files.front(), io_detail::ModelFolder::Kind::kPath,
                       folder.folder(), "comment TextureFile", true);
    std::error_code ec;
    if (!fs::is_regular_file(file, ec)) {
      add_warning(report, source,
                  "texture '" + rel + "' not found beside the PLY file; the mesh is untextured");
    } else {
      m.base_color_texture =
          io_detail::read_texture(file, source + ": texture '" + rel + "'", limits);
    }
  }
  mesh.materials.push_back(std::move(m));

  io_detail::finish_mesh(mesh, path, report);
  return mesh;
}

}  // namespace e3d
