#include "core/topology/edge_ring.h"

namespace tetflow::topology {
namespace {

// Parity of the permutation (i, j, k, l) of (0, 1, 2, 3): true when even.
bool EvenPermutation(int i, int j, int k, int l) {
  const int p[4] = {i, j, k, l};
  int inv = 0;
  for (int x = 0; x < 4; ++x)
    for (int y = x + 1; y < 4; ++y) inv += p[x] > p[y];
  return inv % 2 == 0;
}

// In tet n containing a, b and v, the fourth vertex.
int32_t Fourth(const Tet& n, int32_t a, int32_t b, int32_t v) {
  for (int32_t x : n)
    if (x != a && x != b && x != v) return x;
  return -1;
}

}  // namespace

bool WalkEdgeRing(const MutableMesh& m, int32_t t, int i, int j, EdgeRing* ring) {
  const Tet& tv = m.tet(t);
  int k = -1, l = -1;
  for (int x = 0; x < 4; ++x)
    if (x != i && x != j) (k < 0 ? k : l) = x;
  if (!EvenPermutation(i, j, k, l)) std::swap(k, l);
  const int32_t a = tv[i], b = tv[j];
  ring->a = a;
  ring->b = b;
  // Forward: from (a, b, v0, v1) across the face (a, b, v1), i.e. opposite v0.
  std::array<int32_t, kMaxRing + 1> ft;
  std::array<int32_t, kMaxRing + 2> fv;
  int nf = 1;
  ft[0] = t;
  fv[0] = tv[k];
  fv[1] = tv[l];
  int32_t cur = t;
  int32_t prev_v = tv[k], cur_v = tv[l];
  bool closed = false;
  while (true) {
    const int32_t n = m.neighbor(cur, LocalIndex(m.tet(cur), prev_v));
    if (n == kNoTet) break;
    if (n == t) {
      closed = true;
      break;
    }
    if (nf >= kMaxRing) return false;
    const int32_t w = Fourth(m.tet(n), a, b, cur_v);
    if (w < 0) return false;
    ft[nf] = n;
    fv[nf + 1] = w;
    ++nf;
    prev_v = cur_v;
    cur_v = w;
    cur = n;
  }
  if (closed) {
    ring->closed = true;
    ring->nt = nf;
    for (int s = 0; s < nf; ++s) ring->tets[s] = ft[s];
    for (int s = 0; s <= nf; ++s) ring->verts[s] = fv[s];  // fv[nf] == fv[0]
    return true;
  }
  // Backward: from (a, b, v0, v1) across the face (a, b, v0), i.e. opposite v1.
  std::array<int32_t, kMaxRing + 1> bt;
  std::array<int32_t, kMaxRing + 2> bv;
  int nb = 0;
  cur = t;
  prev_v = tv[l];
  cur_v = tv[k];
  while (true) {
    const int32_t n = m.neighbor(cur, LocalIndex(m.tet(cur), prev_v));
    if (n == kNoTet) break;
    if (nf + nb >= kMaxRing) return false;
    const int32_t w = Fourth(m.tet(n), a, b, cur_v);
    if (w < 0) return false;
    bt[nb] = n;
    bv[nb] = w;
    ++nb;
    prev_v = cur_v;
    cur_v = w;
    cur = n;
  }
  ring->closed = false;
  ring->nt = nf + nb;
  int s = 0;
  for (int x = nb - 1; x >= 0; --x, ++s) {
    ring->tets[s] = bt[x];
    ring->verts[s] = bv[x];
  }
  for (int x = 0; x < nf; ++x) ring->tets[s + x] = ft[x];
  for (int x = 0; x <= nf; ++x) ring->verts[s + x] = fv[x];
  return true;
}

}  // namespace tetflow::topology
