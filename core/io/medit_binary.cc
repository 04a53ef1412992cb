// (being written)
#include "absl/strings/str_cat.h"
#include "core/io/formats.h"

namespace tetflow::io {
absl::Status ParseMeditBinary(absl::string_view, const std::string& path, ParsedMesh*) {
  return absl::UnimplementedError(absl::StrCat(path, ": format not implemented yet"));
}
}  // namespace tetflow::io
namespace tetflow::io {
std::string WriteMeditBinary(const SegmentedMesh&) { return ""; }
}
