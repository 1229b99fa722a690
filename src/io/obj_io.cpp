// Wavefront OBJ + MTL: reader on top of tinyobjloader, writer here.
//
// The reader runs tinyobj::LoadObj (what tinyobj::ObjReader wraps) with our own MaterialReader, so
// that every MTL is found relative to the OBJ and every map_Kd relative to the MTL that names it,
// which ObjReader does not tell. Decisions the OBJ format leaves open:
//   - faces that have no vt while others have: they get a UV index to one extra UV (0, 0), and a
//     warning; a file without any vt gives a mesh without UVs;
//   - faces without vn while others have: flat face normals; a file without vn has no normals;
//   - faces without a material (no usemtl, unknown name): a white "default" material;
//   - Kd multiplies map_Kd (the MTL definition) when the MTL gives Kd; a textured material
//     without Kd has factor 1 (tinyobj would substitute 0.6);
//   - alpha is `d` (or 1 − Tr); a dissolve of 0 (invisible) is taken as an exporter's inverted Tr
//     and read as opaque, with a warning;
//   - vertex colours ("v x y z r g b") are kept only when every vertex has them.

#include <tiny_obj_loader.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <exception>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <streambuf>
#include <system_error>

#include "core/atomic_write.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "elevate3d/version.hpp"
#include "io/io_common.hpp"
#include "io/mesh_io.hpp"
#include "io/model_folder.hpp"

namespace e3d {

namespace fs = std::filesystem;
using io_detail::add_warning;

namespace {

// Read-only stream over bytes already in memory (no copy).
class MemoryBuf : public std::streambuf {
 public:
  MemoryBuf(const std::uint8_t* data, std::size_t size) {
    char* p = const_cast<char*>(reinterpret_cast<const char*>(data));
    setg(p, p, p + size);
  }
};

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

// Loads each mtllib relative to the OBJ's directory (confined to it, see ReadOptions) and
// remembers, per material, the directory of the MTL it came from and whether it gave Kd. A
// refused mtllib is kept and thrown once tinyobj has returned (an exception through its parser
// would be caught there as a parse error).
class MtlReader : public tinyobj::MaterialReader {
 public:
  MtlReader(const io_detail::ModelFolder& folder, const ReadLimits& limits)
      : folder_(folder), limits_(limits), obj_dir_(folder.folder()) {}

  bool operator()(const std::string& mat_id, std::vector<tinyobj::material_t>* materials,
                  std::map<std::string, int>* mat_map, std::string* warn,
                  std::string* err) override {
    fs::path mtl;
    std::string content;
    try {
      mtl = folder_.resolve(mat_id, io_detail::ModelFolder::Kind::kPath, obj_dir_, "mtllib");
      std::error_code ec;
      if (!fs::is_regular_file(mtl, ec)) {
        if (warn != nullptr) *warn += "material library '" + mat_id + "' not found\n";
        return false;
      }
      const std::vector<std::uint8_t> bytes =
          io_detail::read_file_bytes(mtl, limits_.max_file_bytes);
      content.assign(bytes.begin(), bytes.end());
    } catch (const InputError&) {
      if (!refused_) refused_ = std::current_exception();
      return false;
    } catch (const IoError& e) {
      if (warn != nullptr) *warn += std::string(e.what()) + "\n";
      return false;
    }
    record_kd(content);
    std::istringstream stream(content);
    const std::size_t before = materials->size();
    tinyobj::LoadMtl(mat_map, materials, &stream, warn, err);
    dirs_.resize(materials->size(), mtl.parent_path());
    for (std::size_t i = before; i < materials->size(); ++i) dirs_[i] = mtl.parent_path();
    return true;
  }

  [[nodiscard]] fs::path dir_of(std::size_t material) const {
    return material < dirs_.size() ? dirs_[material] : obj_dir_;
  }
  [[nodiscard]] bool has_kd(const std::string& material) const {
    return with_kd_.count(material) > 0;
  }
  // Rethrows the first refused mtllib, if any.
  void throw_refusal() const {
    if (refused_) std::rethrow_exception(refused_);
  }

 private:
  void record_kd(const std::string& content) {
    std::istringstream lines(content);
    std::string line, current;
    while (std::getline(lines, line)) {
      const std::string t = trim(line);
      if (t.rfind("newmtl", 0) == 0 && t.size() > 6 &&
          std::isspace(static_cast<unsigned char>(t[6]))) {
        current = trim(t.substr(7));
      } else if (t.rfind("Kd", 0) == 0 && t.size() > 2 &&
                 std::isspace(static_cast<unsigned char>(t[2]))) {
        with_kd_.insert(current);
      }
    }
  }

