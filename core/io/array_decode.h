// Whole-array decoding for the readers whose files hold typed arrays (VTK XML and legacy, gmsh
// binary): base64 over a whole array by table, and binary values of a type named once per
// array converted in one loop, instead of element by element through a generic reader.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

#include "absl/strings/string_view.h"
#include "core/io/binary_reader.h"

namespace tetflow::io {

enum class ValueType {
  kInt8, kUInt8, kInt16, kUInt16, kInt32, kUInt32, kInt64, kUInt64, kFloat32, kFloat64
};

inline size_t ValueSize(ValueType t) {
  switch (t) {
    case ValueType::kInt8: case ValueType::kUInt8: return 1;
    case ValueType::kInt16: case ValueType::kUInt16: return 2;
    case ValueType::kInt32: case ValueType::kUInt32: case ValueType::kFloat32: return 4;
    default: return 8;
  }
}
inline bool IsFloat(ValueType t) { return t == ValueType::kFloat32 || t == ValueType::kFloat64; }

// Decodes base64 text, skipping whitespace anywhere, and appends the bytes to `out`. Padding
// ('=') may only end the text; an unpadded tail of 2 or 3 characters is accepted. False on any
// other character, on a lone trailing character, or on text after the padding.
bool DecodeBase64(absl::string_view in, std::string* out);

namespace internal {
template <typename S, typename T>
int64_t ConvertAs(const char* raw, size_t n, bool swap, T* out) {
  for (size_t i = 0; i < n; ++i) {
    S v;
    std::memcpy(&v, raw + i * sizeof(S), sizeof(S));
    if (swap) v = ByteSwap(v);
    if constexpr (std::is_floating_point_v<S>) {
      if (!std::isfinite(v)) return static_cast<int64_t>(i);
      out[i] = static_cast<T>(v);
    } else if constexpr (std::is_same_v<S, uint64_t>) {
      out[i] = static_cast<T>(static_cast<int64_t>(v));
    } else {
      out[i] = static_cast<T>(v);
    }
  }
  return -1;
}
}  // namespace internal

// Converts `n` values of `type` stored at `raw` (byte-swapped when `swap`) to T, in one loop
// per type. UInt64 values go through int64 as the element-wise readers did. Returns the index
// of the first non-finite floating-point value (the values before it are converted), or -1.
template <typename T>
int64_t ConvertValues(const char* raw, size_t n, ValueType type, bool swap, T* out) {
  using internal::ConvertAs;
  switch (type) {
    case ValueType::kInt8: return ConvertAs<int8_t>(raw, n, swap, out);
    case ValueType::kUInt8: return ConvertAs<uint8_t>(raw, n, swap, out);
    case ValueType::kInt16: return ConvertAs<int16_t>(raw, n, swap, out);
    case ValueType::kUInt16: return ConvertAs<uint16_t>(raw, n, swap, out);
    case ValueType::kInt32: return ConvertAs<int32_t>(raw, n, swap, out);
    case ValueType::kUInt32: return ConvertAs<uint32_t>(raw, n, swap, out);
    case ValueType::kInt64: return ConvertAs<int64_t>(raw, n, swap, out);
    case ValueType::kUInt64: return ConvertAs<uint64_t>(raw, n, swap, out);
    case ValueType::kFloat32: return ConvertAs<float>(raw, n, swap, out);
    case ValueType::kFloat64: return ConvertAs<double>(raw, n, swap, out);
  }
  return -1;
}

}  // namespace tetflow::io
