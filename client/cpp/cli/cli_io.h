// Reading and writing meshes for the command line: --format / --allow-degenerate flags, and
// errors printed as "tetflow: PATH:LINE: what" with the right exit code.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "client/cpp/cli/command.h"
#include "core/io/mesh_io.h"

namespace tetflow::cli {

// Honours --format FORMAT (input format override), --allow-degenerate and --untangle (a tangled
// mesh is accepted, for the engine to untangle; refused otherwise). With `keep_neighbors`,
// report->neighbors holds the tet neighbours validation built. `allow_tangled`: accept a
// tangled mesh whatever the flags (stats reports the tangle).
absl::StatusOr<SegmentedMesh> ReadMeshForCli(const std::string& path, const ParsedArgs& args,
                                             ReadReport* report = nullptr,
                                             bool keep_neighbors = false,
                                             bool allow_tangled = false);
// Honours --out-format FORMAT, --binary, --compress.
absl::Status WriteMeshForCli(const SegmentedMesh& mesh, const std::string& path,
                             const ParsedArgs& args);
// Prints the error and returns kBadInput or kIoError.
int ReportReadError(const absl::Status& s);
int ReportWriteError(const absl::Status& s);

}  // namespace tetflow::cli
