// The set-up phases (vertex->tets, face matching) with cancellation: each polls `cancelled`
// (may be empty) often enough that a caller is answered within a fraction of a second on any
// mesh, and returns CANCELLED when it turns true. Same results as the plain calls otherwise.
#pragma once

#include <functional>

#include "absl/status/statusor.h"
#include "core/mesh/adjacency.h"

namespace tetflow {

// Returns true when the caller wants the work abandoned (the same type as the pipeline's).
using CancelCheck = std::function<bool()>;

// Polls every few million tets.
absl::StatusOr<VertexTets> BuildVertexTets(const SegmentedMesh& mesh, const CancelCheck& cancelled);
// Polls between its passes and between rounds of at most 2^21 faces.
absl::StatusOr<TetNeighbors> BuildTetNeighbors(const SegmentedMesh& mesh, FaceMatchError* error,
                                               const CancelCheck& cancelled);

}  // namespace tetflow
