#include "core/io/decode_budget.h"

#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace tetflow::io {

int64_t DecodeBudget::left() const {
  if (limit_ <= 0) return std::numeric_limits<int64_t>::max();
  return limit_ - used_;
}

absl::Status DecodeBudget::Take(uint64_t bytes, absl::string_view where, absl::string_view what) {
  if (limit_ > 0 && bytes > static_cast<uint64_t>(left())) return Exceeded(where, what);
  used_ += static_cast<int64_t>(bytes);
  return absl::OkStatus();
}

absl::Status DecodeBudget::Exceeded(absl::string_view where, absl::string_view what) const {
  return absl::ResourceExhaustedError(absl::StrFormat(
      "%s: %s would decode to more than the decoded-size limit of %d bytes (%.0f MiB; "
      "max_decoded_mb)",
      where, what, limit_, static_cast<double>(limit_) / (1 << 20)));
}

}  // namespace tetflow::io
