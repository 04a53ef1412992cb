#include "core/topology/operations.h"

#include <algorithm>

namespace tetflow::topology {

bool EvalFlip44(const FlipContext& ctx, const EdgeRing& ring, Candidate* c) {
  const MutableMesh& m = *ctx.mesh;
  int32_t label;
  if (!ring.closed || ring.nt != 4 || !RingSingleLabel(m, ring, &label)) return false;
  if (ctx.is_curve_edge(ring.a, ring.b)) return false;
  const int32_t* v = ring.verts.data();
  const auto& p = m.points();
  // Diagonal (v0, v2) or (v1, v3) of the link square.
  double best = kRefused;
  int best_diag = -1;
  std::array<Tet, 4> tets[2];
  for (int d = 0; d < 2; ++d) {
    const int32_t x = v[d], y = v[d + 1], z = v[d + 2], w = v[(d + 3) % 4];
    tets[d] = {Tet{x, y, z, ring.b}, Tet{x, z, y, ring.a}, Tet{x, z, w, ring.b},
               Tet{x, w, z, ring.a}};
    double q = 2.0;
    for (const Tet& t : tets[d]) {
      q = std::min(q, NewTetQuality(p, t, m.measure(), std::max(ctx.worth, best)));
      if (q == kRefused) break;  // (at most the other diagonal's, or of no interest)
    }
    if (q > best) {
      best = q;
      best_diag = d;
    }
  }
  if (best_diag < 0) return false;
  c->op = Op::kFlip44;
  c->n_old = 4;
  for (int s = 0; s < 4; ++s) c->old_tets[s] = ring.tets[s];
  c->n_new = 4;
  for (int s = 0; s < 4; ++s) {
    c->new_tets[s] = tets[best_diag][s];
    c->new_labels[s] = label;
  }
  c->min_q = best;
  c->n_vol = 0;
  return true;
}

}  // namespace tetflow::topology
