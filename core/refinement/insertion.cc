// Vertex insertion by edge and face splits (vertex_operation.h).
#include <algorithm>

#include "core/refinement/vertex_operation.h"
#include "core/topology/edge_ring.h"
#include "core/topology/vertex_placement.h"

namespace tetflow::refinement {
namespace {

using topology::NewTetQuality;

// Worst measure of the new tets with the trial vertex where it is; kRefused when one is not
// certainly positive. Stops at the first tet not above `floor` (the result is then <= floor).
double WorstNew(const MutableMesh& m, const std::vector<Tet>& tets, double floor) {
  double q = 2e300;
  for (const Tet& t : tets) {
    q = std::min(q, NewTetQuality(m.points(), t, m.measure()));
    if (q <= floor) break;
  }
  return q;
}

// Moves the trial vertex (the last point) to the best of `points`, by the worst new tet; a point
// is only wanted when it beats `bound` (kRefused when none does).
double BestOf(const VertexOpContext& ctx, MutableMesh& m, const std::vector<Tet>& tets,
              const Vec3* points, int n, double bound, Vec3* best) {
  double q_best = kRefused;
  for (int i = 0; i < n; ++i) {
    MoveTrial(ctx, m, points[i]);
    const double q = WorstNew(m, tets, std::max(q_best, bound));
    if (q > q_best && q > bound) q_best = q, *best = points[i];
  }
  return q_best;
}

// The interior trial vertex to its max-min position over its tets (all of `tets` contain it).
// The search gives up early when it cannot reach `want` (the bound the candidate must beat).
double PlaceInterior(MutableMesh& m, int32_t v, const std::vector<Tet>& tets, double want,
                     Vec3* pos) {
  const double q = topology::MaxMinVertexPosition(m.points(), v, tets.data(),
                                                  static_cast<int>(tets.size()), m.measure(), pos,
                                                  60, want);
  return q;
}

}  // namespace

int32_t BeginTrial(const VertexOpContext& ctx, MutableMesh& m, const Vec3& p) {
  if (ctx.trial < 0) return m.AddVertex(p);
  (*ctx.trial_points)[ctx.trial] = p;
  return ctx.trial;
}

void MoveTrial(const VertexOpContext& ctx, MutableMesh& m, const Vec3& p) {
  if (ctx.trial < 0) m.PlaceTrialVertex(p);
  else (*ctx.trial_points)[ctx.trial] = p;
}

void EndTrial(const VertexOpContext& ctx, MutableMesh& m) {
  if (ctx.trial < 0) m.RemoveLastVertex();
}

const char* VertexOpName(VertexOp op, VertexClass cls) {
  static const char* kSplit[] = {"split_interior", "split_surface", "split_curve", "split_fixed"};
  static const char* kContract[] = {"contract_interior", "contract_surface", "contract_curve",
                                    "contract_fixed"};
  switch (op) {
    case VertexOp::kNone: return "none";
    case VertexOp::kEdgeSplit:
    case VertexOp::kFaceSplit: return kSplit[int(cls)];
    case VertexOp::kCavityInsertion: return cls == VertexClass::kInterior ? "insert_interior" : "insert_surface";
    case VertexOp::kContraction: return kContract[int(cls)];
  }
  return "none";
}

bool EvalEdgeSplit(const VertexOpContext& ctx, MutableMesh& m, const topology::EdgeRing& ring,
                   VertexCandidate* c) {
  if (!ctx.allow_insertion) return false;
  const std::vector<VertexClass>& cls = *ctx.classes;
  const int32_t a = ring.a, b = ring.b;
  // Faces around the edge that lie on an interface or the exterior boundary.
  int interface_faces = ring.closed ? 0 : 2;
  int32_t third[2] = {-1, -1};
  if (!ring.closed) third[0] = ring.verts[0], third[1] = ring.verts[ring.nt];
  for (int s = 0; s + (ring.closed ? 0 : 1) < ring.nt; ++s) {
    const int32_t t0 = ring.tets[s], t1 = ring.tets[(s + 1) % ring.nt];
    if (m.label(t0) != m.label(t1)) {
      if (interface_faces < 2) third[interface_faces] = ring.verts[s + 1];
      ++interface_faces;
    }
  }
  VertexClass nc;
  int32_t parent = -1, curve = -1, curve_hint = -1, patch = -1, patch_hint = -1;
  if (interface_faces == 0) {
    nc = VertexClass::kInterior;
  } else {
    if (!ctx.interface_operations) return false;
    if (ctx.flips->is_curve_edge(a, b)) {
      nc = VertexClass::kCurve;
      parent = cls[a] == VertexClass::kCurve ? a : cls[b] == VertexClass::kCurve ? b : -1;
      // Between two corners (a label component of one tet has such edges only) no vertex has
      // the curve's record: the curve is found from the corners.
      if (parent < 0 && cls[a] == VertexClass::kFixed && cls[b] == VertexClass::kFixed &&
          ctx.curve_between) {
        curve = ctx.curve_between(m.points()[a], m.points()[b], &curve_hint);
        if (curve < 0) return false;
      } else if (parent < 0) {
        return false;  // no vertex to inherit the input curve from
      }
    } else {
      if (interface_faces != 2) return false;  // not inside one patch
      nc = VertexClass::kSurface;
      for (int32_t x : {a, b, third[0], third[1]})
        if (parent < 0 && x >= 0 && cls[x] == VertexClass::kSurface) parent = x;
      // Where all four are on curves (a material sheet one tet thick) the input patch is found
      // from the faces' label pair.
      int32_t lo, hi;
      if (parent < 0 && ctx.patches.find && RingLabelPair(m, ring, &lo, &hi))
        patch = ctx.patches.find(lo, hi, 0.5 * (m.points()[a] + m.points()[b]), &patch_hint);
      if (parent < 0 && patch < 0) return false;  // no vertex to inherit the input patch from
    }
  }
  const Vec3 pa = m.points()[a], pb = m.points()[b];
  const int32_t nv = BeginTrial(ctx, m, 0.5 * (pa + pb));
  if (nv < 0) return false;
  c->new_tets.clear();
  c->new_labels.clear();
  c->old_tets.assign(ring.tets.begin(), ring.tets.begin() + ring.nt);
  for (int s = 0; s < ring.nt; ++s) {
    const int32_t x = ring.verts[s], y = ring.verts[s + 1];
    const int32_t l = m.label(ring.tets[s]);
    c->new_tets.push_back({nv, b, x, y});
    c->new_labels.push_back(l);
    c->new_tets.push_back({a, nv, x, y});
    c->new_labels.push_back(l);
  }
  Vec3 pos;
  double q;
  if (nc == VertexClass::kInterior) {
    q = PlaceInterior(m, nv, c->new_tets, ctx.bound, &pos);
  } else {
    const Vec3 trial[5] = {pa + 0.5 * (pb - pa), pa + 0.4 * (pb - pa), pa + 0.6 * (pb - pa),
                           pa + 0.3 * (pb - pa), pa + 0.7 * (pb - pa)};
    q = BestOf(ctx, m, c->new_tets, trial, 5, ctx.bound, &pos);
  }
  EndTrial(ctx, m);
  if (q == kRefused || q <= ctx.bound) return false;
  c->SetInsertion(VertexOp::kEdgeSplit, q, nv, pos, nc, parent, a, b);
  c->curve = curve, c->curve_hint = curve_hint;
  c->patch = patch, c->patch_hint = patch_hint;
  return true;
}

bool RingLabelPair(const MutableMesh& m, const topology::EdgeRing& ring, int32_t* lo, int32_t* hi) {
  int32_t l[2] = {-1, -1};
  int n = 0;
  auto add = [&](int32_t x) {
    if (x == l[0] || x == l[1]) return true;
    if (n == 2) return false;
    l[n++] = x;
    return true;
  };
  if (!ring.closed && !add(0)) return false;  // the exterior
  for (int s = 0; s < ring.nt; ++s)
    if (!add(m.label(ring.tets[s]))) return false;
  if (n != 2) return false;
  *lo = std::min(l[0], l[1]), *hi = std::max(l[0], l[1]);
  return true;
}

bool EvalFaceSplit(const VertexOpContext& ctx, MutableMesh& m, int32_t t, int face,
                   VertexCandidate* c) {
  if (!ctx.allow_insertion) return false;
  const std::vector<VertexClass>& cls = *ctx.classes;
  const Tet tv = m.tet(t);
  const int32_t u = m.neighbor(t, face);
  const bool interior = u != kNoTet && m.label(u) == m.label(t);
  if (!interior && !ctx.interface_operations) return false;
  const int32_t f[3] = {tv[kTetFaces[face][0]], tv[kTetFaces[face][1]], tv[kTetFaces[face][2]]};
  int32_t parent = -1;
  if (!interior) {
    for (int32_t x : f)
      if (parent < 0 && cls[x] == VertexClass::kSurface) parent = x;
    if (parent < 0) return false;
  }
  const Vec3 p0 = m.points()[f[0]], p1 = m.points()[f[1]], p2 = m.points()[f[2]];
  const int32_t nv = BeginTrial(ctx, m, (p0 + p1 + p2) / 3.0);
  if (nv < 0) return false;
  c->old_tets.clear();
  c->new_tets.clear();
  c->new_labels.clear();
  // Each of the face's corners replaced by the new vertex in turn: three tets fill the old one.
  auto split = [&](int32_t s) {
    c->old_tets.push_back(s);
    const Tet sv = m.tet(s);
    for (int g = 0; g < 4; ++g) {
      if (sv[g] != f[0] && sv[g] != f[1] && sv[g] != f[2]) continue;
      Tet n = sv;
      n[g] = nv;
      c->new_tets.push_back(n);
      c->new_labels.push_back(m.label(s));
    }
  };
  split(t);
  if (u != kNoTet) split(u);
  Vec3 pos;
  double q;
  if (interior) {
    q = PlaceInterior(m, nv, c->new_tets, ctx.bound, &pos);
  } else {
    const Vec3 g = (p0 + p1 + p2) / 3.0;
    const Vec3 trial[4] = {g, 0.5 * p0 + 0.25 * (p1 + p2), 0.5 * p1 + 0.25 * (p0 + p2),
                           0.5 * p2 + 0.25 * (p0 + p1)};
    q = BestOf(ctx, m, c->new_tets, trial, 4, ctx.bound, &pos);
  }
  EndTrial(ctx, m);
  if (q == kRefused || q <= ctx.bound) return false;
  c->SetInsertion(VertexOp::kFaceSplit, q, nv, pos,
                  interior ? VertexClass::kInterior : VertexClass::kSurface, parent);
  return true;
}

}  // namespace tetflow::refinement
