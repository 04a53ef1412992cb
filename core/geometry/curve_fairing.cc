// §3.1: curve fairing by the averaged curvature flow.
#include <cmath>

#include "core/geometry/steps.h"
#include "core/parallel/first_exception.h"

namespace tetflow {

double MaxDisplacement(const std::vector<Vec3>& before, const std::vector<Vec3>& after) {
  double m = 0;  // a maximum: the same whatever the thread count
  const int64_t n = int64_t(before.size());
#pragma omp parallel for schedule(static) reduction(max : m) if (n > 16384)
  for (int64_t i = 0; i < n; ++i) m = std::max(m, (after[i] - before[i]).squaredNorm());
  return std::sqrt(m);
}

StepOutcome CurveFairing(GeomContext& ctx, int iterations, double step) {
  StepOutcome out;
  auto& pts = ctx.mesh->points;
  const std::vector<Vec3> start = pts;
  std::vector<Vec3> disp(pts.size(), Vec3::Zero());
  std::vector<char> has(pts.size(), 0);
  std::vector<double> moved(pts.size(), 0);
  int64_t moved_count = 0, rejected = 0, corr_rejected = 0;
  const std::map<int32_t, double> vol0 = LabelVolumeMap(*ctx.mesh);
  const int64_t ncurves = int64_t(ctx.original.num_curves());
  for (int it = 0; it < iterations; ++it) {
    // The curves in parallel: each curve's sums are its own, in its vertex order, and a curve-class
    // vertex lies on one curve only (the loop writes only those).
    FirstException ex;  // the per-curve arrays allocate (core/parallel/first_exception.h)
#pragma omp parallel for schedule(dynamic, 4) num_threads(ctx.threads) if (ncurves > 8)
    for (int64_t c = 0; c < ncurves; ++c) ex.Run([&] {
      const auto& cv = ctx.original.curve_vertices(int32_t(c));
      const bool closed = ctx.original.curve_closed(int32_t(c));
      const int n = int(cv.size());
      if (n < 3) return;
      auto X = [&](int i) -> const Vec3& { return pts[cv[closed ? (i + n) % n : i]]; };
      const int first = closed ? 0 : 1, last = closed ? n - 1 : n - 2;
      // eqs. (3)-(4): h_i = (t_{i+1} - t_i) / s_i and the s-weighted mean h.
      std::vector<Vec3> hv(n, Vec3::Zero());
      std::vector<double> s(n, 0);
      double num = 0, den = 0, mean_s = 0;
      for (int i = first; i <= last; ++i) {
        const Vec3 e0 = X(i) - X(i - 1), e1 = X(i + 1) - X(i);
        const double l0 = e0.norm(), l1 = e1.norm();
        if (!(l0 > 0 && l1 > 0)) continue;
        s[i] = 0.5 * (l0 + l1);
        hv[i] = (e1 / l1 - e0 / l0) / s[i];
        num += s[i] * hv[i].norm();
        den += s[i];
        mean_s += s[i];
      }
      if (!(den > 0)) return;
      // eq. (4) averages |h_i|. That is right for closed curves (it keeps their enclosed area), but
      // on an open curve with fixed ends it drives |h_i| to a constant instead of to 0 (a noisy
      // line becomes a zigzag of constant curvature). For open curves the curvature *vectors* are
      // averaged: the same for a consistently bent curve, about 0 for noise, so noise is removed
      // while a bent curve keeps most of its bend.
      double hbar = num / den;
      if (!closed) {
        Vec3 hv_mean = Vec3::Zero();
        for (int i = first; i <= last; ++i) hv_mean += s[i] * hv[i];
        hbar = hv_mean.norm() / den;
      }
      mean_s /= double(last - first + 1);
      const double tau = step * mean_s * mean_s;
      // eq. (5): explicit Euler step x_i += tau (|h_i| - h) n_i, end points fixed.
      for (int i = first; i <= last; ++i) {
        const int32_t v = cv[closed ? (i + n) % n : i];
        if (ctx.iface.vertex_class[v] != VertexClass::kCurve) continue;
        const double hn = hv[i].norm();
        if (!(hn > 0)) continue;
        disp[v] = tau * (hn - hbar) * (hv[i] / hn);
        has[v] = 1;
      }
    });
    ex.RethrowIfAny();
    std::vector<char> ok(pts.size(), 0);
    if (!ForEachColoured(ctx, [&](int32_t v) { return has[v] != 0; },
                         [&](int32_t v) {
                           moved[v] = TryMove(ctx, v, disp[v], Constraint::kBound, Acceptance::kFloor);
                           ok[v] = moved[v] > 0;
                         })) {
      out.cancelled = true;
      break;
    }
    for (size_t v = 0; v < pts.size(); ++v)
      if (has[v]) ok[v] ? ++moved_count : ++rejected;
    std::fill(has.begin(), has.end(), 0);
    // Curves move label boundaries: the adjacent patches give the volume back.
    if (!ctx.surface_only) corr_rejected += LabelVolumeCorrection(ctx, vol0, 3);
  }
  out.counters["volume_correction_rejected"] = corr_rejected;
  out.counters["curve_moves"] = moved_count;
  out.counters["curve_moves_rejected"] = rejected;
  out.max_displacement = MaxDisplacement(start, pts);
  return out;
}

}  // namespace tetflow
