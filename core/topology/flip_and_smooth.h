// A composite operation (as in Stellar): an operation whose new tets are held back only by
// the position of one interior vertex, followed by moving that vertex to the max-min position
// over its new star. It reaches configurations that neither the operation alone (its worst new
// tet is no better than the bad tet) nor smoothing alone (the old connectivity caps the
// vertex) can, e.g. a needle over a small interface triangle whose replacement tets all meet a
// nearby interior vertex that must move to make them good.
#pragma once

#include <cstdint>
#include <vector>

#include "core/topology/legality.h"

namespace tetflow::topology {

struct SmoothedCandidate {
  Candidate op;
  int32_t vertex = -1;  // the interior vertex moved after the operation
  Vec3 pos;             // ... to here
  double min_q = kRefused;  // worst measure over the new tets and the moved vertex's new star
  int64_t trials = 0;       // vertex placements computed (BestFlipAndSmooth adds to it)
};

// For the legal operation `c`, each interior vertex v of its new tets (a vertex of class
// kInterior: its star is in one label, so moving it inside its star changes no label's volume
// and no interface): the worst measure of the new tets without v bounds what moving v can give;
// when that beats `floor` and out->min_q, v is placed by MaxMinVertexPosition over its star
// after the operation (its old tets outside the cavity and the new tets with v). Writes the
// best (operation, vertex, position) to *out when its worst beats both; returns whether it did.
bool EvalFlipAndSmooth(const FlipContext& ctx, const Candidate& c, double floor,
                       SmoothedCandidate* out);

// The best composite over the candidates `all` (legal operations on one bad tet), branch and
// bound: the (operation, vertex) pairs are placed in decreasing order of their bound until the
// bound cannot beat the best found. Same result as EvalFlipAndSmooth over each, faster.
// `stars_read`, if given, receives every vertex whose star (after its operation) was walked:
// with the tets around the bad tet's vertices, what the result depends on.
bool BestFlipAndSmooth(const FlipContext& ctx, const std::vector<Candidate>& all, double floor,
                       SmoothedCandidate* out, std::vector<int32_t>* stars_read = nullptr);

// The star of `v` once `c` is applied: its tets outside c's cavity (slots) and c's new tets
// containing v (as vertex lists, in *tets; slots of those -1). False when v is not in the
// cavity or its star is too large (> kMaxStar).
inline constexpr int kMaxStar = 160;
bool StarAfter(const MutableMesh& m, const Candidate& c, int32_t v, std::vector<Tet>* tets);

}  // namespace tetflow::topology
