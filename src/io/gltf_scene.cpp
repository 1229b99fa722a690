// glTF 2.0 reader, the scene walk: a model tinygltf parsed (and gltf_read.cpp loaded) → Mesh.
// Materials and base-colour textures, primitives (every accessor read through the validated views
// of gltf_accessors.hpp), node transforms composed down the hierarchy. Images are not decoded by
// tinygltf: base-colour textures are decoded here with e3d::decode_image, from bytes whose bounds
// were checked.

#include "io/gltf_scene.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <optional>
#include <span>

#include "core/error.hpp"
#include "core/image_io.hpp"
#include "io/gltf_accessors.hpp"
#include "io/io_common.hpp"

namespace e3d::io_detail {

namespace {

struct Prim {
  int mesh = 0;
  int index = 0;
};

struct MaterialInfo {
  int texcoord = 0;                             // TEXCOORD_<n> the base-colour texture uses
  std::optional<Eigen::Matrix3f> uv_transform;  // KHR_texture_transform, if any
};

class GltfReader {
 public:
  GltfReader(const tinygltf::Model& model, const ImageStash& stash, std::string source,
             const ReadLimits& limits, ReadReport* report)
      : model_(model),
        accessors_(model, source, max_vertices(limits)),
        stash_(stash),
        source_(std::move(source)),
        limits_(limits),
        report_(report) {}

  Mesh read();

 private:
  [[noreturn]] void fail(const std::string& message) const {
    throw InputError(source_ + ": " + message);
  }
  void warn(const std::string& message) { add_warning(report_, source_, message); }

  void convert_materials();
  std::shared_ptr<const Image> texture_image(int texture_index, const std::string& material,
                                             Material& out);
  void add_primitive(const Prim& p, const Eigen::Matrix4d& world);
  void traverse(const std::vector<int>& roots);
  int default_material();

  const tinygltf::Model& model_;
  GltfAccessors accessors_;
  const ImageStash& stash_;
  std::string source_;
  const ReadLimits& limits_;
  ReadReport* report_;

  Mesh mesh_;
  std::vector<MaterialInfo> material_info_;
  int default_material_ = -1;
  std::map<int, std::shared_ptr<const Image>> images_;  // glTF image index → decoded texture

