// glTF 2.0 reader (.gltf + .bin + images, .glb) on top of tinygltf.
//
// tinygltf parses the JSON and loads buffers; everything this file reads out of the buffers goes
// through validated views (bounds, component types, strides), because tinygltf 2.7 leaves most of
// that to the caller. Images are not decoded by tinygltf: the loader callback only keeps the bytes
// of URI images, and base-colour textures are decoded afterwards with e3d::decode_image, from
// bytes whose bounds were checked here.

#include <tiny_gltf.h>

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
#include "io/io_common.hpp"
#include "io/mesh_io.hpp"

namespace e3d {

namespace fs = std::filesystem;
using io_detail::add_warning;

namespace {

// tinygltf takes the GLB length as an unsigned int.
constexpr std::size_t kMaxGltfBytes = std::numeric_limits<std::uint32_t>::max();

// Extensions that change how buffers or images must be decoded; without them the data is garbage.
constexpr std::array<const char*, 4> kUnsupportedRequired = {
    "KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression",
    "KHR_texture_basisu"};

int component_count(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR:
      return 1;
    case TINYGLTF_TYPE_VEC2:
      return 2;
    case TINYGLTF_TYPE_VEC3:
      return 3;
    case TINYGLTF_TYPE_VEC4:
      return 4;
    default:
      return 0;
  }
}

// glTF 2.0 allows these six component types; tinygltf also accepts INT and DOUBLE, which are not.
int component_size(int component_type) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
      return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
      return 2;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT:
      return 4;
    default:
      return 0;
  }
}

const char* component_name(int component_type) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
      return "BYTE";
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
      return "UNSIGNED_BYTE";
    case TINYGLTF_COMPONENT_TYPE_SHORT:
      return "SHORT";
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
      return "UNSIGNED_SHORT";
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
      return "UNSIGNED_INT";
    case TINYGLTF_COMPONENT_TYPE_FLOAT:
      return "FLOAT";
    default:
      return "an unsupported component type";
  }
}

// One component as float. Little-endian storage is assumed (glTF mandates it; so do our hosts).
float component_value(const std::uint8_t* p, int component_type, bool normalized) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT: {
      float v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
      const float v = static_cast<float>(p[0]);
      return normalized ? v / 255.0f : v;
    }
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
      std::int8_t s;
      std::memcpy(&s, p, 1);
      const float v = static_cast<float>(s);
      return normalized ? std::max(v / 127.0f, -1.0f) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      std::uint16_t u;
      std::memcpy(&u, p, 2);
      const float v = static_cast<float>(u);
      return normalized ? v / 65535.0f : v;
    }
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
      std::int16_t s;
      std::memcpy(&s, p, 2);
      const float v = static_cast<float>(s);
      return normalized ? std::max(v / 32767.0f, -1.0f) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
      std::uint32_t u;
      std::memcpy(&u, p, 4);
      return normalized ? static_cast<float>(static_cast<double>(u) / 4294967295.0)
                        : static_cast<float>(u);
    }
    default:
      return 0.0f;
  }
}

std::uint32_t index_value(const std::uint8_t* p, int component_type) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
      return p[0];
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      std::uint16_t u;
      std::memcpy(&u, p, 2);
      return u;
    }
    default: {
      std::uint32_t u;
      std::memcpy(&u, p, 4);
      return u;
    }
  }
}

// Keeps the encoded bytes of images that tinygltf loaded from a URI (external file or data URI).
// Images in a bufferView are left alone: tinygltf hands over a pointer computed from an offset it
// has not checked, so those bytes are read later through a validated view instead.
struct ImageStash {
  std::map<int, std::vector<std::uint8_t>> bytes;
};

bool stash_image(tinygltf::Image* image, const int image_idx, std::string* err, std::string*, int,
                 int, const unsigned char* bytes, int size, void* user) {
  try {
    if (image == nullptr || image->bufferView >= 0) return true;
    if (bytes != nullptr && size > 0 && image_idx >= 0) {
      auto* stash = static_cast<ImageStash*>(user);
      stash->bytes[image_idx].assign(bytes, bytes + size);
    }
    return true;
  } catch (const std::exception& e) {
    if (err != nullptr) *err += std::string("cannot keep image data: ") + e.what() + "\n";
    return false;
  }
}

