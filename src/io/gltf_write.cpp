// GLB writer: a tinygltf::Model built from the Mesh, serialized by tinygltf into a temporary file
// that is renamed into place (write_atomically).
//
// tinygltf writes an image that has a bufferView (and no uri) as {bufferView, mimeType} without
// touching its bytes, so the PNGs are encoded here (e3d::encode_png) and appended to the single
// binary buffer like any other data.

#include <tiny_gltf.h>

#include <fstream>
#include <limits>
#include <map>
#include <unordered_map>

#include "core/atomic_write.hpp"
#include "core/error.hpp"
#include "core/image_io.hpp"
#include "elevate3d/version.hpp"
#include "io/io_common.hpp"
#include "io/mesh_io.hpp"

namespace e3d {

namespace fs = std::filesystem;

namespace {

constexpr int kLinear = 9729;
constexpr int kLinearMipmapLinear = 9987;

int gl_wrap(WrapMode mode) {
  switch (mode) {
    case WrapMode::kClamp:
      return TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
    case WrapMode::kMirror:
      return TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT;
    case WrapMode::kRepeat:
      break;
  }
  return TINYGLTF_TEXTURE_WRAP_REPEAT;
}

// One glTF vertex per distinct (position, uv, normal) corner: a "wedge".
struct Wedge {
  int p, t, n;
  bool operator==(const Wedge&) const = default;
};

struct WedgeHash {
  std::size_t operator()(const Wedge& w) const {
    std::size_t h = static_cast<std::size_t>(static_cast<unsigned>(w.p)) * 0x9E3779B97F4A7C15ull;
    h ^= static_cast<std::size_t>(static_cast<unsigned>(w.t)) + 0x9E3779B97F4A7C15ull + (h << 6) +
         (h >> 2);
    h ^= static_cast<std::size_t>(static_cast<unsigned>(w.n)) + 0x9E3779B97F4A7C15ull + (h << 6) +
         (h >> 2);
    return h;
  }
};

class GlbBuilder {
 public:
  explicit GlbBuilder(const Mesh& mesh) : mesh_(mesh) {}
  tinygltf::Model build();

 private:
  // Appends `bytes` (4-byte aligned) as a new bufferView and returns its index.
  int add_view(const void* bytes, std::size_t size, int target);
  template <typename T>
  int add_accessor(const std::vector<T>& values, int type, int component_type, std::size_t count,
                   int target);
  int texture_for(const Material& m);
  void add_primitive(int material, const std::vector<std::size_t>& faces, tinygltf::Mesh& out);

