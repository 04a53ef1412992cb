#include "core/topology/flip_and_smooth.h"

#include <algorithm>

#include "core/topology/vertex_placement.h"
#include "core/topology/vertex_star.h"

namespace tetflow::topology {

bool StarAfter(const MutableMesh& m, const Candidate& c, int32_t v, std::vector<Tet>* tets) {
  tets->clear();
  int32_t seed = kNoTet;
  for (int i = 0; i < c.n_old && seed == kNoTet; ++i) {
    const Tet& t = m.tet(c.old_tets[i]);
    if (std::find(t.begin(), t.end(), v) != t.end()) seed = c.old_tets[i];
  }
  if (seed == kNoTet) return false;
  thread_local std::vector<int32_t> star;
  if (!VertexStar(m, seed, v, kMaxStar, &star)) return false;
  const int32_t* old_end = c.old_tets.data() + c.n_old;
  for (int32_t t : star)
    if (std::find(c.old_tets.data(), old_end, t) == old_end) tets->push_back(m.tet(t));
  for (int i = 0; i < c.n_new; ++i) {
    const Tet& t = c.new_tets[i];
    if (std::find(t.begin(), t.end(), v) != t.end()) tets->push_back(t);
  }
  return true;
}

namespace {

// The interior vertices of c's new tets with the worst measure of the new tets without each
// (the bound on what moving it can give), appended to *out as (bound, candidate, vertex).
struct Pair {
  double bound;
  int candidate;
  int32_t vertex;
};
void CollectPairs(const FlipContext& ctx, const Candidate& c, int index, double need,
                  std::vector<Pair>* out) {
  const MutableMesh& m = *ctx.mesh;
  const auto& p = m.points();
  std::array<int32_t, 4 * kMaxNew> verts;
  int nv = 0;
  std::array<double, kMaxNew> q;
  for (int i = 0; i < c.n_new; ++i) {
    q[i] = NewTetQuality(p, c.new_tets[i], m.measure());
    if (q[i] == kRefused) return;
    for (int32_t x : c.new_tets[i])
      if (std::find(verts.begin(), verts.begin() + nv, x) == verts.begin() + nv) verts[nv++] = x;
  }
  for (int k = 0; k < nv; ++k) {
    const int32_t v = verts[k];
    if (ctx.iface->vertex_class[v] != VertexClass::kInterior) continue;
    double bound = 2.0;
    for (int i = 0; i < c.n_new; ++i) {
      const Tet& t = c.new_tets[i];
      if (std::find(t.begin(), t.end(), v) == t.end()) bound = std::min(bound, q[i]);
    }
    if (bound > need) out->push_back({bound, index, v});
  }
}

// Moves pr.vertex to its max-min position over its star after c (MaxMinVertexPosition with
// max_iter / want) and keeps (c, vertex, position) in *out when the result, bounded by pr.bound,
// beats `need`. Returns whether it did. `count_trial`: add the placement to out->trials.
bool PlaceAndKeepBest(const MutableMesh& m, const Candidate& c, const Pair& pr, double need,
                      int max_iter, double want, bool count_trial, SmoothedCandidate* out) {
  thread_local std::vector<Tet> star;
  if (!StarAfter(m, c, pr.vertex, &star)) return false;
  if (count_trial) ++out->trials;
  Vec3 pos;
  const double f = MaxMinVertexPosition(m.points(), pr.vertex, star.data(),
                                        static_cast<int>(star.size()), m.measure(), &pos, max_iter,
                                        want);
  const double result = std::min(pr.bound, f);
  if (!(result > need)) return false;
  out->op = c;
  out->vertex = pr.vertex;
  out->pos = pos;
  out->min_q = result;
  return true;
}

}  // namespace

bool BestFlipAndSmooth(const FlipContext& ctx, const std::vector<Candidate>& all, double floor,
                       SmoothedCandidate* out, std::vector<int32_t>* stars_read) {
  const MutableMesh& m = *ctx.mesh;
  if (ctx.iface == nullptr || ctx.iface->vertex_class.empty()) return false;
  thread_local std::vector<Pair> pairs;
  pairs.clear();
  for (size_t i = 0; i < all.size(); ++i)
    if (all[i].n_new > 0) CollectPairs(ctx, all[i], static_cast<int>(i), floor, &pairs);
  // Decreasing bound; ties by candidate, then vertex: deterministic.
  std::sort(pairs.begin(), pairs.end(), [](const Pair& x, const Pair& y) {
    if (x.bound != y.bound) return x.bound > y.bound;
    if (x.candidate != y.candidate) return x.candidate < y.candidate;
    return x.vertex < y.vertex;
  });
  bool found = false;
  for (const Pair& pr : pairs) {
    const double need = std::max(floor, out->min_q);
    if (!(pr.bound > need)) break;
    if (stars_read) stars_read->push_back(pr.vertex);
    found |= PlaceAndKeepBest(m, all[pr.candidate], pr, need, /*max_iter=*/60, /*want=*/need,
                              /*count_trial=*/true, out);
  }
  return found;
}

bool EvalFlipAndSmooth(const FlipContext& ctx, const Candidate& c, double floor,
                       SmoothedCandidate* out) {
  const MutableMesh& m = *ctx.mesh;
  if (ctx.iface == nullptr || ctx.iface->vertex_class.empty() || c.n_new == 0) return false;
  thread_local std::vector<Pair> pairs;
  pairs.clear();
  CollectPairs(ctx, c, 0, floor, &pairs);  // in the order of the new tets' vertices
  bool found = false;
  for (const Pair& pr : pairs) {
    const double need = std::max(floor, out->min_q);
    if (!(pr.bound > need)) continue;
    found |= PlaceAndKeepBest(m, c, pr, need, /*max_iter=*/60, /*want=*/-2.0, /*count_trial=*/false, out);
  }
  return found;
}

}  // namespace tetflow::topology