  const io_detail::ModelFolder& folder_;
  const ReadLimits& limits_;
  fs::path obj_dir_;
  std::exception_ptr refused_;
  std::vector<fs::path> dirs_;
  std::set<std::string> with_kd_;
};

// tinyobjloader parses "nan" and "inf" (and overflowing numbers) as 0, which would hide a
// broken file. This pass finds the `v` lines whose coordinates are not finite numbers and
// returns their vertex ordinals, so that sanitize_mesh() reports them. Only lines holding one of
// the letters of "nan", "inf" or an exponent (which may overflow) are parsed again.
std::vector<std::size_t> non_finite_vertices(const std::vector<std::uint8_t>& bytes) {
  std::vector<std::size_t> out;
  const char* p = reinterpret_cast<const char*>(bytes.data());
  const char* const end = p + bytes.size();
  std::size_t vertex = 0;
  while (p < end) {
    const char* eol =
        static_cast<const char*>(std::memchr(p, '\n', static_cast<std::size_t>(end - p)));
    if (eol == nullptr) eol = end;
    const char* q = p;
    while (q < eol && (*q == ' ' || *q == '\t')) ++q;
    if (eol - q > 2 && q[0] == 'v' && (q[1] == ' ' || q[1] == '\t')) {
      bool suspicious = false;
      for (const char* c = q + 2; c < eol && !suspicious; ++c) {
        suspicious = *c == 'n' || *c == 'N' || *c == 'i' || *c == 'I' || *c == 'e' || *c == 'E';
      }
      if (suspicious) {
        const char* c = q + 2;
        bool bad = false;
        for (int k = 0; k < 3 && !bad; ++k) {
          while (c < eol && (*c == ' ' || *c == '\t')) ++c;
          double v = 0.0;
          const auto r = std::from_chars(c, eol, v);
          if (r.ec == std::errc::result_out_of_range) {
            bad = true;
          } else if (r.ec == std::errc{}) {
            bad = !std::isfinite(v);
            c = r.ptr;
          } else {
            bad = c < eol && *c != '\r';  // a token that is no number at all
          }
        }
        if (bad) out.push_back(vertex);
      }
      ++vertex;
    }
    p = eol + 1;
  }
  return out;
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    line = trim(line);
    if (!line.empty()) out.push_back(line);
  }
  return out;
}

}  // namespace

