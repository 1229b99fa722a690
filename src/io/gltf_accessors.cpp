#include "io/gltf_accessors.hpp"

#include <algorithm>
#include <cstring>
#include <optional>

#include "core/error.hpp"
#include "io/io_common.hpp"

namespace e3d::io_detail {

namespace {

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

}  // namespace

void GltfAccessors::fail(const std::string& message) const {
  throw InputError(source_ + ": " + message);
}

ElementView GltfAccessors::view(int buffer_view, std::size_t byte_offset, std::size_t count,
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

std::vector<float> GltfAccessors::read_floats(int index, std::initializer_list<int> types,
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
  if (a.count > max_elements_) {
    throw over_limit(source_, name + " claims " + std::to_string(a.count) + " elements",
                     max_elements_, "three per face: max_faces, --max-faces");
  }
  const std::size_t elem = static_cast<std::size_t>(nc) * static_cast<std::size_t>(cs);
  // Bounds first, allocation after: a count the buffer cannot hold never reaches the allocator.
  std::optional<ElementView> v;
  if (a.bufferView >= 0) {
    v = view(a.bufferView, a.byteOffset, a.count, elem, true, name);
  } else if (!a.sparse.isSparse && a.count > max_elements_ / 3) {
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

std::vector<std::uint32_t> GltfAccessors::read_indices(int index, const std::string& what) const {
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

}  // namespace e3d::io_detail
