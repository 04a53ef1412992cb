// ComputeStats with cancellation: polls `cancelled` (may be empty) while the neighbours are
// built and between groups of about a million tets; CANCELLED then. Same figures otherwise.
#pragma once

#include "absl/status/statusor.h"
#include "core/mesh/cancellable_setup.h"
#include "core/quality/stats.h"

namespace tetflow {

absl::StatusOr<QualityStats> ComputeStats(const SegmentedMesh& mesh, const TetNeighbors* neighbors,
                                          const CancelCheck& cancelled);

}  // namespace tetflow
