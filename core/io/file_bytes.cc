#include "core/io/file_bytes.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <memory>

#include "absl/strings/str_cat.h"

namespace tetflow::io {

absl::Status FileError(const std::string& path, absl::string_view what, int err) {
  const std::string msg = absl::StrCat(path, ": ", what, ": ", std::strerror(err));
  if (err == ENOENT || err == ENOTDIR) return absl::NotFoundError(msg);
  if (err == EACCES || err == EPERM || err == EROFS) return absl::PermissionDeniedError(msg);
  return absl::UnavailableError(msg);
}

void FileBytes::Release() {
  if (map_) ::munmap(map_, map_size_);
  map_ = nullptr;
  map_size_ = 0;
  std::string().swap(owned_);
}

absl::Status FileBytes::Read(const std::string& path, DecodeBudget* budget) {
  Release();
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return FileError(path, "cannot open", errno);
  struct stat st;
  if (::fstat(fd, &st) != 0) {
    const int e = errno;
    ::close(fd);
    return FileError(path, "cannot stat", e);
  }
  if (S_ISDIR(st.st_mode)) {
    ::close(fd);
    return absl::InvalidArgumentError(absl::StrCat(path, ": is a directory, not a mesh file"));
  }
  unsigned char magic[2] = {0, 0};
  const ssize_t nm = ::pread(fd, magic, 2, 0);
  if (nm == 2 && magic[0] == 0x1f && magic[1] == 0x8b) {
    gzFile gz = gzdopen(fd, "rb");
    if (gz == nullptr) {
      ::close(fd);
      return FileError(path, "cannot open as gzip", errno);
    }
    gzbuffer(gz, 1 << 18);
    std::string& out = owned_;
    // Two passes: the first only counts the decoded bytes (stopping past the budget: a bomb is
    // refused having allocated nothing), the second reads them into one buffer of exactly that
    // size. Peak memory: the output, never a doubling buffer's extra half.
    const uint64_t cap = budget ? static_cast<uint64_t>(budget->left()) : UINT64_MAX;
    constexpr size_t kScratch = 1 << 18;
    std::unique_ptr<char[]> scratch(new char[kScratch]);
    auto pass = [&](char* dst, uint64_t dst_size, uint64_t* total) -> absl::Status {
      uint64_t used = 0;
      for (;;) {
        const bool into_dst = dst != nullptr && used < dst_size;
        char* at = into_dst ? dst + used : scratch.get();
        const size_t want = into_dst ? std::min<uint64_t>(dst_size - used, 1u << 30) : kScratch;
        const int n = gzread(gz, at, static_cast<unsigned>(want));
        if (n < 0) {
          int errnum = 0;
          const std::string msg = gzerror(gz, &errnum);
          return absl::InvalidArgumentError(
              absl::StrCat(path, ":byte ", used, " (uncompressed): gzip data is corrupt: ", msg));
        }
        if (n == 0) break;
        used += static_cast<size_t>(n);
        if (used > cap) break;
      }
      int errnum = 0;
      const std::string msg = gzerror(gz, &errnum);
      if (errnum != Z_OK)
        return absl::InvalidArgumentError(absl::StrCat(
            path, ":byte ", used, " (uncompressed): gzip data is corrupt or truncated: ", msg));
      *total = used;
      return absl::OkStatus();
    };
    uint64_t used = 0, again = 0;
    absl::Status s = pass(nullptr, 0, &used);
    if (s.ok() && used > cap) s = budget->Exceeded(path, "the gzip content");
    if (s.ok() && gzrewind(gz) != 0) s = absl::InternalError(absl::StrCat(path, ": cannot rewind the gzip stream"));
    if (s.ok()) {
      out.resize(static_cast<size_t>(used));
      s = pass(out.data(), used, &again);
      if (s.ok() && again != used)
        s = absl::InternalError(absl::StrCat(path, ": the gzip content read as ", used, " bytes, then ", again));
    }
    gzclose(gz);
    if (!s.ok()) {
      Release();
      return s;
    }
    out.resize(used);
    if (budget) return budget->Take(used, path, "the gzip content");
    return absl::OkStatus();
  }
  if (S_ISREG(st.st_mode) && st.st_size > 0) {
    // MAP_POPULATE maps the cached pages in one go instead of one fault per page.
    void* m = ::mmap(nullptr, static_cast<size_t>(st.st_size), PROT_READ,
                     MAP_PRIVATE | MAP_POPULATE, fd, 0);
    if (m != MAP_FAILED) {
      ::madvise(m, static_cast<size_t>(st.st_size), MADV_SEQUENTIAL);
      map_ = m;
      map_size_ = static_cast<size_t>(st.st_size);
      ::close(fd);
      return absl::OkStatus();
    }
  }
  // Not mappable (or empty, or not a regular file): read what there is.
  std::string& out = owned_;
  out.resize(static_cast<size_t>(std::max<off_t>(st.st_size, 0)));
  size_t got = 0;
  while (got < out.size()) {
    const ssize_t n = ::read(fd, out.data() + got, out.size() - got);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int e = errno;
      ::close(fd);
      return FileError(path, "read error", e);
    }
    if (n == 0) break;
    got += static_cast<size_t>(n);
  }
  out.resize(got);
  ::close(fd);
  return absl::OkStatus();
}

}  // namespace tetflow::io
