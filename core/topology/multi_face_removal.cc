#include <algorithm>

#include "core/topology/operations.h"

namespace tetflow::topology {
namespace {

// A face of the sandwich between apexes a and b: the tets (v, a) and (v, b) both exist, with
// the label of the cavity. v is oriented so that (v0, v1, v2, b) is positive; child[k] is the
// sandwich face across edge (v[k], v[k+1]) or -1. A child's edge 0 is its parent edge.
struct SandwichFace {
  int32_t v[3];
  int32_t ta, tb;
  int child[3] = {-1, -1, -1};
  // Dynamic programme: the best worst-new-tet over the subtree, and per edge whether the
  // child is removed too (true) or the edge bounds the cavity (false: new tet (x, y, a, b)).
  double value = kRefused;
  bool take[3] = {false, false, false};
};

constexpr int kMaxSandwich = kMaxOld / 2;  // 2 old tets per removed face

int32_t FourthVertex(const Tet& t, int32_t x, int32_t y, int32_t z) {
  for (int32_t v : t)
    if (v != x && v != y && v != z) return v;
  return -1;
}

}  // namespace

bool EvalMultiFaceRemoval(const FlipContext& ctx, int32_t t, int face, Candidate* c) {
  const MutableMesh& m = *ctx.mesh;
  if (!ctx.multi_face_removal) return false;
  const int32_t u = m.neighbor(t, face);
  if (u == kNoTet || m.label(u) != m.label(t)) return false;
  const int32_t label = m.label(t);
  const Tet& tv = m.tet(t);
  const int32_t a = tv[face];
  SandwichFace f[kMaxSandwich];
  f[0].v[0] = tv[kTetFaces[face][0]];
  f[0].v[1] = tv[kTetFaces[face][1]];
  f[0].v[2] = tv[kTetFaces[face][2]];
  f[0].ta = t;
  f[0].tb = u;
  const int32_t b = FourthVertex(m.tet(u), f[0].v[0], f[0].v[1], f[0].v[2]);
  if (b < 0) return false;
  // Grow the sandwich breadth first (parents before children).
  int n = 1;
  for (int i = 0; i < n && n < kMaxSandwich; ++i)
    for (int k = i == 0 ? 0 : 1; k < 3 && n < kMaxSandwich; ++k) {
      const int32_t x = f[i].v[k], y = f[i].v[(k + 1) % 3], z = f[i].v[(k + 2) % 3];
      if (ctx.is_curve_edge(x, y)) continue;  // never inside a label, but cheap to be sure
      const int32_t na = m.neighbor(f[i].ta, LocalIndex(m.tet(f[i].ta), z));
      const int32_t nb = m.neighbor(f[i].tb, LocalIndex(m.tet(f[i].tb), z));
      if (na == kNoTet || nb == kNoTet || m.label(na) != label || m.label(nb) != label) continue;
      const int32_t w = FourthVertex(m.tet(na), x, y, a);
      if (w < 0 || w == b || w != FourthVertex(m.tet(nb), x, y, b)) continue;
      bool seen = false;
      for (int j = 0; j < n && !seen; ++j) seen = f[j].ta == na || f[j].tb == nb;
      if (seen) continue;
      f[n].v[0] = y;
      f[n].v[1] = x;
      f[n].v[2] = w;
      f[n].ta = na;
      f[n].tb = nb;
      f[i].child[k] = n++;
    }
  if (n < 2) return false;
  // Children first: the best subtree of each face (Shewchuk's multi-face removal).
  const auto& p = m.points();
  for (int i = n - 1; i >= 0; --i) {
    double v = 2.0;
    for (int k = i == 0 ? 0 : 1; k < 3; ++k) {
      const int32_t x = f[i].v[k], y = f[i].v[(k + 1) % 3];
      const double q = NewTetQuality(p, Tet{x, y, a, b}, m.measure(), ctx.worth);
      const int ch = f[i].child[k];
      f[i].take[k] = ch >= 0 && f[ch].value > q;
      v = std::min(v, f[i].take[k] ? f[ch].value : q);
      if (v == kRefused) break;
    }
    f[i].value = v;
  }
  if (f[0].value == kRefused) return false;
  // Collect the chosen faces; a single face is the 2-3 flip, evaluated on its own.
  int stack[kMaxSandwich], top = 0, n_faces = 0;
  c->n_old = c->n_new = 0;
  stack[top++] = 0;
  while (top > 0) {
    const int i = stack[--top];
    ++n_faces;
    c->old_tets[c->n_old++] = f[i].ta;
    c->old_tets[c->n_old++] = f[i].tb;
    for (int k = i == 0 ? 0 : 1; k < 3; ++k) {
      if (f[i].take[k]) {
        stack[top++] = f[i].child[k];
      } else {
        c->new_tets[c->n_new] = {f[i].v[k], f[i].v[(k + 1) % 3], a, b};
        c->new_labels[c->n_new++] = label;
      }
    }
  }
  if (n_faces < 2) return false;
  c->op = Op::kMultiFaceRemoval;
  c->min_q = f[0].value;
  c->n_vol = 0;  // inside one label
  return true;
}

}  // namespace tetflow::topology
