// Checks a freshly read mesh and orients its tets consistently; tells a writer's orientation
// convention (reordered silently) from a tangle (tets inverted in space: refused, or kept for
// untangling).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/segmented_mesh.h"

namespace tetflow {

struct ValidateOptions {
  // Accept tets of zero (uncertifiable) volume, for later untangling. Off by default:
  // such a tet is an input error.
  bool allow_degenerate = false;
  // Accept a tangled mesh (see ValidateAndOrient), for the engine's untangle option: its
  // inverted tets are kept in the consistent orientation, so with negative volume (and zero-
  // volume tets are accepted too). Off by default: a tangled mesh is an input error.
  bool allow_tangled = false;
  // Polled by the face matching (may be empty): CANCELLED when it answers true.
  std::function<bool()> cancelled;
};

struct ValidateReport {
  size_t reoriented = 0;  // tets whose vertex order was flipped to the consistent orientation
  size_t degenerate = 0;  // zero-volume tets accepted under allow_degenerate / allow_tangled
  size_t inverted = 0;    // tets inverted in space, accepted under allow_tangled
  size_t folded_faces = 0;  // interior faces whose two tets lie on one side (allow_tangled)
};

// Names where tet t (0-based) came from, e.g. "line 1234" or "byte 5678"; may be empty.
using TetLocator = std::function<std::string(size_t)>;

// In order: finite coordinates, vertex ids in range, four distinct vertices per tet, labels >= 1,
// triangles' ids in range, duplicate tets and faces shared by 3+ tets (a mesh the engine cannot
// work on: non-conforming), then orientation (OrientConsistently), then zero volume (see
// orientation.h for the tolerance) and the tangle: after the consistent orientation, tets with
// negative volume. A writer that used the other convention for all or some tets only needs the
// reordering (no tet is left negative); a tangle is refused unless options.allow_tangled, with a
// message that counts the inverted tets and folded faces, names the first few inverted tets
// (1-based, in file order, with `where(t)` and their labels) and the option that repairs it.
// The first problem found is returned. The face matching builds the tet neighbours; when
// `neighbors` is given they are kept there (for the oriented tets), so that callers need not
// build them again.
absl::Status ValidateAndOrient(SegmentedMesh& mesh, const ValidateOptions& options,
                               const TetLocator& where, ValidateReport* report,
                               TetNeighbors* neighbors = nullptr);

// Reorders tets (swapping their last two vertices, and their neighbours across faces 2 and 3)
// so that across every interior face the two tets induce opposite orientations on it; per
// face-connected component, of the two consistent orientations the one whose signed volume is
// larger. The signed volume of a component is the integral of its covering degree, so a fold
// (a few tets pushed through their neighbours) does not outweigh the rest: the tets left
// negative are the ones inverted in space. Fails (InvalidArgument) when a component cannot be
// oriented consistently (a non-orientable connectivity cannot be embedded without overlap).
// `neighbors` must be BuildTetNeighbors(mesh). *flipped: how many tets were reordered.
absl::Status OrientConsistently(SegmentedMesh& mesh, TetNeighbors& neighbors, size_t* flipped,
                                const TetLocator& where = nullptr);

// The tangle of a consistently oriented mesh.
struct TangleReport {
  int64_t inverted = 0;      // tets whose orientation is certainly negative
  int64_t degenerate = 0;    // tets whose sign cannot be certified (zero volume to rounding)
  int64_t folded_faces = 0;  // interior faces with both tets' opposite vertices on one side
  std::vector<int32_t> first_inverted;  // the first few inverted tets, in tet order
  bool tangled() const { return inverted > 0 || folded_faces > 0; }
};
TangleReport FindTangle(const SegmentedMesh& mesh, const TetNeighbors& neighbors,
                        size_t max_listed = 8);
// Only the inverted and degenerate counts and the first inverted tets (no neighbours needed).
TangleReport CountInverted(const SegmentedMesh& mesh, size_t max_listed = 8);

// "the mesh is tangled: ..." with the counts, the first inverted tets (with `where` and labels)
// and the option that repairs it.
std::string DescribeTangle(const SegmentedMesh& mesh, const TangleReport& tangle,
                           const TetLocator& where = nullptr);

}  // namespace tetflow
