#include "core/topology/operations.h"

#include <algorithm>

namespace tetflow::topology {

bool RingSingleLabel(const MutableMesh& m, const EdgeRing& ring, int32_t* label) {
  const int32_t l = m.label(ring.tets[0]);
  for (int s = 1; s < ring.nt; ++s)
    if (m.label(ring.tets[s]) != l) return false;
  *label = l;
  return true;
}

bool EvalFlip32(const FlipContext& ctx, const EdgeRing& ring, Candidate* c) {
  const MutableMesh& m = *ctx.mesh;
  int32_t label;
  if (!ring.closed || ring.nt != 3 || !RingSingleLabel(m, ring, &label)) return false;
  if (ctx.is_curve_edge(ring.a, ring.b)) return false;
  const int32_t v0 = ring.verts[0], v1 = ring.verts[1], v2 = ring.verts[2];
  c->op = Op::kFlip32;
  c->n_old = 3;
  for (int s = 0; s < 3; ++s) c->old_tets[s] = ring.tets[s];
  c->n_new = 2;
  c->new_tets[0] = {v0, v1, v2, ring.b};
  c->new_tets[1] = {v0, v2, v1, ring.a};
  c->new_labels[0] = c->new_labels[1] = label;
  double q = NewTetQuality(m.points(), c->new_tets[0], m.measure(), ctx.worth);
  if (q != kRefused) q = std::min(q, NewTetQuality(m.points(), c->new_tets[1], m.measure(), ctx.worth));
  c->min_q = q;
  c->n_vol = 0;
  return q != kRefused;
}

}  // namespace tetflow::topology