Mesh read_obj(const fs::path& path, ReadReport* report, const ReadOptions& options) {
  const std::string source = path.string();
  const ReadLimits& limits = options.limits;
  const std::vector<std::uint8_t> bytes = io_detail::read_file_bytes(path, limits.max_file_bytes);
  MemoryBuf buf(bytes.data(), bytes.size());
  std::istream in(&buf);
  const io_detail::ModelFolder folder(path, options);
  MtlReader mtl_reader(folder, limits);

  tinyobj::attrib_t attrib;
  std::vector<tinyobj::shape_t> shapes;
  std::vector<tinyobj::material_t> materials;
  std::string warn, err;
  bool ok = false;
  try {
    ok = tinyobj::LoadObj(&attrib, &shapes, &materials, &warn, &err, &in, &mtl_reader,
                          /*triangulate=*/true, /*default_vcols_fallback=*/false);
  } catch (const std::exception& e) {
    err += e.what();
  }
  mtl_reader.throw_refusal();
  if (!ok) {
    throw InputError(source + ": not a readable OBJ file: " + trim(err));
  }
  for (const std::string& line : lines_of(warn)) {
    // tinyobj reports out-of-range indices as warnings and drops some of those faces itself.
    if (line.find("out of bounds") != std::string::npos ||
        line.find("invalid vertex index") != std::string::npos) {
      throw InputError(source +
                       ": a face refers to a vertex, texture coordinate or normal that "
                       "does not exist (" +
                       line + "); the file is corrupt or truncated");
    }
    add_warning(report, source, line);
  }
  if (!trim(err).empty()) add_warning(report, source, trim(err));

  Mesh mesh;
  const std::size_t nv = attrib.vertices.size() / 3;
  if (nv > io_detail::max_vertices(limits)) {
    throw io_detail::over_limit(source, "the file has " + std::to_string(nv) + " vertices",
                                io_detail::max_vertices(limits),
                                "three per face: max_faces, --max-faces");
  }
  mesh.positions.resize(nv);
  for (std::size_t i = 0; i < nv; ++i) {
    mesh.positions[i] = Eigen::Vector3d(attrib.vertices[3 * i], attrib.vertices[3 * i + 1],
                                        attrib.vertices[3 * i + 2])
                            .cast<float>();
  }
  for (const std::size_t v : non_finite_vertices(bytes)) {
    if (v < nv) mesh.positions[v].x() = std::numeric_limits<float>::quiet_NaN();
  }
  if (!attrib.colors.empty() && attrib.colors.size() == attrib.vertices.size()) {
    mesh.colors.resize(nv);
    for (std::size_t i = 0; i < nv; ++i) {
      mesh.colors[i] =
          Eigen::Vector3d(attrib.colors[3 * i], attrib.colors[3 * i + 1], attrib.colors[3 * i + 2])
              .cast<float>();
    }
  }
  const std::size_t nt = attrib.texcoords.size() / 2;
  mesh.uvs.resize(nt);
  for (std::size_t i = 0; i < nt; ++i) {
    // OBJ's v grows upward; ours (glTF's) downward.
    mesh.uvs[i] = Eigen::Vector2f(static_cast<float>(attrib.texcoords[2 * i]),
                                  static_cast<float>(1.0 - attrib.texcoords[2 * i + 1]));
  }
  const std::size_t nn = attrib.normals.size() / 3;
  mesh.normals.resize(nn);
  for (std::size_t i = 0; i < nn; ++i) {
    mesh.normals[i] =
        Eigen::Vector3d(attrib.normals[3 * i], attrib.normals[3 * i + 1], attrib.normals[3 * i + 2])
            .normalized()
            .cast<float>();
  }

  // Faces. tinyobj marks a missing vt / vn index with -1.
  std::vector<char> face_uv, face_has_normal;
  std::size_t with_uv = 0, with_normal = 0, without_material = 0;
  std::vector<int> tiny_material;
  for (const tinyobj::shape_t& shape : shapes) {
    const auto& idx = shape.mesh.indices;
    std::size_t offset = 0;
    for (std::size_t f = 0; f < shape.mesh.num_face_vertices.size(); ++f) {
      const std::size_t n = shape.mesh.num_face_vertices[f];
      if (n != 3 || offset + 3 > idx.size()) {
        offset += n;
        continue;  // triangulation is on: only malformed input gets here
      }
      if (mesh.faces.size() >= limits.max_faces) {
        throw io_detail::over_limit(source, "the file has more triangles", limits.max_faces,
                                    "max_faces, --max-faces");
      }
      Eigen::Vector3i v, t, nm;
      bool has_t = true, has_n = true;
      for (int k = 0; k < 3; ++k) {
        const tinyobj::index_t& c = idx[offset + static_cast<std::size_t>(k)];
        v[k] = c.vertex_index;
        t[k] = c.texcoord_index;
        nm[k] = c.normal_index;
        has_t = has_t && c.texcoord_index >= 0;
        has_n = has_n && c.normal_index >= 0;
      }
      mesh.faces.push_back(v);
      mesh.uv_faces.push_back(has_t ? t : Eigen::Vector3i(-1, -1, -1));
      mesh.normal_faces.push_back(has_n ? nm : Eigen::Vector3i(-1, -1, -1));
      face_uv.push_back(has_t ? 1 : 0);
      face_has_normal.push_back(has_n ? 1 : 0);
      with_uv += has_t ? 1 : 0;
      with_normal += has_n ? 1 : 0;
      const int m = f < shape.mesh.material_ids.size() ? shape.mesh.material_ids[f] : -1;
      tiny_material.push_back(m >= 0 && static_cast<std::size_t>(m) < materials.size() ? m : -1);
      without_material += tiny_material.back() < 0 ? 1 : 0;
      offset += 3;
    }
  }
  const std::size_t nf = mesh.faces.size();
  if (with_uv == 0) {
    mesh.uvs.clear();
    mesh.uv_faces.clear();
  } else if (with_uv < nf) {
    const auto extra = static_cast<int>(mesh.uvs.size());
    mesh.uvs.emplace_back(0.0f, 0.0f);
    for (std::size_t f = 0; f < nf; ++f) {
      if (!face_uv[f]) mesh.uv_faces[f] = Eigen::Vector3i(extra, extra, extra);
    }
    add_warning(report, source,
                std::to_string(nf - with_uv) + " of " + std::to_string(nf) +
                    " faces have no texture coordinates; they were given UV (0, 0)");
  }
  if (with_normal == 0) {
    mesh.normals.clear();
    mesh.normal_faces.clear();
  } else if (with_normal < nf) {
    // Flat normals need valid vertex indices; out-of-range ones are left for sanitize_mesh.
    for (std::size_t f = 0; f < nf; ++f) {
      if (face_has_normal[f]) continue;
      const bool valid = (mesh.faces[f].array() >= 0).all() &&
                         (mesh.faces[f].array() < static_cast<int>(nv)).all();
      const auto k = static_cast<int>(mesh.normals.size());
      mesh.normals.push_back(valid ? face_normal(mesh, f) : Eigen::Vector3f::UnitZ());
      mesh.normal_faces[f] = Eigen::Vector3i(k, k, k);
    }
  }

  // Materials, textures shared between materials that name the same file.
  std::map<fs::path, std::shared_ptr<const Image>> textures;
  for (std::size_t i = 0; i < materials.size(); ++i) {
    const tinyobj::material_t& tm = materials[i];
    Material m;
    m.name = tm.name;
    float alpha = static_cast<float>(tm.dissolve);
    if (!(alpha > 0.0f)) {
      add_warning(report, source,
                  "material '" + tm.name +
                      "' has dissolve 0 (invisible), most likely an inverted 'Tr'; read as opaque");
      alpha = 1.0f;
    }
    alpha = std::min(alpha, 1.0f);
    const std::string texname = trim(tm.diffuse_texname);
    const bool kd = mtl_reader.has_kd(tm.name) || texname.empty();
    m.base_color_factor =
        kd ? Eigen::Vector4f(static_cast<float>(tm.diffuse[0]), static_cast<float>(tm.diffuse[1]),
                             static_cast<float>(tm.diffuse[2]), alpha)
           : Eigen::Vector4f(1.0f, 1.0f, 1.0f, alpha);
    if (!texname.empty()) {
      m.texture_name = texname;
      const WrapMode wrap = tm.diffuse_texopt.clamp ? WrapMode::kClamp : WrapMode::kRepeat;
      m.wrap_u = m.wrap_v = wrap;
      const fs::path dir = mtl_reader.dir_of(i);
      const fs::path file =
          folder.resolve(texname, io_detail::ModelFolder::Kind::kPath, dir,
                         "map_Kd of material '" + tm.name + "'", /*beside_fallback=*/true);
      std::error_code ec;
      if (!fs::is_regular_file(file, ec)) {
        add_warning(report, source,
                    "material '" + tm.name + "': texture '" + texname + "' not found in '" +
                        dir.string() + "'; using the flat Kd colour");
      } else {
        const fs::path key = fs::weakly_canonical(file, ec);
        if (const auto it = textures.find(key); it != textures.end()) {
          m.base_color_texture = it->second;
        } else {
          m.base_color_texture = io_detail::read_texture(
              file, source + ": material '" + tm.name + "': texture '" + texname + "'", limits);
          textures[key] = m.base_color_texture;
        }
      }
    }
    mesh.materials.push_back(std::move(m));
  }
  int default_material = -1;
  if (without_material > 0 || mesh.materials.empty()) {
    Material m;
    m.name = "default";
    mesh.materials.push_back(m);
    default_material = static_cast<int>(mesh.materials.size()) - 1;
  }
  mesh.face_materials.resize(nf);
  for (std::size_t f = 0; f < nf; ++f) {
    mesh.face_materials[f] = tiny_material[f] >= 0 ? tiny_material[f] : default_material;
  }

  io_detail::finish_mesh(mesh, path, report);
  return mesh;
}

