// The star of a vertex (the live tets containing it), walked through the face adjacency.
#pragma once

#include <cstdint>
#include <vector>

#include "core/topology/mutable_mesh.h"

namespace tetflow::topology {

// The tets containing vertex v, found from `seed` (a live tet containing v) across the faces
// that contain v. False when the star has more than `limit` tets (star then incomplete) or
// seed does not contain v.
bool VertexStar(const MutableMesh& m, int32_t seed, int32_t v, int limit,
                std::vector<int32_t>* star);

}  // namespace tetflow::topology
