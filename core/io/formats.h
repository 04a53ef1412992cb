// Internal interface between the dispatcher (mesh_io.cc) and the per-format readers and
// writers. Readers parse a whole file held in memory; writers build the file in memory and
// mesh_io.cc writes it atomically (and gzip-compressed when asked).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/io/decode_budget.h"
#include "core/io/mesh_io.h"
#include "core/mesh/segmented_mesh.h"

namespace tetflow::io {

// What a reader produces: the mesh plus where each tet and triangle came from.
struct ParsedMesh {
  SegmentedMesh mesh;
  std::vector<uint64_t> tet_where;  // per tet: line number (text) or byte offset (binary)
  std::vector<uint64_t> tri_where;  // per triangle, likewise
  bool where_is_byte = false;
  std::vector<std::string> ignored;       // knowingly ignored content, one line each
  MeshFormat format = MeshFormat::kAuto;  // the format actually read (e.g. the gmsh version)
  int index_base = 1;                     // how the file numbers vertices, for messages
};

// "line N" or "byte N" for tet/triangle i.
std::string WhereText(const ParsedMesh& p, uint64_t where);

// Readers. `path` is only used in messages ("PATH:LINE: what" / "PATH:byte N: what").
absl::Status ParseMedit(absl::string_view data, const std::string& path, ParsedMesh* out);
absl::Status ParseMeditBinary(absl::string_view data, const std::string& path, ParsedMesh* out);
absl::Status ParseGmsh(absl::string_view data, const std::string& path, ParsedMesh* out);
// `budget` (may be null: no limit) bounds what its base64 and zlib blocks decode to.
absl::Status ParseVtu(absl::string_view data, const std::string& path, ParsedMesh* out,
                      DecodeBudget* budget = nullptr);
absl::Status ParseVtk(absl::string_view data, const std::string& path, ParsedMesh* out);
// `face` may be empty (no .face file).
// Picks the cell-data label array by name (VTU and legacy VTK): the accepted names in order of
// preference; -1 when none matches.
int PickLabelArray(const std::vector<std::string>& names);
absl::Status ParseTetgen(absl::string_view node, const std::string& node_path,
                         absl::string_view ele, const std::string& ele_path,
                         absl::string_view face, const std::string& face_path, ParsedMesh* out);

// Writers.
std::string WriteMedit(const SegmentedMesh& mesh);
std::string WriteMeditBinary(const SegmentedMesh& mesh);
// A given .meshb version (1-4), for tests of every layout.
std::string WriteMeditBinaryVersion(const SegmentedMesh& mesh, int version);
std::string WriteGmsh22(const SegmentedMesh& mesh, bool binary);
std::string WriteGmsh41(const SegmentedMesh& mesh, bool binary);
absl::StatusOr<std::string> WriteVtu(const SegmentedMesh& mesh, bool binary, bool compress);
std::string WriteVtk(const SegmentedMesh& mesh, bool binary);
struct TetgenFiles {
  std::string node, ele, face;  // face empty when the mesh has no triangles
};
TetgenFiles WriteTetgen(const SegmentedMesh& mesh);

}  // namespace tetflow::io
