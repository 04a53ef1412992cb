// Diagnostics: the worst tets of a mesh by the flip measure, each with what decides whether an
// operation can remove it (vertex classes, interface faces, the rings of its edges), the best
// operation the sweep would find and the best composite (flip_and_smooth.h), whatever they give.
// Used by topology_bench --worst to see which configurations no operation fixes; not part of
// the engine.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "core/interfaces/interface_structure.h"
#include "core/mesh/segmented_mesh.h"
#include "core/topology/topology.h"

namespace tetflow::topology {

// One line per tet of the `count` worst, worst first, plus a closing tally of configurations.
absl::StatusOr<std::string> DescribeWorstTets(const SegmentedMesh& mesh,
                                              const InterfaceStructure& iface,
                                              const TopologyOptions& options, int count);

}  // namespace tetflow::topology