  const Mesh& mesh_;
  tinygltf::Model model_;
  std::vector<unsigned char> bin_;
  std::map<const Image*, int> image_index_;
  std::map<std::pair<int, int>, int> sampler_index_;
  std::map<std::pair<int, int>, int> texture_index_;
};

int GlbBuilder::add_view(const void* bytes, std::size_t size, int target) {
  while (bin_.size() % 4 != 0) bin_.push_back(0);
  tinygltf::BufferView bv;
  bv.buffer = 0;
  bv.byteOffset = bin_.size();
  bv.byteLength = size;
  bv.target = target;
  const auto* b = static_cast<const unsigned char*>(bytes);
  bin_.insert(bin_.end(), b, b + size);
  model_.bufferViews.push_back(bv);
  return static_cast<int>(model_.bufferViews.size()) - 1;
}

template <typename T>
int GlbBuilder::add_accessor(const std::vector<T>& values, int type, int component_type,
                             std::size_t count, int target) {
  tinygltf::Accessor a;
  a.bufferView = add_view(values.data(), values.size() * sizeof(T), target);
  a.byteOffset = 0;
  a.componentType = component_type;
  a.type = type;
  a.count = count;
  model_.accessors.push_back(a);
  return static_cast<int>(model_.accessors.size()) - 1;
}

int GlbBuilder::texture_for(const Material& m) {
  const Image* image = m.base_color_texture.get();
  int image_idx;
  if (const auto it = image_index_.find(image); it != image_index_.end()) {
    image_idx = it->second;
  } else {
    const std::vector<std::uint8_t> png = encode_png(*image, BitDepth::k8);
    tinygltf::Image gi;
    gi.name = m.texture_name;
    gi.mimeType = "image/png";
    gi.bufferView = add_view(png.data(), png.size(), 0);
    model_.images.push_back(gi);
    image_idx = static_cast<int>(model_.images.size()) - 1;
    image_index_[image] = image_idx;
  }
  const std::pair<int, int> wrap{gl_wrap(m.wrap_u), gl_wrap(m.wrap_v)};
  int sampler_idx;
  if (const auto it = sampler_index_.find(wrap); it != sampler_index_.end()) {
    sampler_idx = it->second;
  } else {
    tinygltf::Sampler s;
    s.magFilter = kLinear;
    s.minFilter = kLinearMipmapLinear;
    s.wrapS = wrap.first;
    s.wrapT = wrap.second;
    model_.samplers.push_back(s);
    sampler_idx = static_cast<int>(model_.samplers.size()) - 1;
    sampler_index_[wrap] = sampler_idx;
  }
  const std::pair<int, int> key{image_idx, sampler_idx};
  if (const auto it = texture_index_.find(key); it != texture_index_.end()) return it->second;
  tinygltf::Texture t;
  t.source = image_idx;
  t.sampler = sampler_idx;
  model_.textures.push_back(t);
  texture_index_[key] = static_cast<int>(model_.textures.size()) - 1;
  return texture_index_[key];
}

void GlbBuilder::add_primitive(int material, const std::vector<std::size_t>& faces,
                               tinygltf::Mesh& out) {
  const bool uv = mesh_.has_uvs(), nrm = mesh_.has_normals(), col = mesh_.has_colors();
  std::unordered_map<Wedge, std::uint32_t, WedgeHash> index_of;
  index_of.reserve(faces.size() * 2);
  std::vector<float> pos, tex, normals, colors;
  std::vector<std::uint32_t> indices;
  indices.reserve(faces.size() * 3);
  for (std::size_t f : faces) {
    for (int k = 0; k < 3; ++k) {
      const Wedge w{mesh_.faces[f][k], uv ? mesh_.uv_faces[f][k] : -1,
                    nrm ? mesh_.normal_faces[f][k] : -1};
      const auto [it, inserted] =
          index_of.try_emplace(w, static_cast<std::uint32_t>(index_of.size()));
      if (inserted) {
        const Eigen::Vector3f& p = mesh_.positions[static_cast<std::size_t>(w.p)];
        pos.insert(pos.end(), {p.x(), p.y(), p.z()});
        if (uv) {
          const Eigen::Vector2f& t = mesh_.uvs[static_cast<std::size_t>(w.t)];
          tex.insert(tex.end(), {t.x(), t.y()});
        }
        if (nrm) {
          const Eigen::Vector3f& n = mesh_.normals[static_cast<std::size_t>(w.n)];
          normals.insert(normals.end(), {n.x(), n.y(), n.z()});
        }
        if (col) {
          const Eigen::Vector3f& c = mesh_.colors[static_cast<std::size_t>(w.p)];
          colors.insert(colors.end(), {c.x(), c.y(), c.z()});
        }
      }
      indices.push_back(it->second);
    }
  }
  const std::size_t nv = index_of.size();
  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  prim.material = material;
  const int pa = add_accessor(pos, TINYGLTF_TYPE_VEC3, TINYGLTF_COMPONENT_TYPE_FLOAT, nv,
                              TINYGLTF_TARGET_ARRAY_BUFFER);
  {
    // The spec requires min and max on POSITION.
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;
    for (std::size_t k = 0; k < nv; ++k) {
      const Eigen::Vector3d p(pos[3 * k], pos[3 * k + 1], pos[3 * k + 2]);
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    auto& a = model_.accessors[static_cast<std::size_t>(pa)];
    a.minValues = {lo.x(), lo.y(), lo.z()};
    a.maxValues = {hi.x(), hi.y(), hi.z()};
  }
  prim.attributes["POSITION"] = pa;
  if (nrm) {
    prim.attributes["NORMAL"] =
        add_accessor(normals, TINYGLTF_TYPE_VEC3, TINYGLTF_COMPONENT_TYPE_FLOAT, nv,
                     TINYGLTF_TARGET_ARRAY_BUFFER);
  }
  if (uv) {
    prim.attributes["TEXCOORD_0"] = add_accessor(
        tex, TINYGLTF_TYPE_VEC2, TINYGLTF_COMPONENT_TYPE_FLOAT, nv, TINYGLTF_TARGET_ARRAY_BUFFER);
  }
  if (col) {
    prim.attributes["COLOR_0"] =
        add_accessor(colors, TINYGLTF_TYPE_VEC3, TINYGLTF_COMPONENT_TYPE_FLOAT, nv,
                     TINYGLTF_TARGET_ARRAY_BUFFER);
  }
  prim.indices = add_accessor(indices, TINYGLTF_TYPE_SCALAR, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT,
                              indices.size(), TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
  out.primitives.push_back(std::move(prim));
}

bool has_translucency(const Material& m) {
  if (m.base_color_factor[3] < 1.0f) return true;
  const Image* t = m.base_color_texture.get();
  if (t == nullptr || t->channels() != 4) return false;
  const auto data = t->data();
  for (std::size_t i = 3; i < data.size(); i += 4) {
    if (data[i] < 1.0f) return true;
  }
  return false;
}

tinygltf::Model GlbBuilder::build() {
  model_.asset.version = "2.0";
  model_.asset.generator = std::string("elevate3d ") + kVersion;

  std::vector<Material> materials = mesh_.materials;
  if (materials.empty()) materials.emplace_back().name = "default";
  for (const Material& m : materials) {
    tinygltf::Material gm;
    gm.name = m.name;
    gm.emissiveFactor = {0.0, 0.0, 0.0};
    auto& pbr = gm.pbrMetallicRoughness;
    pbr.baseColorFactor = {m.base_color_factor[0], m.base_color_factor[1], m.base_color_factor[2],
                           m.base_color_factor[3]};
    // The Mesh has no metallic/roughness; a dielectric is what scanned and generated objects are.
    pbr.metallicFactor = 0.0;
    pbr.roughnessFactor = 1.0;
    if (m.base_color_texture && !m.base_color_texture->empty()) {
      pbr.baseColorTexture.index = texture_for(m);
    }
    if (has_translucency(m)) gm.alphaMode = "BLEND";
    model_.materials.push_back(gm);
  }

  // One primitive per material that has faces, faces kept in their order.
  std::vector<std::vector<std::size_t>> by_material(materials.size());
  for (std::size_t f = 0; f < mesh_.faces.size(); ++f) {
    by_material[static_cast<std::size_t>(mesh_.material_of(f))].push_back(f);
  }
  tinygltf::Mesh gmesh;
  for (std::size_t m = 0; m < by_material.size(); ++m) {
    if (!by_material[m].empty()) add_primitive(static_cast<int>(m), by_material[m], gmesh);
  }
  model_.meshes.push_back(std::move(gmesh));

  tinygltf::Node node;
  node.mesh = 0;
  model_.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes = {0};
  model_.scenes.push_back(scene);
  model_.defaultScene = 0;

  tinygltf::Buffer buffer;
  while (bin_.size() % 4 != 0) bin_.push_back(0);
  buffer.data = std::move(bin_);
  model_.buffers.push_back(std::move(buffer));
  return std::move(model_);
}

}  // namespace

void write_glb(const fs::path& path, const Mesh& mesh) {
  io_detail::check_writable(mesh, path);
  tinygltf::Model model = GlbBuilder(mesh).build();
  // GLB lengths are 32-bit; leave room for the JSON chunk.
  if (model.buffers[0].data.size() > std::numeric_limits<std::uint32_t>::max() - (64u << 20)) {
    throw InputError("cannot write '" + path.string() +
                     "': the mesh and textures exceed the 4 GB a GLB file can hold");
  }
  write_atomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw IoError("cannot create '" + tmp.string() + "'");
    tinygltf::TinyGLTF writer;
    const bool ok = writer.WriteGltfSceneToStream(&model, out, /*prettyPrint=*/false,
                                                  /*writeBinary=*/true);
    out.flush();
    if (!ok || !out) throw IoError("cannot write '" + path.string() + "' (disk full?)");
  });
}

}  // namespace e3d
