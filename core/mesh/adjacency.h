// Adjacency built on demand from the flat arrays: vertex->tets, face->tets (tet
// neighbours across faces) and edge->tets.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/mesh/segmented_mesh.h"

namespace tetflow {

// Compressed rows: the tets incident to each vertex, in increasing tet order.
struct VertexTets {
  std::vector<int64_t> offsets;  // size num_points + 1
  std::vector<int32_t> tets;
  absl::Span<const int32_t> of(int32_t v) const {
    return absl::MakeConstSpan(tets.data() + offsets[v], tets.data() + offsets[v + 1]);
  }
};
VertexTets BuildVertexTets(const SegmentedMesh& mesh);

// neighbor[t][i] is the tet across face i of t (the face opposite local vertex i, see
// kTetFaces), or kNoTet where the face is on the exterior boundary.
inline constexpr int32_t kNoTet = -1;
using TetNeighbors = std::vector<std::array<int32_t, 4>>;

// Face->tet matching. Faces are bucketed by their smallest vertex (a counting sort, which is
// the flat face table keyed by the sorted triple without a hash's memory) and matched within
// each bucket; the result does not depend on the thread count.
// Fails when a face is shared by three or more tets, naming the tets and the face; and when two
// tets have the same four vertices. `tet_where(t)`, if given, names where tet t came from
// (e.g. "line 1234") for those messages.
struct FaceMatchError {
  enum Kind { kNone, kFaceSharedBy3, kDuplicateTet } kind = kNone;
  std::array<int32_t, 3> face{};  // the sorted face vertices
  std::vector<int32_t> tets;      // the tets involved
};
absl::StatusOr<TetNeighbors> BuildTetNeighbors(const SegmentedMesh& mesh,
                                               FaceMatchError* error = nullptr);

// The tets containing edge (a, b), from the vertex->tets rows, in increasing tet order.
std::vector<int32_t> TetsAroundEdge(const SegmentedMesh& mesh, const VertexTets& vt, int32_t a,
                                    int32_t b);

// Local index (0..3) of vertex v in tet t, or -1.
inline int LocalIndex(const Tet& t, int32_t v) {
  for (int i = 0; i < 4; ++i)
    if (t[i] == v) return i;
  return -1;
}

}  // namespace tetflow