  // Per-vertex attributes gathered alongside mesh_.positions, and which faces came without
  // normals (they get flat normals if other primitives have normals).
  std::vector<Eigen::Vector2f> uvs_;
  std::vector<Eigen::Vector3f> normals_;
  std::vector<Eigen::Vector3f> colors_;
  std::vector<char> face_has_normal_;
  bool any_uv_ = false, any_normal_ = false, any_color_ = false;
  std::size_t textured_faces_without_uv_ = 0;
  std::size_t skipped_points_lines_ = 0, skipped_no_position_ = 0, skipped_unknown_mode_ = 0;
  std::size_t trailing_indices_ = 0;
};

WrapMode wrap_mode(int gl, bool& unknown) {
  switch (gl) {
    case TINYGLTF_TEXTURE_WRAP_REPEAT:
      return WrapMode::kRepeat;
    case TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE:
      return WrapMode::kClamp;
    case TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT:
      return WrapMode::kMirror;
    default:
      unknown = true;
      return WrapMode::kRepeat;
  }
}

bool number_array(const tinygltf::Value& v, std::size_t n, float* out) {
  if (!v.IsArray() || v.ArrayLen() != n) return false;
  for (std::size_t i = 0; i < n; ++i) {
    const tinygltf::Value& e = v.Get(static_cast<int>(i));
    if (!e.IsNumber()) return false;
    out[i] = static_cast<float>(e.GetNumberAsDouble());
  }
  return true;
}

std::shared_ptr<const Image> GltfReader::texture_image(int texture_index,
                                                       const std::string& material, Material& out) {
  if (texture_index < 0 || static_cast<std::size_t>(texture_index) >= model_.textures.size()) {
    fail("material '" + material + "' uses texture " + std::to_string(texture_index) +
         ", but the file has " + std::to_string(model_.textures.size()));
  }
  const tinygltf::Texture& tex = model_.textures[static_cast<std::size_t>(texture_index)];
  if (tex.sampler >= 0) {
    if (static_cast<std::size_t>(tex.sampler) >= model_.samplers.size()) {
      fail("texture " + std::to_string(texture_index) + " uses sampler " +
           std::to_string(tex.sampler) + ", but the file has " +
           std::to_string(model_.samplers.size()));
    }
    const tinygltf::Sampler& s = model_.samplers[static_cast<std::size_t>(tex.sampler)];
    bool unknown = false;
    out.wrap_u = wrap_mode(s.wrapS, unknown);
    out.wrap_v = wrap_mode(s.wrapT, unknown);
    if (unknown) {
      warn("sampler " + std::to_string(tex.sampler) + " has an unknown wrap mode; using REPEAT");
    }
  }
  int source = tex.source;
  if (source < 0) {
    // EXT_texture_webp keeps the image index in the extension; OpenCV can decode WebP.
    const auto it = tex.extensions.find("EXT_texture_webp");
    if (it != tex.extensions.end() && it->second.Has("source") &&
        it->second.Get("source").IsInt()) {
      source = it->second.Get("source").GetNumberAsInt();
    }
  }
  if (source < 0) {
    warn("material '" + material + "': texture " + std::to_string(texture_index) +
         " has no image this reader can decode; using the flat base colour");
    return nullptr;
  }
  if (static_cast<std::size_t>(source) >= model_.images.size()) {
    fail("texture " + std::to_string(texture_index) + " uses image " + std::to_string(source) +
         ", but the file has " + std::to_string(model_.images.size()));
  }
  const tinygltf::Image& img = model_.images[static_cast<std::size_t>(source)];
  std::string label = !img.name.empty()  ? img.name
                      : !img.uri.empty() ? img.uri
                                         : "image" + std::to_string(source);
  if (label.size() > 200) label = label.substr(0, 200) + "...";  // data URIs
  out.texture_name = label;
  if (const auto it = images_.find(source); it != images_.end()) return it->second;

  const std::string what =
      source_ + ": texture image " + std::to_string(source) + " ('" + label + "')";
  std::span<const std::uint8_t> bytes;
  if (img.bufferView >= 0) {
    const ElementView v =
        accessors_.view(img.bufferView, 0, 1, 1, false, "image " + std::to_string(source));
    const auto& bv = model_.bufferViews[static_cast<std::size_t>(img.bufferView)];
    bytes = std::span<const std::uint8_t>(v.data, bv.byteLength);
  } else if (const auto it = stash_.bytes.find(source); it != stash_.bytes.end()) {
    bytes = it->second;
  } else {
    warn("texture image '" + label + "' of material '" + material +
         "' could not be loaded (missing file?); using the flat base colour");
    images_[source] = nullptr;
    return nullptr;
  }
  auto decoded = decode_texture(bytes, what, limits_);
  images_[source] = decoded;
  return decoded;
}

void GltfReader::convert_materials() {
  for (std::size_t i = 0; i < model_.materials.size(); ++i) {
    const tinygltf::Material& gm = model_.materials[i];
    Material m;
    m.name = gm.name;
    const std::string label = gm.name.empty() ? "#" + std::to_string(i) : gm.name;
    const auto& pbr = gm.pbrMetallicRoughness;
    if (pbr.baseColorFactor.size() == 4) {
      for (int c = 0; c < 4; ++c) {
        m.base_color_factor[c] =
            static_cast<float>(pbr.baseColorFactor[static_cast<std::size_t>(c)]);
      }
      if (!m.base_color_factor.allFinite()) {
        warn("material '" + label + "' has a non-finite baseColorFactor; using white");
        m.base_color_factor.setOnes();
      }
    } else if (!pbr.baseColorFactor.empty()) {
      warn("material '" + label + "' has a baseColorFactor of " +
           std::to_string(pbr.baseColorFactor.size()) + " values; using white");
    }
    MaterialInfo info;
    if (pbr.baseColorTexture.index >= 0) {
      m.base_color_texture = texture_image(pbr.baseColorTexture.index, label, m);
      info.texcoord = std::max(0, pbr.baseColorTexture.texCoord);
      const auto it = pbr.baseColorTexture.extensions.find("KHR_texture_transform");
      if (it != pbr.baseColorTexture.extensions.end() && it->second.IsObject()) {
        const tinygltf::Value& t = it->second;
        float offset[2] = {0.0f, 0.0f}, scale[2] = {1.0f, 1.0f};
        float rotation = 0.0f;
        if (t.Has("offset")) number_array(t.Get("offset"), 2, offset);
        if (t.Has("scale")) number_array(t.Get("scale"), 2, scale);
        if (t.Has("rotation") && t.Get("rotation").IsNumber()) {
          rotation = static_cast<float>(t.Get("rotation").GetNumberAsDouble());
        }
        if (t.Has("texCoord") && t.Get("texCoord").IsInt()) {
          info.texcoord = std::max(0, t.Get("texCoord").GetNumberAsInt());
        }
        // The extension's definition: T(offset) · R(rotation) · S(scale), applied to (u, v, 1).
        Eigen::Matrix3f tr = Eigen::Matrix3f::Identity(), rot = Eigen::Matrix3f::Identity(),
                        sc = Eigen::Matrix3f::Identity();
        tr(0, 2) = offset[0];
        tr(1, 2) = offset[1];
        rot << std::cos(rotation), std::sin(rotation), 0, -std::sin(rotation), std::cos(rotation),
            0, 0, 0, 1;
        sc(0, 0) = scale[0];
        sc(1, 1) = scale[1];
        info.uv_transform = tr * rot * sc;
      }
    }
    mesh_.materials.push_back(std::move(m));
    material_info_.push_back(info);
  }
}

int GltfReader::default_material() {
  if (default_material_ < 0) {
    Material m;
    m.name = "default";
    mesh_.materials.push_back(m);
    material_info_.push_back({});
    default_material_ = static_cast<int>(mesh_.materials.size()) - 1;
  }
  return default_material_;
}

void GltfReader::add_primitive(const Prim& p, const Eigen::Matrix4d& world) {
  const tinygltf::Primitive& prim =
      model_.meshes[static_cast<std::size_t>(p.mesh)].primitives[static_cast<std::size_t>(p.index)];
  const std::string what =
      "mesh " + std::to_string(p.mesh) + " primitive " + std::to_string(p.index);
  const int mode = prim.mode < 0 ? TINYGLTF_MODE_TRIANGLES : prim.mode;
  if (mode == TINYGLTF_MODE_POINTS || mode == TINYGLTF_MODE_LINE ||
      mode == TINYGLTF_MODE_LINE_LOOP || mode == TINYGLTF_MODE_LINE_STRIP) {
    ++skipped_points_lines_;
    return;
  }
  if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP &&
      mode != TINYGLTF_MODE_TRIANGLE_FAN) {
    ++skipped_unknown_mode_;
    return;
  }
  const auto pos_it = prim.attributes.find("POSITION");
  if (pos_it == prim.attributes.end()) {
    ++skipped_no_position_;
    return;
  }