// A bounds-checked window on a buffer: element k starts at data + k · stride.
struct ElementView {
  const std::uint8_t* data = nullptr;
  std::size_t stride = 0;
  std::size_t count = 0;
};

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
             ReadReport* report)
      : model_(model), stash_(stash), source_(std::move(source)), report_(report) {}

  Mesh read();

 private:
  [[noreturn]] void fail(const std::string& message) const {
    throw InputError(source_ + ": " + message);
  }
  void warn(const std::string& message) { add_warning(report_, source_, message); }

  ElementView view(int buffer_view, std::size_t byte_offset, std::size_t count,
                   std::size_t element_size, bool allow_stride, const std::string& what) const;
  // count × components floats of accessor `index`, sparse substitution applied. `types` and
  // `component_types` list what the caller accepts; `force_normalized` treats integers as
  // normalized whatever the accessor says (COLOR_0, whose integers must be normalized).
  std::vector<float> read_floats(int index, std::initializer_list<int> types,
                                 std::initializer_list<int> component_types, bool force_normalized,
                                 const std::string& what, int* components) const;
  std::vector<std::uint32_t> read_indices(int index, const std::string& what) const;

  void convert_materials();
  std::shared_ptr<const Image> texture_image(int texture_index, const std::string& material,
                                             Material& out);
  void add_primitive(const Prim& p, const Eigen::Matrix4d& world);
  void traverse(const std::vector<int>& roots);
  int default_material();

  const tinygltf::Model& model_;
  const ImageStash& stash_;
  std::string source_;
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

ElementView GltfReader::view(int buffer_view, std::size_t byte_offset, std::size_t count,
                             std::size_t element_size, bool allow_stride,
                             const std::string& what) const {
  if (buffer_view < 0 || static_cast<std::size_t>(buffer_view) >= model_.bufferViews.size()) {
    fail(what + " refers to bufferView " + std::to_string(buffer_view) + ", but the file has " +
         std::to_string(model_.bufferViews.size()));
  }
  const tinygltf::BufferView& bv = model_.bufferViews[static_cast<std::size_t>(buffer_view)];
  if (bv.buffer < 0 || static_cast<std::size_t>(bv.buffer) >= model_.buffers.size()) {
    fail("bufferView " + std::to_string(buffer_view) + " refers to a missing buffer " +
         std::to_string(bv.buffer));
  }
  const std::vector<unsigned char>& data = model_.buffers[static_cast<std::size_t>(bv.buffer)].data;
  if (bv.byteOffset > data.size() || bv.byteLength > data.size() - bv.byteOffset) {
    fail("bufferView " + std::to_string(buffer_view) + " (bytes " + std::to_string(bv.byteOffset) +
         " + " + std::to_string(bv.byteLength) + ") runs past the end of its buffer (" +
         std::to_string(data.size()) + " bytes); the file is truncated or corrupt");
  }
  std::size_t stride = element_size;
  if (allow_stride && bv.byteStride != 0) {
    if (bv.byteStride < element_size) {
      fail(what + ": byteStride " + std::to_string(bv.byteStride) +
           " is smaller than an element (" + std::to_string(element_size) + " bytes)");
    }
    stride = bv.byteStride;
  }
  // The last element must end inside the bufferView: offset + (count − 1) · stride + size.
  const std::size_t length = bv.byteLength;
  const bool fits = count == 0 || (byte_offset <= length && element_size <= length - byte_offset &&
                                   (count - 1) <= (length - byte_offset - element_size) / stride);
  if (!fits) {
    fail(what + ": " + std::to_string(count) + " elements of " + std::to_string(element_size) +
         " bytes (stride " + std::to_string(stride) + ", offset " + std::to_string(byte_offset) +
         ") do not fit in bufferView " + std::to_string(buffer_view) + " of " +
         std::to_string(length) + " bytes");
  }
  return {data.data() + bv.byteOffset + byte_offset, stride, count};
}

