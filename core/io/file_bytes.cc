#include "core/io/file_bytes.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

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
    size_t used = 0;
    // The buffer grows by doubling but never past the budget (plus one byte, to see that the
    // data goes on past it).
    const uint64_t cap = budget ? static_cast<uint64_t>(budget->left()) : UINT64_MAX;
    for (;;) {
      if (out.size() - used < (1u << 20)) {
        if (used > cap) {
          gzclose(gz);
          Release();
          return budget->Exceeded(path, "the gzip content");
        }
        const uint64_t grow = std::max<size_t>(out.size() * 2, 1u << 22);
        out.resize(static_cast<size_t>(std::min<uint64_t>(grow, cap == UINT64_MAX ? grow : cap + 1)));
      }
      const size_t want = std::min<size_t>(out.size() - used, 1u << 30);
      const int n = gzread(gz, out.data() + used, static_cast<unsigned>(want));
      if (n < 0) {
        int errnum = 0;
        const std::string msg = gzerror(gz, &errnum);
        gzclose(gz);
        return absl::InvalidArgumentError(
            absl::StrCat(path, ":byte ", used, " (uncompressed): gzip data is corrupt: ", msg));
      }
      if (n == 0) break;
      used += static_cast<size_t>(n);
      if (used > cap) {
        gzclose(gz);
        Release();
        return budget->Exceeded(path, "the gzip content");
      }
    }
    int errnum = 0;
    const std::string msg = gzerror(gz, &errnum);
    gzclose(gz);
    if (errnum != Z_OK)
      return absl::InvalidArgumentError(absl::StrCat(
          path, ":byte ", used, " (uncompressed): gzip data is corrupt or truncated: ", msg));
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
