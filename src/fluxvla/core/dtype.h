// Element types of fluxvla::Array and the 16-bit float storage types.
//
// Float16 (IEEE 754 binary16) and BFloat16 (truncated binary32) are storage-only: convert to
// float to compute. Conversions round to nearest, ties to even; NaN stays NaN; overflow gives inf.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>

namespace fluxvla {

enum class DType : uint8_t {
  kBool,
  kUInt8,
  kInt8,
  kInt16,
  kInt32,
  kInt64,
  kFloat16,
  kBFloat16,
  kFloat32,
  kFloat64,
};

struct Float16 {
  uint16_t bits = 0;
  static Float16 from_float(float value);
  float to_float() const;
  friend bool operator==(Float16 a, Float16 b) { return a.bits == b.bits; }
};

struct BFloat16 {
  uint16_t bits = 0;
  static BFloat16 from_float(float value);
  float to_float() const;
  friend bool operator==(BFloat16 a, BFloat16 b) { return a.bits == b.bits; }
};

// Bytes per element (bool is one byte, 0 or 1).
size_t dtype_size(DType dtype);
// numpy-style name: "bool", "uint8", "int8", "int16", "int32", "int64", "float16", "bfloat16",
// "float32", "float64".
std::string_view dtype_name(DType dtype);
// Inverse of dtype_name; nullopt for unknown names.
std::optional<DType> dtype_from_name(std::string_view name);
bool is_floating(DType dtype);

// Compile-time mapping from C++ element type to DType.
template <class T>
struct DTypeOf;
template <>
struct DTypeOf<bool> {
  static constexpr DType value = DType::kBool;
};
template <>
struct DTypeOf<uint8_t> {
  static constexpr DType value = DType::kUInt8;
};
template <>
struct DTypeOf<int8_t> {
  static constexpr DType value = DType::kInt8;
};
template <>
struct DTypeOf<int16_t> {
  static constexpr DType value = DType::kInt16;
};
template <>
struct DTypeOf<int32_t> {
  static constexpr DType value = DType::kInt32;
};
template <>
struct DTypeOf<int64_t> {
  static constexpr DType value = DType::kInt64;
};
template <>
struct DTypeOf<Float16> {
  static constexpr DType value = DType::kFloat16;
};
template <>
struct DTypeOf<BFloat16> {
  static constexpr DType value = DType::kBFloat16;
};
template <>
struct DTypeOf<float> {
  static constexpr DType value = DType::kFloat32;
};
template <>
struct DTypeOf<double> {
  static constexpr DType value = DType::kFloat64;
};

template <class T>
inline constexpr DType dtype_of = DTypeOf<T>::value;

}  // namespace fluxvla
