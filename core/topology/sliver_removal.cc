#include "core/topology/operations.h"

namespace tetflow::topology {

bool EvalBoundarySliverRemoval(const FlipContext& ctx, const EdgeRing& ring, Candidate* c) {
  const MutableMesh& m = *ctx.mesh;
  if (!ctx.interface_flips || ring.closed || ring.nt != 1) return false;
  if (ctx.is_curve_edge(ring.a, ring.b)) return false;
  const int32_t t = ring.tets[0], a = ring.a, b = ring.b, v0 = ring.verts[0], v1 = ring.verts[1];
  if (!SingleTetHalfRemovable(m, t, a, b)) return false;
  // Exterior (a, b, v0), (a, b, v1) become (a, v0, v1), (b, v0, v1); seen from inside the label.
  const SideTriangle tris[4] = {
      {a, b, v0, v1}, {a, b, v1, v0}, {a, v0, v1, b, true}, {b, v0, v1, a, true}};
  // (A bent or folded pair -- the two exterior triangles at ab on top of each other -- is
  // unbent too.)
  if (!SurfaceChangeAllowed(ctx, tris) && !SliverUnbendAllowed(ctx, tris)) return false;
  c->op = Op::kBoundarySliverRemoval;
  c->n_old = 1;
  c->old_tets[0] = t;
  c->n_new = 0;
  c->uncovered_become_exterior = true;
  if (!CheckVolumeBudget(ctx, c)) return false;
  c->min_q = 1.0;  // nothing is created; ranks with a perfect tet
  return true;
}

}  // namespace tetflow::topology
