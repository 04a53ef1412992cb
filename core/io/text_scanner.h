// A fast tokenizer over a whole file held in memory, tracking line numbers so that every
// error reads "PATH:LINE: what". Numbers are parsed with std::from_chars (no locale, no
// iostreams); whitespace is spaces, tabs, CR and newlines; an optional comment character
// starts a comment that runs to the end of the line.
#pragma once

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace tetflow::io {

class TextScanner {
 public:
  TextScanner(absl::string_view data, absl::string_view path, char comment = '\0')
      : p_(data.data()), begin_(data.data()), end_(data.data() + data.size()), path_(path),
        comment_(comment) {}

  // Skips whitespace and comments; true if something is left.
  bool More() {
    SkipSpace();
    return p_ < end_;
  }

  void SkipSpace() {
    while (p_ < end_) {
      const char c = *p_;
      if (c == '\n') {
        ++line_;
        ++p_;
      } else if (c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v') {
        ++p_;
      } else if (comment_ != '\0' && c == comment_) {
        while (p_ < end_ && *p_ != '\n') ++p_;
      } else {
        break;
      }
    }
  }

  // Skips spaces and tabs only (not newlines).
  void SkipBlanks() {
    while (p_ < end_ && (*p_ == ' ' || *p_ == '\t' || *p_ == '\r')) ++p_;
  }

  // The next whitespace-delimited token (empty at the end of the data).
  absl::string_view Word() {
    SkipSpace();
    const char* s = p_;
    while (p_ < end_ && !IsSpace(*p_) && !(comment_ != '\0' && *p_ == comment_)) ++p_;
    return absl::string_view(s, p_ - s);
  }
  // The next token without consuming it.
  absl::string_view PeekWord() {
    const char* save = p_;
    const size_t save_line = line_;
    SkipSpace();
    const char* s = p_;
    while (s < end_ && !IsSpace(*s)) ++s;
    const absl::string_view w(p_, s - p_);
    p_ = save;
    line_ = save_line;
    return w;
  }

  // Parses an integer token. On failure returns an error naming what was expected.
  absl::Status Int(int64_t* v, absl::string_view what) {
    SkipSpace();
    if (p_ >= end_) return Truncated(what);
    const char* s = p_;
    if (*s == '+') ++s;
    auto r = std::from_chars(s, end_, *v);
    if (r.ec != std::errc() || (r.ptr < end_ && !IsSpace(*r.ptr) && *r.ptr != comment_)) {
      if (r.ec == std::errc::result_out_of_range)
        return Error(absl::StrCat(what, ": integer '", Token(), "' is out of range"));
      return Error(absl::StrCat("expected an integer (", what, "), found '", Token(), "'"));
    }
    p_ = r.ptr;
    return absl::OkStatus();
  }
  // An integer that must fit int32.
  absl::Status Int32(int32_t* v, absl::string_view what) {
    int64_t x;
    if (auto s = Int(&x, what); !s.ok()) return s;
    if (x < INT32_MIN || x > INT32_MAX)
      return Error(absl::StrCat(what, ": ", x, " does not fit a 32-bit integer"));
    *v = static_cast<int32_t>(x);
    return absl::OkStatus();
  }
  // Parses a floating-point token; NaN and infinities are errors.
  absl::Status Double(double* v, absl::string_view what) {
    SkipSpace();
    if (p_ >= end_) return Truncated(what);
    const char* s = p_;
    if (*s == '+') ++s;
    auto r = std::from_chars(s, end_, *v);
    if (r.ec != std::errc() || (r.ptr < end_ && !IsSpace(*r.ptr) && *r.ptr != comment_)) {
      if (r.ec == std::errc::result_out_of_range)
        return Error(absl::StrCat(what, ": '", Token(), "' is out of the range of a double"));
      return Error(absl::StrCat("expected a number (", what, "), found '", Token(), "'"));
    }
    if (!std::isfinite(*v))
      return Error(absl::StrCat(what, ": non-finite value '", Token(), "'"));
    p_ = r.ptr;
    return absl::OkStatus();
  }

  // Skips to just after the next newline.
  void SkipLine() {
    while (p_ < end_ && *p_ != '\n') ++p_;
    if (p_ < end_) {
      ++p_;
      ++line_;
    }
  }
  // The rest of the current line (without the newline, which is not consumed).
  absl::string_view RestOfLine() {
    const char* s = p_;
    while (p_ < end_ && *p_ != '\n') ++p_;
    const char* e = p_;
    while (e > s && (e[-1] == '\r' || e[-1] == ' ' || e[-1] == '\t')) --e;
    return absl::string_view(s, e - s);
  }
  // True if only blanks remain before the end of the line.
  bool AtEndOfLine() {
    SkipBlanks();
    return p_ >= end_ || *p_ == '\n' || (comment_ != '\0' && *p_ == comment_);
  }

  size_t line() const { return line_; }
  size_t offset() const { return static_cast<size_t>(p_ - begin_); }
  size_t remaining() const { return static_cast<size_t>(end_ - p_); }
  const char* cursor() const { return p_; }
  const char* end() const { return end_; }
  // Moves to an absolute position, counting the newlines passed over.
  void SeekForward(const char* q) {
    line_ += static_cast<size_t>(std::count(p_, q, '\n'));
    p_ = q;
  }
  const std::string& path() const { return path_; }

  // "PATH:LINE: what"
  absl::Status Error(absl::string_view what) const { return ErrorAt(line_, what); }
  absl::Status ErrorAt(size_t line, absl::string_view what) const {
    return absl::InvalidArgumentError(absl::StrCat(path_, ":", line, ": ", what));
  }
  absl::Status Truncated(absl::string_view what) const {
    return Error(absl::StrCat("unexpected end of file while reading ", what,
                              " (the file is truncated or a count is wrong)"));
  }
  // Fails unless `count` records of at least `min_bytes` each can fit in the remaining bytes:
  // a count is never trusted for an allocation.
  absl::Status CheckCount(int64_t count, size_t min_bytes, absl::string_view what) const {
    if (count < 0) return Error(absl::StrCat("negative ", what, " count ", count));
    if (static_cast<uint64_t>(count) > remaining() / min_bytes)
      return Error(absl::StrCat(what, " count ", count, " cannot fit in the ", remaining(),
                                " bytes left in the file (truncated file or wrong count)"));
    return absl::OkStatus();
  }

  static bool IsSpace(char c) {
    return c == ' ' || c == '\n' || c == '\t' || c == '\r' || c == '\f' || c == '\v';
  }

 private:
  // The token at the cursor, shortened for messages.
  std::string Token() const {
    const char* s = p_;
    while (s < end_ && !IsSpace(*s) && s - p_ < 40) ++s;
    std::string t(p_, s - p_);
    for (char& c : t)
      if (static_cast<unsigned char>(c) < 32 || static_cast<unsigned char>(c) >= 127) c = '?';
    return t;
  }

  const char* p_;
  const char* begin_;
  const char* end_;
  std::string path_;
  char comment_;
  size_t line_ = 1;
};

// Fails if the first bytes of a file meant to be text contain a NUL byte or many non-text
// bytes (a binary file given as text).
absl::Status CheckLooksLikeText(absl::string_view data, absl::string_view path);

// Shortest representation that reads back to the same double (std::to_chars).
inline void AppendDouble(std::string* out, double v) {
  char buf[32];
  auto r = std::to_chars(buf, buf + sizeof buf, v);
  out->append(buf, r.ptr - buf);
}
inline void AppendInt(std::string* out, int64_t v) {
  char buf[24];
  auto r = std::to_chars(buf, buf + sizeof buf, v);
  out->append(buf, r.ptr - buf);
}

}  // namespace tetflow::io
