#include "core/topology/operations.h"

#include <algorithm>
#include <limits>

namespace tetflow::topology {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kMaxPoly = kMaxRing + 1;

void Collect(int i, int j, const int (&split)[kMaxPoly][kMaxPoly], PolygonTriangulation* out) {
  if (j - i < 2) return;
  const int k = split[i][j];
  out->tri[out->n_tri++] = {i, k, j};
  Collect(i, k, split, out);
  Collect(k, j, split, out);
}

void FillOld(const EdgeRing& ring, Candidate* c) {
  c->n_old = ring.nt;
  for (int s = 0; s < ring.nt; ++s) c->old_tets[s] = ring.tets[s];
  c->n_new = 0;
}

}  // namespace

double BestTriangulation(const std::vector<Vec3>& p, int32_t a, int32_t b, const int32_t* poly,
                         int n, PolygonTriangulation* out, FlipMeasure measure, double worth) {
  out->n_tri = 0;
  out->apex_of_closing = -1;
  if (n < 3 || n > kMaxPoly) return kRefused;
  double best[kMaxPoly][kMaxPoly];
  int split[kMaxPoly][kMaxPoly];
  for (int i = 0; i + 1 < n; ++i) best[i][i + 1] = kInf;
  for (int len = 2; len < n; ++len)
    for (int i = 0; i + len < n; ++i) {
      const int j = i + len;
      double bq = kRefused;
      int bk = -1;
      for (int k = i + 1; k < j; ++k) {
        // A split at most `worth` is of no interest (kRefused where nothing is above it).
        const double beat = std::max(bq, worth);
        const double sub = std::min(best[i][k], best[k][j]);
        if (!(sub > beat)) continue;  // cannot beat the best split so far
        const double q1 = NewTetQuality(p, Tet{poly[i], poly[k], poly[j], b}, measure, beat);
        if (!(q1 > beat)) continue;
        const double q2 = NewTetQuality(p, Tet{poly[i], poly[j], poly[k], a}, measure, beat);
        const double q = std::min(sub, std::min(q1, q2));
        if (q > bq) {
          bq = q;
          bk = k;
        }
      }
      best[i][j] = bq;
      split[i][j] = bk;
    }
  const double q = best[0][n - 1];
  if (q == kRefused || split[0][n - 1] < 0) return kRefused;
  Collect(0, n - 1, split, out);
  out->apex_of_closing = split[0][n - 1];
  return q;
}

void EmitTriangulation(int32_t a, int32_t b, const int32_t* poly, const PolygonTriangulation& tr,
                       int32_t label, Candidate* c) {
  for (int i = 0; i < tr.n_tri; ++i) {
    const int32_t x = poly[tr.tri[i][0]], y = poly[tr.tri[i][1]], z = poly[tr.tri[i][2]];
    c->new_tets[c->n_new] = {x, y, z, b};
    c->new_labels[c->n_new++] = label;
    c->new_tets[c->n_new] = {x, z, y, a};
    c->new_labels[c->n_new++] = label;
  }
}

bool EvalEdgeRemoval(const FlipContext& ctx, const EdgeRing& ring, Candidate* c) {
  const MutableMesh& m = *ctx.mesh;
  int32_t label;
  if (!ctx.edge_removal || !ring.closed || ring.nt < 5 || !RingSingleLabel(m, ring, &label))
    return false;
  if (ctx.is_curve_edge(ring.a, ring.b)) return false;
  PolygonTriangulation tr;
  const double q = BestTriangulation(m.points(), ring.a, ring.b, ring.verts.data(), ring.nt, &tr,
                                     m.measure(), ctx.worth);
  if (q == kRefused) return false;
  c->op = Op::kEdgeRemoval;
  FillOld(ring, c);
  EmitTriangulation(ring.a, ring.b, ring.verts.data(), tr, label, c);
  c->min_q = q;
  c->n_vol = 0;
  return true;
}

// The tet (a, b, c, d) of a half that has no other: legal to delete only when its two other
// faces, (a, c, d) and (b, c, d), have a tet of its own label behind them, so that the interface
// moves onto them with the same label pair on both sides.
bool SingleTetHalfRemovable(const MutableMesh& m, int32_t t, int32_t a, int32_t b) {
  const int ia = LocalIndex(m.tet(t), a), ib = LocalIndex(m.tet(t), b);
  if (ia < 0 || ib < 0) return false;
  const int32_t na = m.neighbor(t, ia), nb = m.neighbor(t, ib);
  return na != kNoTet && nb != kNoTet && m.label(na) == m.label(t) && m.label(nb) == m.label(t);
}

