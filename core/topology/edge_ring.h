// The ring of tets around an edge, walked through the face adjacency from one tet.
#pragma once

#include <array>
#include <cstdint>

#include "core/topology/mutable_mesh.h"

namespace tetflow::topology {

// Tets around edge (a, b), in order: tet s is (a, b, verts[s], verts[s + 1]) up to orientation
// (positive in that vertex order for a valid mesh), verts[nt] == verts[0] for a closed ring.
// An open ring (the edge is on the exterior boundary) starts and ends at exterior faces
// (a, b, verts[0]) and (a, b, verts[nt]) and has nt + 1 distinct ring vertices.
struct EdgeRing {
  int32_t a = -1, b = -1;
  int nt = 0;          // tets
  bool closed = false;
  std::array<int32_t, kMaxRing + 1> tets;
  std::array<int32_t, kMaxRing + 2> verts;
  int nv() const { return closed ? nt : nt + 1; }
};

// Walks the ring of the edge (t[i], t[j]) of live tet t. False when the ring has more than
// kMaxRing tets (or the adjacency is broken, which it never is).
bool WalkEdgeRing(const MutableMesh& m, int32_t t, int i, int j, EdgeRing* ring);

}  // namespace tetflow::topology
