#pragma once
// Accessor and buffer decoding of the glTF reader (gltf_read.cpp; internal to src/io): windows on
// buffers checked against their bounds, component types and strides, and the typed reads of
// accessors (sparse substitution included), because tinygltf 2.7 leaves most of that to the
// caller. Every failure is an InputError naming the file (`source`) and the accessor.

#include <tiny_gltf.h>

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <vector>

namespace e3d::io_detail {

// A bounds-checked window on a buffer: element k starts at data + k · stride.
struct ElementView {
  const std::uint8_t* data = nullptr;
  std::size_t stride = 0;
  std::size_t count = 0;
};

class GltfAccessors {
 public:
  // `max_elements`: the most elements an accessor may claim (ReadLimits: three per face).
  GltfAccessors(const tinygltf::Model& model, std::string source, std::size_t max_elements)
      : model_(model), source_(std::move(source)), max_elements_(max_elements) {}

  // `count` elements of `element_size` bytes from `byte_offset` into bufferView `buffer_view`
  // (its byteStride when `allow_stride`), all inside the view and its buffer.
  [[nodiscard]] ElementView view(int buffer_view, std::size_t byte_offset, std::size_t count,
                                 std::size_t element_size, bool allow_stride,
                                 const std::string& what) const;
  // count × components floats of accessor `index`, sparse substitution applied. `types` and
  // `component_types` list what the caller accepts; `force_normalized` treats integers as
  // normalized whatever the accessor says (COLOR_0, whose integers must be normalized).
  [[nodiscard]] std::vector<float> read_floats(int index, std::initializer_list<int> types,
                                               std::initializer_list<int> component_types,
                                               bool force_normalized, const std::string& what,
                                               int* components) const;
  [[nodiscard]] std::vector<std::uint32_t> read_indices(int index, const std::string& what) const;

 private:
  [[noreturn]] void fail(const std::string& message) const;

  const tinygltf::Model& model_;
  std::string source_;
  std::size_t max_elements_;
};

}  // namespace e3d::io_detail
