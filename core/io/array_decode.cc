#include "core/io/array_decode.h"

#include <array>

namespace tetflow::io {
namespace {

constexpr uint8_t kBad = 0xff, kSpace = 0xfe, kPad = 0xfd;

constexpr std::array<uint8_t, 256> MakeTable() {
  std::array<uint8_t, 256> t{};
  for (auto& x : t) x = kBad;
  const char* alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  for (int i = 0; i < 64; ++i) t[static_cast<uint8_t>(alphabet[i])] = static_cast<uint8_t>(i);
  for (char c : {' ', '\n', '\r', '\t', '\f', '\v'}) t[static_cast<uint8_t>(c)] = kSpace;
  t[static_cast<uint8_t>('=')] = kPad;
  return t;
}
constexpr std::array<uint8_t, 256> kTable = MakeTable();

}  // namespace

bool DecodeBase64(absl::string_view in, std::string* out) {
  const auto* p = reinterpret_cast<const uint8_t*>(in.data());
  const auto* end = p + in.size();
  const size_t old = out->size();
  out->resize(old + in.size() / 4 * 3 + 3);
  auto* o = reinterpret_cast<uint8_t*>(out->data() + old);
  uint32_t acc = 0;
  int have = 0;  // sextets in acc
  while (p < end) {
    // Fast path: four alphabet characters in a row.
    if (have == 0) {
      while (end - p >= 4) {
        const uint8_t a = kTable[p[0]], b = kTable[p[1]], c = kTable[p[2]], d = kTable[p[3]];
        if ((a | b | c | d) & 0xc0) break;
        const uint32_t v = (uint32_t{a} << 18) | (uint32_t{b} << 12) | (uint32_t{c} << 6) | d;
        o[0] = static_cast<uint8_t>(v >> 16);
        o[1] = static_cast<uint8_t>(v >> 8);
        o[2] = static_cast<uint8_t>(v);
        o += 3;
        p += 4;
      }
      if (p >= end) break;
    }
    const uint8_t x = kTable[*p++];
    if (x == kSpace) continue;
    if (x == kBad) return false;
    if (x == kPad) {
      // Padding ends the text: only more '=' (up to a whole quad) and whitespace may follow.
      if (have < 2) return false;
      for (; p < end; ++p) {
        const uint8_t y = kTable[*p];
        if (y != kSpace && y != kPad) return false;
      }
      break;
    }
    acc = (acc << 6) | x;
    if (++have == 4) {
      o[0] = static_cast<uint8_t>(acc >> 16);
      o[1] = static_cast<uint8_t>(acc >> 8);
      o[2] = static_cast<uint8_t>(acc);
      o += 3;
      acc = 0;
      have = 0;
    }
  }
  if (have == 1) return false;
  if (have == 2) {
    *o++ = static_cast<uint8_t>(acc >> 4);
  } else if (have == 3) {
    *o++ = static_cast<uint8_t>(acc >> 10);
    *o++ = static_cast<uint8_t>(acc >> 2);
  }
  out->resize(static_cast<size_t>(reinterpret_cast<char*>(o) - out->data()));
  return true;
}

}  // namespace tetflow::io
