#include "core/topology/operations.h"

#include <algorithm>

namespace tetflow::topology {

bool EvalFlip22(const FlipContext& ctx, const EdgeRing& ring, Candidate* c) {
  const MutableMesh& m = *ctx.mesh;
  int32_t label;
  if (!ctx.interface_flips) return false;
  if (ring.closed || ring.nt != 2 || !RingSingleLabel(m, ring, &label)) return false;
  if (ctx.is_curve_edge(ring.a, ring.b)) return false;
  const int32_t a = ring.a, b = ring.b;
  const int32_t v0 = ring.verts[0], v1 = ring.verts[1], v2 = ring.verts[2];
  // Exterior triangles (a, b, v0), (a, b, v2) become (a, v0, v2), (b, v0, v2); v1 is inside
  // the label on all four.
  const SideTriangle tris[4] = {{a, b, v0, v1}, {a, b, v2, v1}, {a, v0, v2, v1}, {b, v0, v2, v1}};
  if (!SurfaceChangeAllowed(ctx, tris)) return false;
  c->op = Op::kFlip22;
  c->n_old = 2;
  c->old_tets[0] = ring.tets[0];
  c->old_tets[1] = ring.tets[1];
  c->n_new = 2;
  c->new_tets[0] = {v0, v1, v2, b};
  c->new_tets[1] = {v0, v2, v1, a};
  c->new_labels[0] = c->new_labels[1] = label;
  double q = NewTetQuality(m.points(), c->new_tets[0], m.measure(), ctx.worth);
  if (q != kRefused) q = std::min(q, NewTetQuality(m.points(), c->new_tets[1], m.measure(), ctx.worth));
  if (q == kRefused) return false;
  if (!CheckVolumeBudget(ctx, c)) return false;
  c->min_q = q;
  return true;
}

}  // namespace tetflow::topology
