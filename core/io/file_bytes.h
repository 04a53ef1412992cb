// A whole input file in memory: mapped read-only from the page cache when it is a plain
// regular file (no copy, no zero-filled buffer: on this kind of machine fresh memory costs
// about as much as parsing it), or inflated into an owned buffer when gzip-compressed.
#pragma once

#include <cstddef>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "core/io/decode_budget.h"

namespace tetflow::io {

class FileBytes {
 public:
  FileBytes() = default;
  FileBytes(const FileBytes&) = delete;
  FileBytes& operator=(const FileBytes&) = delete;
  ~FileBytes() { Release(); }

  absl::string_view view() const {
    return map_ ? absl::string_view(static_cast<const char*>(map_), map_size_)
                : absl::string_view(owned_);
  }
  size_t size() const { return view().size(); }
  // Unmaps or frees the bytes.
  void Release();

  // Reads `path`: gzip content (by its magic bytes) is inflated with zlib; other regular files
  // are mapped (a file shrunk by another process while it is being parsed is the one case this
  // cannot defend against); anything else is read. Errors name the path. The inflated bytes of
  // gzip content are taken from `budget` (when given) as they are produced: RESOURCE_EXHAUSTED
  // before the buffer grows past it.
  absl::Status Read(const std::string& path, DecodeBudget* budget = nullptr);

 private:
  std::string owned_;
  void* map_ = nullptr;
  size_t map_size_ = 0;
};

// errno of a failed file operation as a status naming the path: NotFound, PermissionDenied or
// Unavailable.
absl::Status FileError(const std::string& path, absl::string_view what, int err);

}  // namespace tetflow::io
