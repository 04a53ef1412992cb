// The flips, one evaluator per file. Each fills a Candidate (the tets removed, the tets
// created with their labels, the worst new Liu-Joe Q) or returns false when the operation is
// not applicable or illegal. Nothing is changed: the sweep applies the best candidate.
#pragma once

#include <cstdint>

#include "core/topology/edge_ring.h"
#include "core/topology/legality.h"

namespace tetflow::topology {

// 2-3 flip removing face `face` of tet t (flip23.cc). Refused across an interface (the two
// tets' labels differ) and at the exterior boundary.
bool EvalFlip23(const FlipContext& ctx, int32_t t, int face, Candidate* c);

// Shewchuk's multi-face removal (multi_face_removal.cc), the inverse of edge removal: the
// faces sandwiched between the apexes a (of t) and b (across `face`) -- triangles whose tets
// with a and with b both exist, in t's label -- grown from `face` (at most kMaxOld / 2), and
// the subset containing `face` whose removal is best chosen by dynamic programming over that
// tree: 2k tets become the k + 2 tets (x, y, a, b) around the new edge a-b. False when the
// best subset is `face` alone (that is the 2-3 flip).
bool EvalMultiFaceRemoval(const FlipContext& ctx, int32_t t, int face, Candidate* c);

// 3-2 flip of an interior edge of valence 3 inside one label (flip32.cc).
bool EvalFlip32(const FlipContext& ctx, const EdgeRing& ring, Candidate* c);

// 4-4 flip of an interior edge of valence 4 inside one label: the better of the two
// diagonals of its link (flip44.cc).
bool EvalFlip44(const FlipContext& ctx, const EdgeRing& ring, Candidate* c);

// 2-2 flip: edge of valence 2 on the exterior boundary, two coplanar exterior triangles of one
// tet label (flip22.cc).
bool EvalFlip22(const FlipContext& ctx, const EdgeRing& ring, Candidate* c);

// Shewchuk's edge removal (edge_removal.cc): the ring around the edge replaced by the best
// (max-min Q) triangulation of its link polygon, by dynamic programming.
//   - interior edge, one label, ring of >= 5 tets (3 and 4 are the flips above);
//   - interface edge (Fig. 6): two labels in two contiguous halves, the two
//     interface triangles coplanar, the new two (on the new edge between the halves' ends)
//     coplanar with them; each half is triangulated on its own. A half of a single tet is a
//     flat sliver between the two interface triangles: it is deleted (op
//     kInterfaceSliverRemoval) when the tets behind its other two faces have its label;
//   - exterior boundary edge, one label, open ring of >= 3 tets (2 is the 2-2 flip).
bool EvalEdgeRemoval(const FlipContext& ctx, const EdgeRing& ring, Candidate* c);
bool EvalInterfaceEdgeRemoval(const FlipContext& ctx, const EdgeRing& ring, Candidate* c);
bool EvalBoundaryEdgeRemoval(const FlipContext& ctx, const EdgeRing& ring, Candidate* c);

// A flat tet of an exterior boundary edge of valence 1 (its two exterior faces coplanar)
// deleted, its two other faces becoming exterior; legal only when the tets behind those have
// its label (sliver_removal.cc). Costs the tet's volume from the label's budget.
bool EvalBoundarySliverRemoval(const FlipContext& ctx, const EdgeRing& ring, Candidate* c);

// True when tet t's faces opposite a and opposite b both have a tet of t's label behind them.
bool SingleTetHalfRemovable(const MutableMesh& m, int32_t t, int32_t a, int32_t b);

// Max-min triangulation of the polygon poly[0..n-1] (ring order, counter-clockwise seen from
// b), each triangle (p, q, r) making the tets (p, q, r, b) and (p, r, q, a). Returns the worst
// Q of the best triangulation (kRefused when none is valid) and writes its n - 2 triangles as
// polygon indices; `apex_of_closing` receives the apex of the triangle on the side
// (poly[0], poly[n-1]). With `worth` (FlipContext::worth), a worst at most `worth` is kRefused.
struct PolygonTriangulation {
  int n_tri = 0;
  std::array<std::array<int, 3>, kMaxRing> tri;
  int apex_of_closing = -1;
};
double BestTriangulation(const std::vector<Vec3>& p, int32_t a, int32_t b, const int32_t* poly,
                         int n, PolygonTriangulation* out,
                         FlipMeasure measure = FlipMeasure::kQDihedral, double worth = kRefused);

// Appends the tets of triangulation `tr` of `poly` with `label` to c->new_tets.
void EmitTriangulation(int32_t a, int32_t b, const int32_t* poly, const PolygonTriangulation& tr,
                       int32_t label, Candidate* c);

// True when all tets of the ring have one label (written to *label).
bool RingSingleLabel(const MutableMesh& m, const EdgeRing& ring, int32_t* label);

}  // namespace tetflow::topology