namespace {

// A name usable after `newmtl` / `usemtl`: no whitespace, not empty, unique.
std::vector<std::string> obj_material_names(const std::vector<Material>& materials) {
  std::vector<std::string> names;
  std::set<std::string> used;
  for (std::size_t i = 0; i < materials.size(); ++i) {
    std::string n = materials[i].name;
    for (char& c : n) {
      if (std::isspace(static_cast<unsigned char>(c))) c = '_';
    }
    if (n.empty()) n = "material_" + std::to_string(i);
    std::string unique = n;
    for (int k = 1; used.count(unique) > 0; ++k) unique = n + "_" + std::to_string(k);
    used.insert(unique);
    names.push_back(unique);
  }
  return names;
}

// File names derived from the output's stem, with whitespace replaced (map_Kd keeps the rest of
// the line, but other tools split on spaces).
std::string safe_stem(const fs::path& path) {
  std::string s = path.stem().string();
  for (char& c : s) {
    if (std::isspace(static_cast<unsigned char>(c))) c = '_';
  }
  return s.empty() ? "mesh" : s;
}

void write_text_atomically(const fs::path& target, const std::string& text) {
  write_atomically(target, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw IoError("cannot create '" + tmp.string() + "'");
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    out.flush();
    if (!out) throw IoError("cannot write '" + target.string() + "' (disk full?)");
  });
}

