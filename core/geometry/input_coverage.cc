#include "core/geometry/input_coverage.h"

#include <algorithm>
#include <cstdlib>

#include "core/geometry/original_interface.h"

namespace tetflow {
namespace {

double SegmentDistance2(const Vec3& y, const Vec3& a, const Vec3& b) {
  return (ClosestPointOnSegment(y, a, b) - y).squaredNorm();
}

// Curve vertex: the input polyline between the projections of v's two curve neighbours, against
// the two chords through v.
bool CurveStaysCovered(const GeomContext& ctx, int32_t v, const Vec3& p, double limit2) {
  const int32_t c = ctx.orig_curve[v];
  if (c < 0 || ctx.hint[v] < 0) return true;
  const auto& pts = ctx.mesh->points;
  // v's curve neighbours: the other ends of its curve edges (each lies in v's triangles).
  int32_t nb[3];
  int n = 0;
  for (int32_t t : ctx.tris_of(v))
    for (int32_t u : ctx.iface.triangles[t]) {
      if (u == v || !ctx.iface.is_curve_edge(v, u)) continue;
      bool seen = false;
      for (int k = 0; k < n && !seen; ++k) seen = nb[k] == u;
      if (!seen && n < 3) nb[n++] = u;
    }
  if (n != 2) return true;  // not an inner vertex of a curve (the guard keeps such vertices fixed)
  const std::vector<int32_t>& ov = ctx.original.curve_vertices(c);
  const std::vector<Vec3>& op = ctx.original.points();
  const bool closed = ctx.original.curve_closed(c);
  const int32_t nv = int32_t(ov.size());
  const int32_t nseg = closed ? nv : nv - 1;
  if (nseg <= 1) return true;
  // Segment of the input polyline nearest to y, walking from v's.
  auto segment_of = [&](const Vec3& y) {
    int32_t h = ctx.hint[v];
    ctx.original.ClosestOnCurve(c, y, &h);
    return h;
  };
  const Vec3& a = pts[nb[0]];
  const Vec3& b = pts[nb[1]];
  const Vec3& x = pts[v];
  const int32_t sa = segment_of(a), sb = segment_of(b), sp = segment_of(p);
  // The input vertices between the two neighbours' projections: segment s joins input vertices
  // s and s + 1, so those after segment `lo` up to and including the start of segment lo + count.
  int32_t lo, count;
  if (closed) {
    auto fwd = [&](int32_t from, int32_t to) { return ((to - from) % nseg + nseg) % nseg; };
    if (fwd(sa, sp) <= fwd(sa, sb)) lo = sa, count = fwd(sa, sb);
    else lo = sb, count = fwd(sb, sa);
  } else {
    lo = std::min({sa, sb, sp});
    count = std::max({sa, sb, sp}) - lo;
  }
  // A slide moves a vertex by a fraction of an edge: a span of hundreds of input segments means
  // a walk went astray, and the move is refused rather than judged on a wrong span.
  constexpr int32_t kMaxSpan = 256;
  if (count > kMaxSpan) return false;
  for (int32_t k = 1; k <= count; ++k) {
    const Vec3& w = op[ov[(lo + k) % nv]];
    const double now = std::min(SegmentDistance2(w, a, p), SegmentDistance2(w, p, b));
    if (now <= limit2) continue;
    const double before = std::min(SegmentDistance2(w, a, x), SegmentDistance2(w, x, b));
    if (now > before) return false;
  }
  return true;
}

// Squared distance from y to v's interface triangles with v at p, or a value below `enough`
// once one triangle is closer than that (the callers only compare with it).
double FanDistance2(const GeomContext& ctx, int32_t v, const Vec3& p, const Vec3& y, double enough) {
  const auto& pts = ctx.mesh->points;
  double best = 1e300;
  for (int32_t t : ctx.tris_of(v)) {
    const Tri& tr = ctx.iface.triangles[t];
    Vec3 c[3];
    for (int k = 0; k < 3; ++k) c[k] = tr[k] == v ? p : pts[tr[k]];
    best = std::min(best, (ClosestPointOnTriangle(y, c[0], c[1], c[2]) - y).squaredNorm());
    if (best < enough) break;
  }
  return best;
}

// Surface vertex: input points under v's fan, against the fan.
bool SurfaceStaysCovered(const GeomContext& ctx, int32_t v, const Vec3& p, double limit2) {
  const int32_t patch = ctx.orig_patch[v];
  if (patch < 0) return true;
  const std::vector<Vec3>& op = ctx.original.points();
  const std::vector<Tri>& otri = ctx.original.triangles();
  constexpr int kMax = 4;  // v and the corners of its hint triangle
  int32_t cand[kMax];
  int n = 0;
  auto add = [&](int32_t w) {
    if (w < 0 || size_t(w) >= op.size()) return;
    for (int k = 0; k < n; ++k)
      if (cand[k] == w) return;
    if (n < kMax) cand[n++] = w;
  };
  auto add_hint = [&](int32_t u) {  // the corners of the input triangle under u
    const int32_t h = ctx.hint[u];
    if (h < 0 || size_t(h) >= otri.size() || ctx.original.triangle_patch()[h] != patch) return;
    for (int32_t w : otri[h]) add(w);
  };
  // v's own input position, when v is an input vertex of this patch.
  if (size_t(v) < op.size()) add(v);
  add_hint(v);
  const Vec3& x = ctx.mesh->points[v];
  const auto& pts = ctx.mesh->points;
  for (int k = 0; k < n; ++k) {
    const Vec3& w = op[cand[k]];
    const double now = FanDistance2(ctx, v, p, w, limit2);
    if (now <= limit2) continue;
    const double before = FanDistance2(ctx, v, x, w, 0);
    if (now <= before) continue;
    // A point whose nearest point on the fan is on its rim (the link edges, which the move
    // leaves in place) is covered by a neighbouring fan at least as closely; this move cannot
    // take the interface farther from it than that fan is.
    double rim = 1e300;
    for (int32_t t : ctx.tris_of(v)) {
      const Tri& tr = ctx.iface.triangles[t];
      int32_t e[2], ne = 0;
      for (int32_t u : tr)
        if (u != v && ne < 2) e[ne++] = u;
      if (ne == 2) rim = std::min(rim, SegmentDistance2(w, pts[e[0]], pts[e[1]]));
    }
    if (rim <= before * (1 + 1e-9)) continue;
    return false;
  }
  return true;
}

}  // namespace

bool InputStaysCovered(const GeomContext& ctx, int32_t v, const Vec3& p, double limit2) {
  switch (ctx.iface.vertex_class[v]) {
    case VertexClass::kSurface:
      return SurfaceStaysCovered(ctx, v, p, limit2);
    case VertexClass::kCurve:
      return CurveStaysCovered(ctx, v, p, limit2);
    default:
      return true;
  }
}

}  // namespace tetflow
