// Reading and writing segmented meshes in the formats users have. Format from the extension
// (overridable); ".gz" on any of them. Labels are preserved bit-exactly.
#pragma once

#include <cstdint>
#include <string>
#include "absl/strings/string_view.h"
#include <vector>

#include "absl/status/statusor.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/segmented_mesh.h"
#include "core/mesh/validate.h"

namespace tetflow {

enum class MeshFormat {
  kAuto,         // from the file name
  kMedit,        // .mesh (ASCII)
  kMeditBinary,  // .meshb
  kGmsh22,       // .msh version 2.2
  kGmsh41,       // .msh version 4.1 (the default for writing .msh)
  kVtu,          // VTK XML unstructured grid
  kVtk,          // legacy VTK
  kTetgen,       // .node + .ele (path names either file, or the stem)
};

// "mesh", "meshb", "msh", "msh2", "msh4", "vtu", "vtk", "tetgen"/"node"/"ele" (case-insensitive).
absl::StatusOr<MeshFormat> ParseFormatName(absl::string_view name);
std::string FormatName(MeshFormat f);
// From a path's extension, ignoring a trailing ".gz". kAuto when unknown.
MeshFormat FormatFromPath(absl::string_view path);

struct ReadOptions {
  MeshFormat format = MeshFormat::kAuto;
  ValidateOptions validate;
  bool skip_validation = false;  // for tools that want the raw file content
  // Keep the tet neighbours that validation builds in ReadReport::neighbors (ComputeStats and
  // the engine can take them instead of building them again).
  bool keep_neighbors = false;
  // Decoded-size budget: the bytes that compressed or encoded input (gzip, VTU zlib blocks and
  // base64) may expand to, in total. Over it the read fails with RESOURCE_EXHAUSTED naming the
  // limit, before the memory is allocated. <= 0: no limit.
  int64_t max_decoded_bytes = kDefaultMaxDecodedBytes;
  static constexpr int64_t kDefaultMaxDecodedBytes = int64_t{4096} << 20;
};

struct ReadReport {
  MeshFormat format = MeshFormat::kAuto;
  size_t bytes = 0;                   // bytes parsed (uncompressed)
  size_t reoriented = 0;              // tets flipped to positive orientation
  std::vector<std::string> ignored;   // sections/keywords knowingly ignored, one line each
  TetNeighbors neighbors;             // with keep_neighbors and validation; empty otherwise
};

// Errors are InvalidArgument (bad content) or NotFound/PermissionDenied (file), and their
// message starts with "PATH:" and names the line (ASCII) or byte offset (binary).
absl::StatusOr<SegmentedMesh> ReadMesh(const std::string& path, const ReadOptions& options = {},
                                       ReadReport* report = nullptr);
// The same from bytes in memory (the server's "file bytes in a named format"); `name` is used
// in messages and, with format kAuto, for the extension. Not for kTetgen.
absl::StatusOr<SegmentedMesh> ReadMeshFromBytes(absl::string_view bytes, absl::string_view name,
                                                const ReadOptions& options = {},
                                                ReadReport* report = nullptr);

struct WriteOptions {
  MeshFormat format = MeshFormat::kAuto;
  bool binary = false;    // gmsh binary, VTU base64 binary (ASCII otherwise)
  bool compress = false;  // VTU: zlib-compressed binary blocks
  bool gzip = false;      // forced by a ".gz" path
};

// Writes to a temporary beside `path`, then renames: never leaves a half-written file.
absl::Status WriteMesh(const SegmentedMesh& mesh, const std::string& path,
                       const WriteOptions& options = {});
// The same into memory. Not for kTetgen.
absl::StatusOr<std::string> WriteMeshToBytes(const SegmentedMesh& mesh, MeshFormat format,
                                             const WriteOptions& options = {});

}  // namespace tetflow