std::vector<float> GltfReader::read_floats(int index, std::initializer_list<int> types,
                                           std::initializer_list<int> component_types,
                                           bool force_normalized, const std::string& what,
                                           int* components) const {
  if (index < 0 || static_cast<std::size_t>(index) >= model_.accessors.size()) {
    fail(what + " refers to accessor " + std::to_string(index) + ", but the file has " +
         std::to_string(model_.accessors.size()));
  }
  const tinygltf::Accessor& a = model_.accessors[static_cast<std::size_t>(index)];
  const std::string name = what + " (accessor " + std::to_string(index) + ")";
  if (std::find(types.begin(), types.end(), a.type) == types.end()) {
    fail(name + " has an unexpected type");
  }
  if (std::find(component_types.begin(), component_types.end(), a.componentType) ==
      component_types.end()) {
    fail(name + " has component type " + component_name(a.componentType) +
         ", which glTF does not allow here");
  }
  const int nc = component_count(a.type);
  const int cs = component_size(a.componentType);
  const bool normalized = force_normalized || a.normalized;
  if (a.count > io_detail::kMaxVertices * 3) {
    fail(name + " claims " + std::to_string(a.count) + " elements, more than this reader accepts");
  }
  const std::size_t elem = static_cast<std::size_t>(nc) * static_cast<std::size_t>(cs);
  // Bounds first, allocation after: a count the buffer cannot hold never reaches the allocator.
  std::optional<ElementView> v;
  if (a.bufferView >= 0) {
    v = view(a.bufferView, a.byteOffset, a.count, elem, true, name);
  } else if (!a.sparse.isSparse && a.count > io_detail::kMaxVertices) {
    fail(name + " has no data and claims " + std::to_string(a.count) + " elements");
  }
  std::vector<float> out(a.count * static_cast<std::size_t>(nc), 0.0f);
  if (v) {
    for (std::size_t k = 0; k < a.count; ++k) {
      const std::uint8_t* p = v->data + k * v->stride;
      for (int c = 0; c < nc; ++c) {
        out[k * static_cast<std::size_t>(nc) + static_cast<std::size_t>(c)] =
            component_value(p + c * cs, a.componentType, normalized);
      }
    }
  }
  if (a.sparse.isSparse) {
    const int n = a.sparse.count;
    if (n <= 0 || static_cast<std::size_t>(n) > a.count) {
      fail(name + ": sparse count " + std::to_string(n) + " is not in [1, " +
           std::to_string(a.count) + "]");
    }
    const int ict = a.sparse.indices.componentType;
    if (ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
        ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
      fail(name + ": sparse indices have component type " + component_name(ict));
    }
    if (a.sparse.indices.byteOffset < 0 || a.sparse.values.byteOffset < 0) {
      fail(name + ": negative sparse byteOffset");
    }
    const auto count = static_cast<std::size_t>(n);
    const ElementView iv =
        view(a.sparse.indices.bufferView, static_cast<std::size_t>(a.sparse.indices.byteOffset),
             count, static_cast<std::size_t>(component_size(ict)), false, name + " sparse indices");
    const ElementView vv =
        view(a.sparse.values.bufferView, static_cast<std::size_t>(a.sparse.values.byteOffset),
             count, elem, false, name + " sparse values");
    for (std::size_t k = 0; k < count; ++k) {
      const std::uint32_t target = index_value(iv.data + k * iv.stride, ict);
      if (target >= a.count) {
        fail(name + ": sparse index " + std::to_string(target) + " out of range [0, " +
             std::to_string(a.count) + ")");
      }
      for (int c = 0; c < nc; ++c) {
        out[target * static_cast<std::size_t>(nc) + static_cast<std::size_t>(c)] =
            component_value(vv.data + k * vv.stride + c * cs, a.componentType, normalized);
      }
    }
  }
  if (components != nullptr) *components = nc;
  return out;
}

