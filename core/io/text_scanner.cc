#include "core/io/text_scanner.h"

#include <algorithm>

#include "absl/strings/str_format.h"

namespace tetflow::io {

absl::Status CheckLooksLikeText(absl::string_view data, absl::string_view path) {
  const size_t n = std::min<size_t>(data.size(), 4096);
  size_t odd = 0, line = 1;
  for (size_t i = 0; i < n; ++i) {
    const unsigned char c = static_cast<unsigned char>(data[i]);
    if (c == '\n') ++line;
    if (c == 0)
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s:%d: byte %d is a NUL byte: this is a binary file, not text (wrong format or "
          "extension?)",
          path, line, i));
    if (c < 32 && c != '\n' && c != '\r' && c != '\t' && c != '\f' && c != '\v') ++odd;
  }
  if (n > 0 && odd * 10 > n)
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s:1: %d of the first %d bytes are control characters: this is a binary file, not "
        "text (wrong format or extension?)",
        path, odd, n));
  return absl::OkStatus();
}

}  // namespace tetflow::io
