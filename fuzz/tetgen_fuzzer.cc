// libFuzzer target: the TetGen reader. The input is the .node, .ele and .face files joined by
// the line "@@" (a missing part is empty).
#include <string>

#include "core/io/formats.h"
#include "core/mesh/validate.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view in(reinterpret_cast<const char*>(data), size);
  absl::string_view part[3];
  size_t at = 0;
  for (int i = 0; i < 3; ++i) {
    const size_t sep = i < 2 ? in.find("\n@@\n", at) : absl::string_view::npos;
    part[i] = in.substr(std::min(at, in.size()), sep == absl::string_view::npos ? absl::string_view::npos : sep - at);
    if (sep == absl::string_view::npos) break;
    at = sep + 4;
  }
  tetflow::io::ParsedMesh p;
  if (tetflow::io::ParseTetgen(part[0], "f.node", part[1], "f.ele", part[2], "f.face", &p).ok()) {
    // What ReadMesh does next: index checks, then validation and orientation.
    const int64_t nv = int64_t(p.mesh.points.size());
    for (const auto& t : p.mesh.tets)
      for (int32_t v : t)
        if (v < 0 || v >= nv) return 0;
    for (const auto& t : p.mesh.triangles)
      for (int32_t v : t)
        if (v < 0 || v >= nv) return 0;
    if (p.mesh.labels.size() != p.mesh.tets.size()) __builtin_trap();
    tetflow::ValidateReport r;
    tetflow::ValidateAndOrient(p.mesh, {}, nullptr, &r).IgnoreError();
  }
  return 0;
}
