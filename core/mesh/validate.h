// Checks a freshly read mesh and orients its tets positively.
#pragma once

#include <cstddef>
#include <functional>
#include <string>

#include "absl/status/status.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/segmented_mesh.h"

namespace tetflow {

struct ValidateOptions {
  // Accept tets of zero (uncertifiable) volume, for later untangling. Off by default:
  // such a tet is an input error.
  bool allow_degenerate = false;
};

struct ValidateReport {
  size_t reoriented = 0;  // tets whose vertex order was flipped to make the volume positive
  size_t degenerate = 0;  // zero-volume tets accepted under allow_degenerate
};

// Names where tet t (0-based) came from, e.g. "line 1234" or "byte 5678"; may be empty.
using TetLocator = std::function<std::string(size_t)>;

// In order: finite coordinates, vertex ids in range, four distinct vertices per tet, labels >= 1,
// orientation (a negative tet is reordered by swapping its last two vertices and counted), zero
// volume (see orientation.h for the tolerance), duplicate tets, faces shared by 3+ tets.
// Triangles, when present, are checked for ids in range. The first problem found is returned,
// naming the tet (1-based, in file order) and `where(t)`. The face matching builds the tet
// neighbours; when `neighbors` is given they are kept there (for the oriented tets), so that
// callers need not build them again.
absl::Status ValidateAndOrient(SegmentedMesh& mesh, const ValidateOptions& options,
                               const TetLocator& where, ValidateReport* report,
                               TetNeighbors* neighbors = nullptr);

}  // namespace tetflow
