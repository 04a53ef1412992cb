// §3.2: curve regularization by the tangential L2-gradient flow of the edge-length energy.
#include <cmath>

#include "core/geometry/refusal_memo.h"
#include "core/geometry/steps.h"

namespace tetflow {

StepOutcome CurveRegularization(GeomContext& ctx, int iterations, double step, bool local_h) {
  StepOutcome out;
  auto& pts = ctx.mesh->points;
  const std::vector<Vec3> start = pts;
  std::vector<Vec3> disp(pts.size(), Vec3::Zero());
  std::vector<char> has(pts.size(), 0), ok(pts.size(), 0), skipped(pts.size(), 0);
  int64_t moved_count = 0, rejected = 0, remembered = 0;
  RefusalMemo memo(ctx);
  for (int it = 0; it < iterations; ++it) {
    for (size_t c = 0; c < ctx.original.num_curves(); ++c) {
      const auto& cv = ctx.original.curve_vertices(int32_t(c));
      const bool closed = ctx.original.curve_closed(int32_t(c));
      const int n = int(cv.size());
      if (n < 3) continue;
      auto X = [&](int i) -> const Vec3& { return pts[cv[closed ? (i + n) % n : i]]; };
      const int first = closed ? 0 : 1, last = closed ? n - 1 : n - 2;
      // eq. (6): h = L / n, the global target, updated every iteration.
      double L = 0;
      const int nseg = closed ? n : n - 1;
      for (int i = 0; i < nseg; ++i) L += (X(i + 1) - X(i)).norm();
      const double hglobal = L / nseg;
      for (int i = first; i <= last; ++i) {
        const int32_t v = cv[closed ? (i + n) % n : i];
        if (ctx.iface.vertex_class[v] != VertexClass::kCurve) continue;
        const Vec3 &xm = X(i - 1), &x = X(i), &xp = X(i + 1);
        const double a = (x - xm).norm(), b = (xp - x).norm();
        if (!(a > 0 && b > 0)) continue;
        // Tangent of the quadratic through x_{i-1}, x_i, x_{i+1} at x_i (chord-length
        // parameters -a, 0, b): x'(0) = -b/(a(a+b)) x_{i-1} + (b-a)/(ab) x_i + a/(b(a+b)) x_{i+1}.
        Vec3 e = -b / (a * (a + b)) * xm + (b - a) / (a * b) * x + a / (b * (a + b)) * xp;
        const double el = e.norm();
        if (!(el > 0)) continue;
        e /= el;
        // Remark 2: local h_i = mean of the two incident lengths.
        const double h = local_h ? 0.5 * (a + b) : hglobal;
        // eq. (8): x^{k+1} = x^k - tau [ (|x_{i+1}-x_i| - h) e e^T (x_i - x_{i+1}) / |.| +
        //                                (|x_i - x_{i-1}| - h) e e^T (x_i - x_{i-1}) / |.| ].
        const Vec3 g = (b - h) * e * e.dot((x - xp) / b) + (a - h) * e * e.dot((x - xm) / a);
        disp[v] = -step * g;
        // Within 1 % of the target spacing: left where it is (see patch regularization).
        has[v] = disp[v].norm() > 0.01 * h;
      }
    }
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
    for (size_t v = 0; v < pts.size(); ++v)
      if (has[v]) ok[v] ? ++moved_count : ++rejected;
    for (size_t v = 0; v < pts.size(); ++v) remembered += skipped[v];
    std::fill(has.begin(), has.end(), 0);
    std::fill(skipped.begin(), skipped.end(), 0);
  }
  out.counters["curve_moves"] = moved_count;
  out.counters["curve_moves_rejected"] = rejected;
  out.counters["curve_refusals_remembered"] = remembered;  // of the rejected: not tried again
  out.max_displacement = MaxDisplacement(start, pts);
  return out;
}

}  // namespace tetflow
