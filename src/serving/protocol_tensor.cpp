// The protocol's tensors (serving/protocol.hpp): datatypes, shapes, construction and conversion
// to float. The messages that carry them are protocol.cpp.
#include <cstring>
#include <limits>
#include <string>
#include <type_traits>
#include <utility>

#include "core/error.hpp"
#include "serving/protocol.hpp"
#include "serving/protocol_detail.hpp"

namespace e3d::oip {

using detail::half_to_float;
using detail::visit_numeric;

namespace {

struct TypeInfo {
  DataType type;
  std::string_view name;
  std::size_t size;
};

constexpr TypeInfo kTypes[] = {{DataType::fp32, "FP32", 4},     {DataType::fp64, "FP64", 8},
                               {DataType::fp16, "FP16", 2},     {DataType::int8, "INT8", 1},
                               {DataType::int16, "INT16", 2},   {DataType::int32, "INT32", 4},
                               {DataType::int64, "INT64", 8},   {DataType::uint8, "UINT8", 1},
                               {DataType::uint16, "UINT16", 2}, {DataType::uint32, "UINT32", 4},
                               {DataType::uint64, "UINT64", 8}, {DataType::boolean, "BOOL", 1},
                               {DataType::bytes, "BYTES", 0}};

const TypeInfo& info(DataType type) {
  for (const TypeInfo& t : kTypes) {
    if (t.type == type) return t;
  }
  return kTypes[0];
}

}  // namespace

std::string_view datatype_name(DataType type) { return info(type).name; }

DataType parse_datatype(std::string_view name) {
  std::string valid;
  for (const TypeInfo& t : kTypes) {
    if (t.name == name) return t.type;
    valid += (valid.empty() ? "" : ", ") + std::string(t.name);
  }
  throw InputError("unsupported datatype '" + std::string(name).substr(0, 40) +
                   "'; accepted: " + valid);
}

std::size_t datatype_size(DataType type) { return info(type).size; }

std::size_t element_count(std::span<const std::int64_t> shape) {
  std::size_t n = 1;
  for (std::int64_t d : shape) {
    if (d < 0) throw InputError("negative dimension in shape " + shape_text(shape));
    const auto u = static_cast<std::size_t>(d);
    if (u != 0 && n > std::numeric_limits<std::size_t>::max() / u / 8) {
      throw InputError("shape " + shape_text(shape) + " is too large");
    }
    n *= u;
  }
  return n;
}

std::string shape_text(std::span<const std::int64_t> shape) {
  std::string s = "[";
  for (std::size_t i = 0; i < shape.size(); ++i) {
    s += (i ? ", " : "") + std::to_string(shape[i]);
  }
  return s + "]";
}

Tensor fp32_tensor(std::string name, std::vector<std::int64_t> shape,
                   std::span<const float> values) {
  if (element_count(shape) != values.size()) {
    throw InputError("tensor '" + name + "': " + std::to_string(values.size()) +
                     " values for shape " + shape_text(shape));
  }
  Tensor t;
  t.name = std::move(name);
  t.datatype = DataType::fp32;
  t.shape = std::move(shape);
  t.raw.resize(values.size() * sizeof(float));
  if (!values.empty()) std::memcpy(t.raw.data(), values.data(), t.raw.size());
  return t;
}

Tensor bytes_tensor(std::string name, std::vector<std::string> values) {
  Tensor t;
  t.name = std::move(name);
  t.datatype = DataType::bytes;
  t.shape = {static_cast<std::int64_t>(values.size())};
  t.strings = std::move(values);
  return t;
}

std::vector<float> to_float(const Tensor& t) {
  if (t.datatype == DataType::bytes) {
    throw InputError("tensor '" + t.name + "' is BYTES, a numeric tensor was expected");
  }
  if (t.datatype == DataType::fp32) {
    std::vector<float> out(t.raw.size() / sizeof(float));
    if (!out.empty()) std::memcpy(out.data(), t.raw.data(), out.size() * sizeof(float));
    return out;
  }
  const bool half = t.datatype == DataType::fp16;
  return visit_numeric(t.datatype, [&]<typename T>(T) {
    const std::size_t n = t.raw.size() / sizeof(T);
    std::vector<float> out(n);
    for (std::size_t i = 0; i < n; ++i) {
      T v;
      std::memcpy(&v, t.raw.data() + i * sizeof(T), sizeof(T));
      if constexpr (std::is_same_v<T, std::uint16_t>) {
        out[i] = half ? half_to_float(v) : static_cast<float>(v);
      } else {
        out[i] = static_cast<float>(v);
      }
    }
    return out;
  });
}

bool shape_matches(std::span<const std::int64_t> declared, std::span<const std::int64_t> actual) {
  if (declared.size() != actual.size()) return false;
  for (std::size_t i = 0; i < declared.size(); ++i) {
    if (declared[i] != -1 && declared[i] != actual[i]) return false;
  }
  return true;
}

}  // namespace e3d::oip
