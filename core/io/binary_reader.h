// Bounds-checked reading of little- or big-endian binary records from a buffer in memory;
// errors read "PATH:byte OFFSET: what".
#pragma once

#include <bit>
#include <cstdint>
#include <cstring>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace tetflow::io {

template <typename T>
inline T ByteSwap(T v) {
  if constexpr (sizeof(T) == 1) {
    return v;
  } else {
    unsigned char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    for (size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
    std::memcpy(&v, b, sizeof(T));
    return v;
  }
}

class BinaryReader {
 public:
  BinaryReader(absl::string_view data, absl::string_view path, size_t base_offset = 0)
      : data_(data), path_(path), base_(base_offset) {}

  void set_swap(bool swap) { swap_ = swap; }
  bool swap() const { return swap_; }
  size_t offset() const { return pos_; }
  size_t file_offset() const { return base_ + pos_; }
  size_t remaining() const { return data_.size() - pos_; }
  void Seek(size_t pos) { pos_ = pos; }
  const char* cursor() const { return data_.data() + pos_; }

  // Reads one value; false (and an error via Truncated) when not enough bytes remain.
  template <typename T>
  bool Get(T* v) {
    if (remaining() < sizeof(T)) return false;
    std::memcpy(v, data_.data() + pos_, sizeof(T));
    if (swap_) *v = ByteSwap(*v);
    pos_ += sizeof(T);
    return true;
  }
  bool Skip(size_t n) {
    if (remaining() < n) return false;
    pos_ += n;
    return true;
  }

  absl::Status Error(absl::string_view what) const { return ErrorAt(file_offset(), what); }
  absl::Status ErrorAt(size_t offset, absl::string_view what) const {
    return absl::InvalidArgumentError(absl::StrCat(path_, ":byte ", offset, ": ", what));
  }
  absl::Status Truncated(absl::string_view what) const {
    return Error(absl::StrCat("unexpected end of file while reading ", what,
                              " (the file is truncated or a count is wrong)"));
  }
  // Fails unless `count` records of `bytes` each fit in the remaining bytes.
  absl::Status CheckCount(uint64_t count, size_t bytes, absl::string_view what) const {
    if (bytes > 0 && count > remaining() / bytes)
      return Error(absl::StrCat(what, " count ", count, " needs ", bytes, " bytes each but only ",
                                remaining(), " bytes are left (truncated file or wrong count)"));
    return absl::OkStatus();
  }

 private:
  absl::string_view data_;
  std::string path_;
  size_t base_;
  size_t pos_ = 0;
  bool swap_ = false;
};

template <typename T>
inline void AppendRaw(std::string* out, T v, bool big_endian = false) {
  if (big_endian != (std::endian::native == std::endian::big)) v = ByteSwap(v);
  out->append(reinterpret_cast<const char*>(&v), sizeof(T));
}

}  // namespace tetflow::io
