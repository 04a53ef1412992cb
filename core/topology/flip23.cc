#include "core/topology/operations.h"

#include <algorithm>

namespace tetflow::topology {

bool EvalFlip23(const FlipContext& ctx, int32_t t, int face, Candidate* c) {
  const MutableMesh& m = *ctx.mesh;
  const int32_t u = m.neighbor(t, face);
  if (u == kNoTet) return false;                // exterior face
  if (m.label(u) != m.label(t)) return false;   // interface face: removing it is illegal
  const Tet& tv = m.tet(t);
  const int32_t f0 = tv[kTetFaces[face][0]], f1 = tv[kTetFaces[face][1]],
                f2 = tv[kTetFaces[face][2]];
  const int32_t d = tv[face];  // apex of t; the face (f0, f1, f2) is outward of t, towards e
  int32_t e = -1;
  for (int32_t x : m.tet(u))
    if (x != f0 && x != f1 && x != f2) e = x;
  if (e < 0) return false;
  c->op = Op::kFlip23;
  c->n_old = 2;
  c->old_tets[0] = t;
  c->old_tets[1] = u;
  c->n_new = 3;
  c->new_tets[0] = {f0, f1, d, e};
  c->new_tets[1] = {f1, f2, d, e};
  c->new_tets[2] = {f2, f0, d, e};
  c->min_q = kRefused;
  double q = 2.0;
  for (int i = 0; i < 3; ++i) {
    c->new_labels[i] = m.label(t);
    q = std::min(q, NewTetQuality(m.points(), c->new_tets[i], m.measure(), ctx.worth));
    if (q == kRefused) return false;
  }
  c->min_q = q;
  c->n_vol = 0;  // inside one label: the volume changes by rounding only
  return true;
}

}  // namespace tetflow::topology
