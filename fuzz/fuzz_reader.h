// One reader fed arbitrary bytes: it must return a mesh or an error, never crash, hang or
// allocate past the decoded-size budget (libFuzzer's -rss_limit_mb catches the last).
#pragma once

#include <cstddef>
#include <cstdint>

#include "absl/strings/string_view.h"
#include "core/io/mesh_io.h"

namespace tetflow::fuzz {

// The budget the targets run with: small, so that an unbounded allocation shows.
inline constexpr int64_t kDecodedBudget = int64_t{64} << 20;

inline void ReadAs(MeshFormat format, const char* name, const uint8_t* data, size_t size) {
  ReadOptions ro;
  ro.format = format;
  ro.max_decoded_bytes = kDecodedBudget;
  auto m = ReadMeshFromBytes(absl::string_view(reinterpret_cast<const char*>(data), size), name, ro);
  if (m.ok() && m->labels.size() != m->tets.size()) __builtin_trap();  // a reader's invariant
}

}  // namespace tetflow::fuzz
