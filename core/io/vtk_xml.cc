// (being written)
#include "absl/strings/str_cat.h"
#include "core/io/formats.h"

namespace tetflow::io {
absl::Status ParseVtu(absl::string_view, const std::string& path, ParsedMesh*) {
  return absl::UnimplementedError(absl::StrCat(path, ": format not implemented yet"));
}
}  // namespace tetflow::io
namespace tetflow::io {
absl::StatusOr<std::string> WriteVtu(const SegmentedMesh&, bool, bool) { return absl::UnimplementedError("vtu"); }
}