  int material = prim.material;
  if (material >= static_cast<int>(model_.materials.size())) {
    fail(what + " uses material " + std::to_string(material) + ", but the file has " +
         std::to_string(model_.materials.size()));
  }
  if (material < 0) material = default_material();
  const MaterialInfo& info = material_info_[static_cast<std::size_t>(material)];

  // Positions (float, or quantized integers under KHR_mesh_quantization).
  const std::vector<float> pos =
      accessors_.read_floats(pos_it->second, {TINYGLTF_TYPE_VEC3},
                             {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_BYTE,
                              TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_SHORT,
                              TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT},
                             false, what + " POSITION", nullptr);
  const std::size_t nv = pos.size() / 3;
  if (nv == 0) return;

  // Corner list, then triangles.
  std::vector<std::uint32_t> corners;
  if (prim.indices >= 0) {
    corners = accessors_.read_indices(prim.indices, what + " indices");
    for (std::size_t k = 0; k < corners.size(); ++k) {
      if (corners[k] >= nv) {
        fail(what + ": index " + std::to_string(corners[k]) + " (at " + std::to_string(k) +
             ") out of range [0, " + std::to_string(nv) + ")");
      }
    }
  } else {
    corners.resize(nv);
    for (std::size_t k = 0; k < nv; ++k) corners[k] = static_cast<std::uint32_t>(k);
  }
  std::vector<std::array<std::uint32_t, 3>> tris;
  const std::size_t n = corners.size();
  if (mode == TINYGLTF_MODE_TRIANGLES) {
    tris.reserve(n / 3);
    for (std::size_t k = 0; k + 2 < n; k += 3)
      tris.push_back({corners[k], corners[k + 1], corners[k + 2]});
    if (n % 3 != 0) trailing_indices_ += n % 3;
  } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
    // Spec: triangle i is (v_i, v_{i+1+i%2}, v_{i+2-i%2}), which keeps one winding. Triangles with
    // a repeated vertex are how strips are stitched, not defects: drop them quietly.
    for (std::size_t k = 0; k + 2 < n; ++k) {
      const std::array<std::uint32_t, 3> t = {corners[k], corners[k + 1 + k % 2],
                                              corners[k + 2 - k % 2]};
      if (t[0] != t[1] && t[1] != t[2] && t[0] != t[2]) tris.push_back(t);
    }
  } else {
    // Fan: triangle i is (v_{i+1}, v_{i+2}, v_0).
    for (std::size_t k = 0; k + 2 < n; ++k)
      tris.push_back({corners[k + 1], corners[k + 2], corners[0]});
  }
  if (mesh_.faces.size() + tris.size() > limits_.max_faces) {
    throw over_limit(source_,
                     "the scene has at least " + std::to_string(mesh_.faces.size() + tris.size()) +
                         " triangles once its nodes are instanced",
                     limits_.max_faces, "max_faces, --max-faces");
  }
  if (mesh_.positions.size() + nv > max_vertices(limits_)) {
    throw over_limit(source_,
                     "the scene has at least " + std::to_string(mesh_.positions.size() + nv) +
                         " vertices once its nodes are instanced",
                     max_vertices(limits_), "three per face: max_faces, --max-faces");
  }

