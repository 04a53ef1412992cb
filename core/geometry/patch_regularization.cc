// §3.4: patch regularization by the tangential flows of eq. (16).
#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "core/geometry/refusal_memo.h"
#include "core/geometry/steps.h"
#include "core/parallel/first_exception.h"

namespace tetflow {
namespace {

constexpr double kMinRegularizationMove = 0.01;  // in units of the local target length

// Unit normal at x from the quadratic fitting surface (paper ref. [20]): in the frame of the
// area-weighted normal n0, fit z = a u^2 + b uv + c v^2 + d u + e v to the ring by least squares;
// the normal at the origin is (-d, -e, 1). Falls back to n0 with fewer than 5 neighbours.
Vec3 QuadricNormal(const Vec3& x, const std::vector<Vec3>& ring, const Vec3& n0) {
  if (ring.size() < 5 || n0.squaredNorm() == 0) return n0;
  Vec3 t1 = n0.unitOrthogonal(), t2 = n0.cross(t1);
  double scale = 0;
  for (const Vec3& q : ring) scale += (q - x).norm();
  scale /= double(ring.size());
  if (!(scale > 0)) return n0;
  // Normal equations accumulated row by row (fixed size: no allocation).
  Eigen::Matrix<double, 5, 5> A = Eigen::Matrix<double, 5, 5>::Zero();
  Eigen::Matrix<double, 5, 1> rhs = Eigen::Matrix<double, 5, 1>::Zero();
  for (const Vec3& q : ring) {
    const Vec3 r = (q - x) / scale;
    const double u = r.dot(t1), v = r.dot(t2);
    Eigen::Matrix<double, 5, 1> row;
    row << u * u, u * v, v * v, u, v;
    A += row * row.transpose();
    rhs += row * r.dot(n0);
  }
  Eigen::LDLT<Eigen::Matrix<double, 5, 5>> ldlt(A);
  if (ldlt.info() != Eigen::Success || !(std::abs(A.determinant()) > 1e-10)) return n0;
  const Eigen::Matrix<double, 5, 1> c = ldlt.solve(rhs);
  Vec3 n = n0 - c[3] * t1 - c[4] * t2;
  const double l = n.norm();
  if (!(l > 0) || !std::isfinite(l) || n.dot(n0) < 0.5 * l) return n0;  // a wild fit: keep n0
  return n / l;
}

}  // namespace

StepOutcome PatchRegularization(GeomContext& ctx, int iterations, double step, bool local_h) {
  StepOutcome out;
  auto& pts = ctx.mesh->points;
  const std::vector<Vec3> start = pts;
  const size_t n = pts.size();
  std::vector<Vec3> disp(n, Vec3::Zero());
  std::vector<char> has(n, 0), ok(n, 0), skipped(n, 0);
  int64_t moved = 0, rejected = 0, remembered = 0;
  RefusalMemo memo(ctx);
  constexpr double kEquilateral = 1.5196713713031853;  // 2 / 3^(1/4)
  std::vector<double> tri_area;
  for (int it = 0; it < iterations; ++it) {
    // Global h per patch: 2 / 3^(1/4) sqrt(A / m), updated every iteration.
    std::vector<double> parea(ctx.iface.patches.size(), 0.0);
    std::vector<int64_t> pcount(ctx.iface.patches.size(), 0);
    // The triangles' areas in parallel, summed per patch by one thread in triangle order (the
    // same rounding at any thread count).
    const int64_t ntri = int64_t(ctx.iface.triangles.size());
    tri_area.resize(ntri);
#pragma omp parallel for schedule(static) num_threads(ctx.threads)
    for (int64_t t = 0; t < ntri; ++t) {
      const Tri& tr = ctx.iface.triangles[t];
      tri_area[t] = 0.5 * (pts[tr[1]] - pts[tr[0]]).cross(pts[tr[2]] - pts[tr[0]]).norm();
    }
    for (int64_t t = 0; t < ntri; ++t) {
      parea[ctx.iface.triangle_patch[t]] += tri_area[t];
      ++pcount[ctx.iface.triangle_patch[t]];
    }
    FirstException ex;  // the rings allocate: rethrown after the loop (core/parallel/first_exception.h)
#pragma omp parallel for schedule(dynamic, 256) num_threads(ctx.threads)
    for (int64_t vi = 0; vi < int64_t(n); ++vi) ex.Run([&] {
      const int32_t v = int32_t(vi);
      if (ctx.iface.vertex_class[v] != VertexClass::kSurface) return;
      auto tris = ctx.tris_of(v);
      if (tris.empty()) return;
      const int32_t pt = ctx.iface.triangle_patch[tris[0]];
      thread_local std::vector<int32_t> nb;
      nb.clear();
      double area = 0;
      for (int32_t t : tris) {
        const Tri& tr = ctx.iface.triangles[t];
        area += 0.5 * (pts[tr[1]] - pts[tr[0]]).cross(pts[tr[2]] - pts[tr[0]]).norm();
        for (int32_t u : tr)
          if (u != v) nb.push_back(u);
      }
      std::sort(nb.begin(), nb.end());
      nb.erase(std::unique(nb.begin(), nb.end()), nb.end());
      // Remark 2: local h_i from the mean area of the triangles around x_i (the paper prints
      // 2/3^(1/4) * A_i; the square root is what makes it a length, and what the global h uses).
      const double h = local_h ? kEquilateral * std::sqrt(area / double(tris.size()))
                               : kEquilateral * std::sqrt(parea[pt] / double(pcount[pt]));
      thread_local std::vector<Vec3> ring;
      ring.clear();
      for (int32_t u : nb) ring.push_back(pts[u]);
      const Vec3 nrm = QuadricNormal(pts[v], ring, VertexNormal(ctx, v));
      // eq. (16): x^{k+1} = x^k - tau sum_j (|x_j - x_i| - h) P (x_i - x_j) / |x_i - x_j|, with
      // P = e1 e1^T + e2 e2^T = I - n n^T the projection on the tangent plane.
      Vec3 g = Vec3::Zero();
      for (const Vec3& q : ring) {
        const Vec3 e = pts[v] - q;
        const double l = e.norm();
        if (l > 0) g += (l - h) * e / l;
      }
      g -= nrm * nrm.dot(g);
      // tau = step * 2 / valence: the energy's Hessian in the tangent plane is about valence/2.
      disp[v] = -step * 2.0 / double(std::max<size_t>(ring.size(), 1)) * g;
      // A vertex already within 1 % of its target spacing is left where it is: such moves do not
      // change the triangles' quality and would wake the interior step around every vertex.
      has[v] = disp[v].norm() > kMinRegularizationMove * h;
    });
    ex.RethrowIfAny();
    if (!ForEachColoured(ctx, [&](int32_t v) { return has[v] != 0; },
                         [&](int32_t v) {
                           if (memo.Refused(ctx, v, disp[v], it)) {
                             ok[v] = 0, skipped[v] = 1;
                             return;
                           }
                           ok[v] = TryMove(ctx, v, disp[v], Constraint::kProjectKeepVolume, Acceptance::kFloor) > 0;
                           memo.Record(v, disp[v], it, ok[v] != 0);
                         })) {
      out.cancelled = true;
      break;
    }
    for (size_t v = 0; v < n; ++v)
      if (has[v]) ok[v] ? ++moved : ++rejected;
    for (size_t v = 0; v < n; ++v) remembered += skipped[v];
    std::fill(has.begin(), has.end(), 0);
    std::fill(skipped.begin(), skipped.end(), 0);
  }
  out.counters["surface_moves"] = moved;
  out.counters["surface_moves_rejected"] = rejected;
  out.counters["surface_refusals_remembered"] = remembered;  // of the rejected: not tried again
  out.max_displacement = MaxDisplacement(start, pts);
  return out;
}

}  // namespace tetflow
