// The untangle step, run at the start of Improve(): a tangled mesh (tets inverted in space) is
// refused unless options.untangle, and then untangled (core/geometry/untangle.h) before the
// improvement, with one "untangle" step report per stage.
#pragma once

#include "absl/status/status.h"
#include "core/mesh/segmented_mesh.h"
#include "core/pipeline/pipeline.h"

namespace tetflow {

// Untangled input with untangle off: one pass over the tets' signs, nothing reported, the mesh
// untouched. Tangled with untangle off: InvalidArgument naming the inverted tets and the option.
// With untangle on: the mesh is oriented consistently, untangled and each stage reported (step
// "untangle", or "untangle_corners" when corner vertices had to move); when it cannot be
// untangled, InvalidArgument naming the tets still inverted, with the mesh unchanged; cancelled
// meanwhile: Aborted, the mesh unchanged (still tangled, so not to be written).
absl::Status UntangleStep(SegmentedMesh& mesh, const ImproveOptions& options,
                          const StepCallback& on_step, const CancelCheck& cancelled);

}  // namespace tetflow