  // Optional attributes.
  auto attribute = [&](const std::string& name) {
    const auto it = prim.attributes.find(name);
    return it == prim.attributes.end() ? -1 : it->second;
  };
  auto check_count = [&](const std::vector<float>& v, int nc, const char* name) {
    if (v.size() / static_cast<std::size_t>(nc) != nv) {
      fail(what + ": " + name + " has " + std::to_string(v.size() / static_cast<std::size_t>(nc)) +
           " elements but POSITION has " + std::to_string(nv));
    }
  };
  std::vector<float> nrm, uv, col;
  int col_nc = 3;
  if (const int a = attribute("NORMAL"); a >= 0) {
    nrm = accessors_.read_floats(a, {TINYGLTF_TYPE_VEC3},
                                 {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_BYTE,
                                  TINYGLTF_COMPONENT_TYPE_SHORT},
                                 false, what + " NORMAL", nullptr);
    check_count(nrm, 3, "NORMAL");
  }
  const std::string uv_name = "TEXCOORD_" + std::to_string(info.texcoord);
  if (const int a = attribute(uv_name); a >= 0) {
    uv = accessors_.read_floats(
        a, {TINYGLTF_TYPE_VEC2},
        {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
         TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_COMPONENT_TYPE_BYTE,
         TINYGLTF_COMPONENT_TYPE_SHORT},
        false, what + " " + uv_name, nullptr);
    check_count(uv, 2, uv_name.c_str());
  }
  if (const int a = attribute("COLOR_0"); a >= 0) {
    col = accessors_.read_floats(
        a, {TINYGLTF_TYPE_VEC3, TINYGLTF_TYPE_VEC4},
        {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
         TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT},
        true, what + " COLOR_0", &col_nc);
    check_count(col, col_nc, "COLOR_0");
  }

  // Transform. Normals go through the inverse transpose; a mirroring transform (negative
  // determinant) flips the winding so that faces keep facing outward.
  const Eigen::Matrix3d a = world.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = world.topRightCorner<3, 1>();
  const double det = a.determinant();
  const Eigen::Matrix3d normal_matrix =
      std::abs(det) > 1e-300 ? Eigen::Matrix3d(a.inverse().transpose()) : Eigen::Matrix3d(a);
  const bool flip = det < 0.0;