bool EvalInterfaceEdgeRemoval(const FlipContext& ctx, const EdgeRing& ring, Candidate* c) {
  const MutableMesh& m = *ctx.mesh;
  if (!ctx.interface_flips || !ring.closed || ring.nt < 3) return false;
  if (ctx.is_curve_edge(ring.a, ring.b)) return false;
  // Exactly two label changes around the ring, between exactly two labels.
  const int nt = ring.nt;
  int change[3], n_change = 0;
  for (int s = 0; s < nt; ++s)
    if (m.label(ring.tets[s]) != m.label(ring.tets[(s + nt - 1) % nt])) {
      if (n_change == 2) return false;
      change[n_change++] = s;
    }
  if (n_change != 2) return false;
  const int s1 = change[0], s2 = change[1];
  const int32_t l1 = m.label(ring.tets[s1]), l2 = m.label(ring.tets[s2]);
  // Half 1: tets s1..s2-1, polygon verts s1..s2; half 2: tets s2..s1-1+nt, verts s2..s1+nt.
  // A half of one tet (polygon of 2 vertices) is a flat sliver between the two interface
  // triangles: it is deleted and the interface moves onto its other two faces.
  const int n1 = s2 - s1 + 1, n2 = nt - (s2 - s1) + 1;
  if (n1 < 2 || n2 < 2) return false;
  int32_t poly1[kMaxRing + 1], poly2[kMaxRing + 1];
  for (int i = 0; i < n1; ++i) poly1[i] = ring.verts[(s1 + i) % nt];
  for (int i = 0; i < n2; ++i) poly2[i] = ring.verts[(s2 + i) % nt];
  const int32_t a = ring.a, b = ring.b, cc = poly1[0], d = poly1[n1 - 1];
  if (n1 == 2 && !SingleTetHalfRemovable(m, ring.tets[s1], a, b)) return false;
  if (n2 == 2 && !SingleTetHalfRemovable(m, ring.tets[s2], a, b)) return false;
  const auto& p = m.points();
  PolygonTriangulation t1, t2;
  double q1 = 2.0, q2 = 2.0;
  if (n1 > 2 && (q1 = BestTriangulation(p, a, b, poly1, n1, &t1, m.measure(), ctx.worth)) == kRefused) return false;
  if (n2 > 2 && (q2 = BestTriangulation(p, a, b, poly2, n2, &t2, m.measure(), ctx.worth)) == kRefused) return false;
  // Old interface triangles (a, b, c) and (a, b, d), new (a, c, d) and (b, c, d); all seen from
  // label l1 (towards a vertex of a half-1 tet, or away from a half-2 one).
  const bool from2 = n1 == 2;
  const int32_t apex = from2 ? poly2[t2.apex_of_closing] : poly1[t1.apex_of_closing];
  const SideTriangle tris[4] = {{a, b, cc, poly1[1]},
                                {a, b, d, poly1[n1 - 2]},
                                {a, cc, d, apex, from2},
                                {b, cc, d, apex, from2}};
  // A sliver half (one tet) may also unbend a bent or folded interface (SliverUnbendAllowed).
  const bool sliver = n1 == 2 || n2 == 2;
  if (!SurfaceChangeAllowed(ctx, tris) && !(sliver && SliverUnbendAllowed(ctx, tris)))
    return false;
  c->op = sliver ? Op::kInterfaceSliverRemoval : Op::kInterfaceEdgeRemoval;
  FillOld(ring, c);
  if (n1 > 2) EmitTriangulation(a, b, poly1, t1, l1, c);
  if (n2 > 2) EmitTriangulation(a, b, poly2, t2, l2, c);
  if (!CheckVolumeBudget(ctx, c)) return false;
  c->min_q = std::min(q1, q2);
  return true;
}

bool EvalBoundaryEdgeRemoval(const FlipContext& ctx, const EdgeRing& ring, Candidate* c) {
  const MutableMesh& m = *ctx.mesh;
  int32_t label;
  if (!ctx.interface_flips || !ctx.edge_removal || ring.closed || ring.nt < 3 ||
      !RingSingleLabel(m, ring, &label))
    return false;
  if (ctx.is_curve_edge(ring.a, ring.b)) return false;
  const int n = ring.nt + 1;
  const int32_t* poly = ring.verts.data();
  const int32_t a = ring.a, b = ring.b;
  PolygonTriangulation tr;
  const double q = BestTriangulation(m.points(), a, b, poly, n, &tr, m.measure(), ctx.worth);
  if (q == kRefused) return false;
  const int32_t apex = poly[tr.apex_of_closing];
  const SideTriangle tris[4] = {{a, b, poly[0], poly[1]},
                                {a, b, poly[n - 1], poly[n - 2]},
                                {a, poly[0], poly[n - 1], apex},
                                {b, poly[0], poly[n - 1], apex}};
  if (!SurfaceChangeAllowed(ctx, tris)) return false;
  c->op = Op::kBoundaryEdgeRemoval;
  FillOld(ring, c);
  EmitTriangulation(a, b, poly, tr, label, c);
  if (!CheckVolumeBudget(ctx, c)) return false;
  c->min_q = q;
  return true;
}

}  // namespace tetflow::topology