void append_vec(std::string& out, const char* tag, const float* v, int n) {
  out += tag;
  for (int k = 0; k < n; ++k) {
    out += ' ';
    io_detail::append_float(out, v[k]);
  }
  out += '\n';
}

}  // namespace

void write_obj(const fs::path& path, const Mesh& mesh) {
  io_detail::check_writable(mesh, path);
  const fs::path dir = path.parent_path();
  std::error_code ec;
  if (!fs::is_directory(dir.empty() ? fs::path(".") : dir, ec)) {
    throw IoError("cannot write '" + path.string() + "': directory '" + dir.string() +
                  "' does not exist");
  }
  std::vector<Material> materials = mesh.materials;
  if (materials.empty()) materials.emplace_back().name = "default";
  const std::vector<std::string> names = obj_material_names(materials);
  const std::string stem = safe_stem(path);
  const std::string mtl_file = path.stem().string() + ".mtl";

  // Textures: one PNG per distinct image.
  std::map<const Image*, std::string> png_of;
  std::size_t textured = 0;
  for (const Material& m : materials) {
    if (m.base_color_texture && !m.base_color_texture->empty() &&
        png_of.count(m.base_color_texture.get()) == 0) {
      png_of[m.base_color_texture.get()] = "";
      ++textured;
    }
  }
  {
    std::size_t k = 0;
    for (const Material& m : materials) {
      const Image* img = m.base_color_texture.get();
      if (img == nullptr || img->empty() || !png_of[img].empty()) continue;
      png_of[img] =
          textured == 1 ? stem + "_texture.png" : stem + "_texture_" + std::to_string(k++) + ".png";
    }
  }

  std::string mtl = std::string("# elevate3d ") + kVersion + "\n";
  for (std::size_t i = 0; i < materials.size(); ++i) {
    const Material& m = materials[i];
    mtl += "\nnewmtl " + names[i] + "\n";
    append_vec(mtl, "Kd", m.base_color_factor.data(), 3);
    mtl += "Ka 0 0 0\nKs 0 0 0\nillum 1\n";
    const float d = m.base_color_factor[3];
    append_vec(mtl, "d", &d, 1);
    if (const Image* img = m.base_color_texture.get(); img != nullptr && !img->empty()) {
      const bool clamp = m.wrap_u == WrapMode::kClamp && m.wrap_v == WrapMode::kClamp;
      mtl += std::string("map_Kd ") + (clamp ? "-clamp on " : "") + png_of[img] + "\n";
    }
  }

  std::string obj;
  obj.reserve(mesh.positions.size() * 40 + mesh.faces.size() * 40);
  obj += std::string("# elevate3d ") + kVersion + "\n";
  obj += "mtllib ";
  for (char c : mtl_file) {
    if (c == ' ') obj += '\\';  // tinyobjloader's escape for spaces in mtllib
    obj += c;
  }
  obj += '\n';
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    if (mesh.has_colors()) {
      float v[6] = {mesh.positions[i].x(), mesh.positions[i].y(), mesh.positions[i].z(),
                    mesh.colors[i].x(),    mesh.colors[i].y(),    mesh.colors[i].z()};
      append_vec(obj, "v", v, 6);
    } else {
      append_vec(obj, "v", mesh.positions[i].data(), 3);
    }
  }
  for (const Eigen::Vector2f& t : mesh.uvs) {
    const float v[2] = {t.x(), 1.0f - t.y()};  // back to OBJ's upward v
    append_vec(obj, "vt", v, 2);
  }
  for (const Eigen::Vector3f& n : mesh.normals) append_vec(obj, "vn", n.data(), 3);
  int current = -1;
  const bool uv = mesh.has_uvs(), nrm = mesh.has_normals();
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    const int m = mesh.material_of(f);
    if (m != current) {
      obj += "usemtl " + names[static_cast<std::size_t>(m)] + "\n";
      current = m;
    }
    obj += 'f';
    for (int k = 0; k < 3; ++k) {
      obj += ' ';
      obj += std::to_string(mesh.faces[f][k] + 1);
      if (uv || nrm) {
        obj += '/';
        if (uv) obj += std::to_string(mesh.uv_faces[f][k] + 1);
        if (nrm) {
          obj += '/';
          obj += std::to_string(mesh.normal_faces[f][k] + 1);
        }
      }
    }
    obj += '\n';
  }

  // Dependencies first, the OBJ last: a reader never finds an OBJ whose MTL or PNG is missing.
  for (const auto& [img, name] : png_of) write_image(dir / name, *img, BitDepth::k8);
  write_text_atomically(dir / mtl_file, mtl);
  write_text_atomically(path, obj);
}

}  // namespace e3d