  const auto base = static_cast<int>(mesh_.positions.size());
  mesh_.positions.reserve(mesh_.positions.size() + nv);
  for (std::size_t k = 0; k < nv; ++k) {
    const Eigen::Vector3d p(pos[3 * k], pos[3 * k + 1], pos[3 * k + 2]);
    mesh_.positions.push_back((a * p + t).cast<float>());
  }
  uvs_.resize(mesh_.positions.size(), Eigen::Vector2f::Zero());
  normals_.resize(mesh_.positions.size(), Eigen::Vector3f::Zero());
  colors_.resize(mesh_.positions.size(), Eigen::Vector3f::Ones());
  if (!uv.empty()) {
    any_uv_ = true;
    for (std::size_t k = 0; k < nv; ++k) {
      Eigen::Vector2f q(uv[2 * k], uv[2 * k + 1]);
      if (info.uv_transform)
        q = (*info.uv_transform * Eigen::Vector3f(q.x(), q.y(), 1.0f)).head<2>();
      uvs_[static_cast<std::size_t>(base) + k] = q;
    }
  } else if (mesh_.materials[static_cast<std::size_t>(material)].base_color_texture) {
    textured_faces_without_uv_ += tris.size();
  }
  if (!nrm.empty()) {
    any_normal_ = true;
    for (std::size_t k = 0; k < nv; ++k) {
      const Eigen::Vector3d q(nrm[3 * k], nrm[3 * k + 1], nrm[3 * k + 2]);
      normals_[static_cast<std::size_t>(base) + k] = (normal_matrix * q).normalized().cast<float>();
    }
  }
  if (!col.empty()) {
    any_color_ = true;
    const auto c = static_cast<std::size_t>(col_nc);
    for (std::size_t k = 0; k < nv; ++k) {
      colors_[static_cast<std::size_t>(base) + k] = {col[c * k], col[c * k + 1], col[c * k + 2]};
    }
  }
  mesh_.faces.reserve(mesh_.faces.size() + tris.size());
  for (const auto& tri : tris) {
    Eigen::Vector3i f(base + static_cast<int>(tri[0]), base + static_cast<int>(tri[1]),
                      base + static_cast<int>(tri[2]));
    if (flip) std::swap(f[1], f[2]);
    mesh_.faces.push_back(f);
    mesh_.face_materials.push_back(material);
    face_has_normal_.push_back(nrm.empty() ? 0 : 1);
  }
}

Eigen::Matrix4d local_matrix(const tinygltf::Node& node, bool& bad) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  if (node.matrix.size() == 16) {
    for (int c = 0; c < 4; ++c) {
      for (int r = 0; r < 4; ++r) m(r, c) = node.matrix[static_cast<std::size_t>(c * 4 + r)];
    }
  } else {
    if (!node.matrix.empty()) bad = true;
    Eigen::Vector3d t = Eigen::Vector3d::Zero(), s = Eigen::Vector3d::Ones();
    Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
    if (node.translation.size() == 3) {
      t = {node.translation[0], node.translation[1], node.translation[2]};
    } else if (!node.translation.empty()) {
      bad = true;
    }
    if (node.scale.size() == 3) {
      s = {node.scale[0], node.scale[1], node.scale[2]};
    } else if (!node.scale.empty()) {
      bad = true;
    }
    if (node.rotation.size() == 4) {
      // glTF stores (x, y, z, w); Eigen's constructor takes (w, x, y, z).
      q = Eigen::Quaterniond(node.rotation[3], node.rotation[0], node.rotation[1],
                             node.rotation[2]);
      if (q.norm() > 0.0) q.normalize();
    } else if (!node.rotation.empty()) {
      bad = true;
    }
    m.topLeftCorner<3, 3>() = q.toRotationMatrix() * s.asDiagonal();
    m.topRightCorner<3, 1>() = t;
  }
  if (!m.allFinite()) {
    bad = true;
    m.setIdentity();
  }
  return m;
}

void GltfReader::traverse(const std::vector<int>& roots) {
  // A node is taken once: marking it when it is queued keeps a cycle, a node with two parents or
  // a child listed a million times from growing the stack.
  std::vector<char> queued(model_.nodes.size(), 0);
  std::vector<std::pair<int, Eigen::Matrix4d>> stack;
  std::size_t reached_twice = 0;
  auto push = [&](int index, const Eigen::Matrix4d& parent) {
    if (index < 0 || static_cast<std::size_t>(index) >= model_.nodes.size()) {
      fail("the scene refers to node " + std::to_string(index) + ", but the file has " +
           std::to_string(model_.nodes.size()));
    }
    if (queued[static_cast<std::size_t>(index)]) {
      ++reached_twice;
      return;
    }
    queued[static_cast<std::size_t>(index)] = 1;
    stack.emplace_back(index, parent);
  };
  for (auto it = roots.rbegin(); it != roots.rend(); ++it) push(*it, Eigen::Matrix4d::Identity());
  while (!stack.empty()) {
    const auto [index, parent] = stack.back();
    stack.pop_back();
    const tinygltf::Node& node = model_.nodes[static_cast<std::size_t>(index)];
    bool bad = false;
    const Eigen::Matrix4d world = parent * local_matrix(node, bad);
    if (bad) warn("node " + std::to_string(index) + " has a malformed transform; parts ignored");
    if (node.mesh >= 0) {
      if (static_cast<std::size_t>(node.mesh) >= model_.meshes.size()) {
        fail("node " + std::to_string(index) + " refers to mesh " + std::to_string(node.mesh) +
             ", but the file has " + std::to_string(model_.meshes.size()));
      }
      const auto& prims = model_.meshes[static_cast<std::size_t>(node.mesh)].primitives;
      for (std::size_t k = 0; k < prims.size(); ++k) {
        add_primitive({node.mesh, static_cast<int>(k)}, world);
      }
    }
    for (auto it = node.children.rbegin(); it != node.children.rend(); ++it) push(*it, world);
  }
  if (reached_twice > 0) {
    warn(std::to_string(reached_twice) +
         " node references skipped: the node hierarchy is not a tree (cycle or shared child)");
  }
}