std::vector<std::uint32_t> GltfReader::read_indices(int index, const std::string& what) const {
  if (index < 0 || static_cast<std::size_t>(index) >= model_.accessors.size()) {
    fail(what + " refers to accessor " + std::to_string(index) + ", but the file has " +
         std::to_string(model_.accessors.size()));
  }
  const tinygltf::Accessor& a = model_.accessors[static_cast<std::size_t>(index)];
  const std::string name = what + " (accessor " + std::to_string(index) + ")";
  if (a.type != TINYGLTF_TYPE_SCALAR) fail(name + " is not SCALAR");
  const int ct = a.componentType;
  if (ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
      ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
    fail(name + " has component type " + component_name(ct) +
         "; indices must be UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT");
  }
  if (a.sparse.isSparse) fail(name + ": sparse index accessors are not supported");
  if (a.bufferView < 0) fail(name + " has no bufferView");
  const ElementView v = view(a.bufferView, a.byteOffset, a.count,
                             static_cast<std::size_t>(component_size(ct)), true, name);
  std::vector<std::uint32_t> out(a.count);
  for (std::size_t k = 0; k < a.count; ++k) out[k] = index_value(v.data + k * v.stride, ct);
  return out;
}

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
    const ElementView v = view(img.bufferView, 0, 1, 1, false, "image " + std::to_string(source));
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
  auto decoded = io_detail::make_texture(decode_image(bytes, what));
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
      read_floats(pos_it->second, {TINYGLTF_TYPE_VEC3},
                  {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_BYTE,
                   TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_COMPONENT_TYPE_SHORT,
                   TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT},
                  false, what + " POSITION", nullptr);
  const std::size_t nv = pos.size() / 3;
  if (nv == 0) return;

  // Corner list, then triangles.
  std::vector<std::uint32_t> corners;
  if (prim.indices >= 0) {
    corners = read_indices(prim.indices, what + " indices");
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
  if (mesh_.faces.size() + tris.size() > io_detail::kMaxTriangles ||
      mesh_.positions.size() + nv > io_detail::kMaxVertices) {
    fail("the scene has more than " + std::to_string(io_detail::kMaxTriangles) +
         " triangles or vertices once its nodes are instanced; this reader refuses it");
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
    nrm = read_floats(a, {TINYGLTF_TYPE_VEC3},
                      {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_BYTE,
                       TINYGLTF_COMPONENT_TYPE_SHORT},
                      false, what + " NORMAL", nullptr);
    check_count(nrm, 3, "NORMAL");
  }
  const std::string uv_name = "TEXCOORD_" + std::to_string(info.texcoord);
  if (const int a = attribute(uv_name); a >= 0) {
    uv = read_floats(a, {TINYGLTF_TYPE_VEC2},
                     {TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                      TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_COMPONENT_TYPE_BYTE,
                      TINYGLTF_COMPONENT_TYPE_SHORT},
                     false, what + " " + uv_name, nullptr);
    check_count(uv, 2, uv_name.c_str());
  }
  if (const int a = attribute("COLOR_0"); a >= 0) {
    col = read_floats(a, {TINYGLTF_TYPE_VEC3, TINYGLTF_TYPE_VEC4},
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
  for (const std::string& ext : model_.extensionsRequired) {
    for (const char* unsupported : kUnsupportedRequired) {
      if (ext == unsupported) {
        fail("the file requires the glTF extension " + ext +
             ", which this reader does not support; decompress it first (for example with "
             "`gltf-transform copy` or `gltfpack -noq`)");
      }
    }
  }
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

Mesh read_gltf(const fs::path& path, ReadReport* report) {
  const std::string source = path.string();
  const std::vector<std::uint8_t> bytes = io_detail::read_file_bytes(path, kMaxGltfBytes);
  const bool binary = bytes.size() >= 4 && std::memcmp(bytes.data(), "glTF", 4) == 0;
  const std::string ext = io_detail::lower_extension(path);
  if (ext == ".glb" && !binary) {
    throw InputError(source +
                     ": not a binary glTF file (the first 4 bytes are not 'glTF'); the "
                     "file is corrupt or has the wrong extension");
  }
  if (bytes.empty()) throw InputError(source + ": the file is empty");

  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  ImageStash stash;
  loader.SetImageLoader(&stash_image, &stash);
  std::string err, warn;
  std::string base_dir = path.parent_path().string();
  if (base_dir.empty()) base_dir = ".";
  bool ok = false;
  try {
    if (binary) {
      ok = loader.LoadBinaryFromMemory(&model, &err, &warn, bytes.data(),
                                       static_cast<unsigned int>(bytes.size()), base_dir);
    } else {
      ok = loader.LoadASCIIFromString(&model, &err, &warn,
                                      reinterpret_cast<const char*>(bytes.data()),
                                      static_cast<unsigned int>(bytes.size()), base_dir);
    }
  } catch (const std::exception& e) {
    err += e.what();
    ok = false;
  }
  auto trim = [](std::string s) {
    while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
    return s;
  };
  if (!ok) {
    throw InputError(source + ": cannot read this glTF 2.0 " + (binary ? "binary " : "") +
                     "file (truncated, corrupt, or a file it refers to is missing): " + trim(err));
  }
  // tinygltf's warnings come one per line.
  std::size_t start = 0;
  while (start < warn.size()) {
    std::size_t end = warn.find('\n', start);
    if (end == std::string::npos) end = warn.size();
    const std::string line = trim(warn.substr(start, end - start));
    if (!line.empty()) add_warning(report, source, line);
    start = end + 1;
  }

  Mesh mesh = GltfReader(model, stash, source, report).read();
  io_detail::finish_mesh(mesh, path, report);
  return mesh;
}

}  // namespace e3d
