// The decoded-size budget of one read: how many bytes the compressed and encoded parts of an
// input (gzip, VTU zlib blocks and base64) may expand to in total. Checked before the memory is
// allocated, so that a small hostile file cannot make a reader allocate gigabytes.
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace tetflow::io {

class DecodeBudget {
 public:
  // limit_bytes <= 0: no limit.
  explicit DecodeBudget(int64_t limit_bytes) : limit_(limit_bytes) {}
  int64_t limit() const { return limit_; }
  int64_t used() const { return used_; }
  // Bytes still allowed (INT64_MAX without a limit).
  int64_t left() const;
  // Reserves `bytes` more decoded bytes. RESOURCE_EXHAUSTED naming `where`, `what` and the limit
  // when the total would pass it; nothing is reserved then.
  absl::Status Take(uint64_t bytes, absl::string_view where, absl::string_view what);
  // The RESOURCE_EXHAUSTED error for `where`/`what` (used when the size is only known while
  // decoding).
  absl::Status Exceeded(absl::string_view where, absl::string_view what) const;

 private:
  int64_t limit_;
  int64_t used_ = 0;
};

}  // namespace tetflow::io