Mesh GltfReader::read() {
  convert_materials();

  std::vector<int> roots;
  if (model_.defaultScene >= 0 &&
      static_cast<std::size_t>(model_.defaultScene) < model_.scenes.size()) {
    roots = model_.scenes[static_cast<std::size_t>(model_.defaultScene)].nodes;
  } else if (!model_.scenes.empty()) {
    if (model_.defaultScene >= 0) warn("the default scene does not exist; using scene 0");
    roots = model_.scenes[0].nodes;
  } else {
    std::vector<char> is_child(model_.nodes.size(), 0);
    for (const auto& node : model_.nodes) {
      for (int c : node.children) {
        if (c >= 0 && static_cast<std::size_t>(c) < is_child.size())
          is_child[static_cast<std::size_t>(c)] = 1;
      }
    }
    for (std::size_t i = 0; i < model_.nodes.size(); ++i) {
      if (!is_child[i]) roots.push_back(static_cast<int>(i));
    }
  }
  if (model_.nodes.empty() && !model_.meshes.empty()) {
    warn("the file has meshes but no nodes; reading every mesh once, untransformed");
    for (std::size_t m = 0; m < model_.meshes.size(); ++m) {
      for (std::size_t k = 0; k < model_.meshes[m].primitives.size(); ++k) {
        add_primitive({static_cast<int>(m), static_cast<int>(k)}, Eigen::Matrix4d::Identity());
      }
    }
  } else {
    traverse(roots);
  }

  if (skipped_points_lines_ > 0) {
    warn("skipped " + std::to_string(skipped_points_lines_) +
         " point or line primitives (only triangles are read)");
  }
  if (skipped_unknown_mode_ > 0) {
    warn("skipped " + std::to_string(skipped_unknown_mode_) + " primitives with an unknown mode");
  }
  if (skipped_no_position_ > 0) {
    warn("skipped " + std::to_string(skipped_no_position_) + " primitives without POSITION");
  }
  if (trailing_indices_ > 0) {
    warn(std::to_string(trailing_indices_) +
         " trailing indices ignored (a TRIANGLES index count not divisible by 3)");
  }
  if (mesh_.materials.empty()) default_material();

  if (any_uv_) {
    mesh_.uvs = std::move(uvs_);
    mesh_.uv_faces = mesh_.faces;
    if (textured_faces_without_uv_ > 0) {
      warn(std::to_string(textured_faces_without_uv_) +
           " faces of textured materials have no texture coordinates; they use UV (0, 0)");
    }
  }
  if (any_normal_) {
    mesh_.normals = std::move(normals_);
    mesh_.normal_faces = mesh_.faces;
    // glTF asks for flat normals where a primitive has none.
    Mesh& m = mesh_;
    for (std::size_t f = 0; f < m.faces.size(); ++f) {
      if (face_has_normal_[f]) continue;
      const auto k = static_cast<int>(m.normals.size());
      m.normals.push_back(face_normal(m, f));
      m.normal_faces[f] = Eigen::Vector3i(k, k, k);
    }
  }
  if (any_color_) mesh_.colors = std::move(colors_);
  return std::move(mesh_);
}

}  // namespace

Mesh gltf_scene_to_mesh(const tinygltf::Model& model, const ImageStash& stash,
                        const std::string& source, const ReadLimits& limits, ReadReport* report) {
  return GltfReader(model, stash, source, limits, report).read();
}

}  // namespace e3d::io_detail
