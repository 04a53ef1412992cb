// Keeps the triangles a file carried (Medit Triangles, gmsh triangles, ...) consistent with the
// tets after the engine changed the connectivity.
#pragma once

#include "core/mesh/segmented_mesh.h"

namespace tetflow {

// After flips, some of mesh.triangles may no longer be faces of the mesh, and new interface
// faces stand in their place. This keeps every file triangle that is still a face, drops the
// ones that are not, and adds each new interface face of a label pair that had file triangles,
// with the ref that pair's file triangles carried (the smallest, if they disagreed). Triangles
// are written in their original order first, then the added ones in tet order; a mesh whose
// faces did not change keeps its triangles exactly. Returns the number of triangles replaced.
size_t RefreshFileTriangles(SegmentedMesh& mesh);

}  // namespace tetflow
