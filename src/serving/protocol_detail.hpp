#pragma once
// Internal to serving/protocol*.cpp: the FP16 conversions and the element types of the numeric
// datatypes, shared by the tensor helpers (protocol_tensor.cpp) and the message codec
// (protocol.cpp).

#include <cmath>
#include <cstdint>
#include <cstring>

#include "core/error.hpp"
#include "serving/protocol.hpp"

namespace e3d::oip::detail {

// IEEE half → float (FP16 tensors; normal, subnormal, inf and NaN).
inline float half_to_float(std::uint16_t h) {
  const std::uint32_t sign = (h & 0x8000u) << 16;
  const std::uint32_t exp = (h >> 10) & 0x1fu;
  const std::uint32_t man = h & 0x3ffu;
  float f;
  if (exp == 0) {
    f = std::ldexp(static_cast<float>(man), -24);
    if (sign) f = -f;
    return f;
  }
  const std::uint32_t bits =
      exp == 31 ? sign | 0x7f800000u | (man << 13) : sign | ((exp + 112) << 23) | (man << 13);
  std::memcpy(&f, &bits, 4);
  return f;
}

inline std::uint16_t float_to_half(float f) {
  // Round-to-nearest is not needed here: FP16 is only parsed from JSON for completeness.
  std::uint32_t x;
  std::memcpy(&x, &f, 4);
  const std::uint16_t sign = static_cast<std::uint16_t>((x >> 16) & 0x8000u);
  const int exp = static_cast<int>((x >> 23) & 0xffu) - 127 + 15;
  const std::uint32_t man = x & 0x7fffffu;
  if (exp <= 0) return sign;
  if (exp >= 31) return static_cast<std::uint16_t>(sign | 0x7c00u);
  return static_cast<std::uint16_t>(sign | (exp << 10) | (man >> 13));
}

// Calls f(T{}) with the C++ element type of a numeric datatype (FP16 as uint16_t bits).
template <typename F>
auto visit_numeric(DataType type, F&& f) {
  switch (type) {
    case DataType::fp32:
      return f(float{});
    case DataType::fp64:
      return f(double{});
    case DataType::fp16:
      return f(std::uint16_t{});
    case DataType::int8:
      return f(std::int8_t{});
    case DataType::int16:
      return f(std::int16_t{});
    case DataType::int32:
      return f(std::int32_t{});
    case DataType::int64:
      return f(std::int64_t{});
    case DataType::uint8:
    case DataType::boolean:
      return f(std::uint8_t{});
    case DataType::uint16:
      return f(std::uint16_t{});
    case DataType::uint32:
      return f(std::uint32_t{});
    case DataType::uint64:
      return f(std::uint64_t{});
    case DataType::bytes:
      break;
  }
  throw InputError("BYTES is not a numeric datatype");
}

}  // namespace e3d::oip::detail
