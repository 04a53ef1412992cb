#include "core/geometry/move_guard.h"

#include <algorithm>
#include <cmath>

#include "core/mesh/orientation.h"
#include "core/quality/tet_quality.h"

namespace tetflow {

double TriangleQuality(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double s = (b - a).squaredNorm() + (c - b).squaredNorm() + (a - c).squaredNorm();
  if (!(s > 0)) return 0;
  return 2.0 * std::sqrt(3.0) * (b - a).cross(c - a).norm() / s;  // 4 sqrt(3) A / sum e^2
}

void GeomContext::Refresh() {
  const size_t n = mesh->points.size();
  if (!surface_only) vt = BuildVertexTets(*mesh);
  vtri_offsets.assign(n + 1, 0);
  for (const Tri& t : iface.triangles)
    for (int32_t v : t) ++vtri_offsets[v + 1];
  for (size_t v = 0; v < n; ++v) vtri_offsets[v + 1] += vtri_offsets[v];
  vtri.resize(vtri_offsets[n]);
  {
    std::vector<int64_t> fill(vtri_offsets.begin(), vtri_offsets.end() - 1);
    for (int32_t t = 0; t < int32_t(iface.triangles.size()); ++t)
      for (int32_t v : iface.triangles[t]) vtri[fill[v]++] = t;
  }
  // Greedy colouring in vertex order (deterministic): conflicting vertices share an element.
  std::vector<int32_t> colour(n, -1);
  std::vector<int32_t> stamp;
  int32_t ncolours = 0;
  for (size_t v = 0; v < n; ++v) {
    if (!movable(int32_t(v))) continue;
    auto mark = [&](int32_t u) {
      const int32_t c = colour[u];
      if (c >= 0) stamp[c] = int32_t(v);
    };
    stamp.resize(ncolours + 1, -1);
    if (!surface_only) {
      for (int32_t t : vt.of(int32_t(v)))
        for (int32_t u : mesh->tets[t]) mark(u);
    }
    for (int32_t t : tris_of(int32_t(v)))
      for (int32_t u : iface.triangles[t]) mark(u);
    int32_t c = 0;
    while (c < ncolours && stamp[c] == int32_t(v)) ++c;
    colour[v] = c;
    if (c == ncolours) ++ncolours;
  }
  colours.assign(ncolours, {});
  for (size_t v = 0; v < n; ++v)
    if (colour[v] >= 0) colours[colour[v]].push_back(int32_t(v));
}

double WorstQualityAt(const GeomContext& ctx, int32_t v, const Vec3& p, bool* valid) {
  const auto& pts = ctx.mesh->points;
  double worst = 1e300;
  *valid = true;
  if (!ctx.surface_only) {
    for (int32_t t : ctx.vt.of(v)) {
      const Tet& tv = ctx.mesh->tets[t];
      const Vec3* q[4];
      for (int k = 0; k < 4; ++k) q[k] = tv[k] == v ? &p : &pts[tv[k]];
      if (CertainOrientation(*q[0], *q[1], *q[2], *q[3]) <= 0) {
        *valid = false;
        return -1;
      }
      worst = std::min(worst, LiuJoeQ(*q[0], *q[1], *q[2], *q[3]));
    }
  } else {
    for (int32_t t : ctx.tris_of(v)) {
      const Tri& tv = ctx.iface.triangles[t];
      const Vec3* q[3];
      for (int k = 0; k < 3; ++k) q[k] = tv[k] == v ? &p : &pts[tv[k]];
      const Vec3 nrm = (*q[1] - *q[0]).cross(*q[2] - *q[0]);
      if (!(nrm.dot(ctx.original_tri_normal[t]) > 0)) {
        *valid = false;
        return -1;
      }
      worst = std::min(worst, TriangleQuality(*q[0], *q[1], *q[2]));
    }
  }
  return worst == 1e300 ? 1.0 : worst;
}

Vec3 ConstrainToClass(GeomContext& ctx, int32_t v, const Vec3& p, Constraint c) {
  const VertexClass cls = ctx.iface.vertex_class[v];
  if (cls == VertexClass::kInterior) return p;
  if (cls == VertexClass::kFixed) return ctx.mesh->points[v];
  const Vec3 q = cls == VertexClass::kSurface
                     ? ctx.original.ClosestOnPatch(ctx.orig_patch[v], p, &ctx.hint[v])
                     : ctx.original.ClosestOnCurve(ctx.orig_curve[v], p, &ctx.hint[v]);
  if (c == Constraint::kProject) return q;
  const Vec3 off = p - q;
  const double d = off.norm();
  if (d <= ctx.max_distance) return p;
  return q + off * (ctx.max_distance / d);
}

// Remark 1: shrink the step by 0.618 until nothing inverts (and quality stays acceptable).
double TryMove(GeomContext& ctx, int32_t v, const Vec3& d, Constraint c, Acceptance a, int max_shrinks) {
  if (!ctx.movable(v)) return 0;
  const Vec3 x = ctx.mesh->points[v];
  bool valid0;
  const double old = WorstQualityAt(ctx, v, x, &valid0);
  const double required = a == Acceptance::kFloor ? std::min(old, ctx.q_floor) : old;
  double s = 1;
  for (int k = 0; k <= max_shrinks; ++k, s *= 0.618) {
    const Vec3 p = ConstrainToClass(ctx, v, x + s * d, c);
    if (p == x) return 0;
    bool valid;
    const double q = WorstQualityAt(ctx, v, p, &valid);
    if (!valid) continue;
    if (a == Acceptance::kFloor ? q >= required : q > required) {
      ctx.mesh->points[v] = p;
      return (p - x).norm();
    }
  }
  return 0;
}

bool ForEachColoured(GeomContext& ctx, const std::function<bool(int32_t)>& want,
                     const std::function<void(int32_t)>& fn) {
  std::vector<int32_t> list;
  for (const auto& colour : ctx.colours) {
    if (ctx.cancelled && ctx.cancelled()) return false;
    list.clear();
    for (int32_t v : colour)
      if (want(v)) list.push_back(v);
    const int64_t n = int64_t(list.size());
#pragma omp parallel for schedule(static) num_threads(ctx.threads) if (n > 256)
    for (int64_t k = 0; k < n; ++k) fn(list[k]);
  }
  return true;
}

std::vector<double> PatchVolumes(const GeomContext& ctx) {
  std::vector<double> vol(ctx.iface.patches.size(), 0.0);
  const auto& p = ctx.mesh->points;
  for (size_t t = 0; t < ctx.iface.triangles.size(); ++t) {
    const Tri& tr = ctx.iface.triangles[t];
    // eq. (11): V = 1/3 \int x.n dA, per triangle det(a, b, c) / 6.
    vol[ctx.iface.triangle_patch[t]] += p[tr[0]].dot(p[tr[1]].cross(p[tr[2]])) / 6.0;
  }
  return vol;
}

Vec3 VertexNormal(const GeomContext& ctx, int32_t v) {
  const auto& p = ctx.mesh->points;
  Vec3 n = Vec3::Zero();
  for (int32_t t : ctx.tris_of(v)) {
    const Tri& tr = ctx.iface.triangles[t];
    n += (p[tr[1]] - p[tr[0]]).cross(p[tr[2]] - p[tr[0]]);
  }
  const double l = n.norm();
  return l > 0 ? Vec3(n / l) : Vec3::Zero();
}

}  // namespace tetflow
