// Label volume correction after the fairing flows: AMCF (eq. (14)) keeps volume only in the
// continuous limit and with every vertex free; the guard's refusals and the curve moves break
// the balance, so each patch is shifted along its volume gradient to give every label its volume
// back (a least-squares balance over the label graph).
#include <Eigen/Dense>

#include "core/geometry/steps.h"

namespace tetflow {

int64_t LabelVolumeCorrection(GeomContext& ctx, const std::map<int32_t, double>& target, int rounds,
                              Acceptance acceptance) {
  if (ctx.surface_only) return 0;
  auto& pts = ctx.mesh->points;
  const size_t n = pts.size();
  const size_t np = ctx.iface.patches.size();
  std::map<int32_t, int> row;
  for (auto [l, v] : target) {
    (void)v;
    if (l >= 1) row.emplace(l, int(row.size()));
  }
  int64_t refused = 0;
  for (int r = 0; r < rounds; ++r) {
    const auto vol = LabelVolumeMap(*ctx.mesh);
    Eigen::VectorXd rhs(row.size());
    double worst = 0;
    for (auto [l, k] : row) {
      const double t = target.at(l);
      rhs[k] = t - vol.at(l);
      worst = std::max(worst, std::abs(rhs[k]) / std::max(std::abs(t), 1e-300));
    }
    if (worst < 1e-9) break;
    std::vector<Vec3> g(n, Vec3::Zero());
    std::vector<int32_t> vpatch(n, -1);
    std::vector<double> G(np, 0.0);
    // Each vertex's gradient in parallel; the per-patch sums G by one thread in vertex order
    // (the same rounding at any thread count).
#pragma omp parallel for schedule(dynamic, 256) num_threads(ctx.threads)
    for (int64_t v = 0; v < int64_t(n); ++v) {
      if (ctx.iface.vertex_class[v] != VertexClass::kSurface) continue;
      auto tris = ctx.tris_of(int32_t(v));
      if (tris.empty()) continue;
      Vec3 s = Vec3::Zero();
      for (int32_t t : tris) {
        const Tri& tr = ctx.iface.triangles[t];
        s += (pts[tr[1]] - pts[tr[0]]).cross(pts[tr[2]] - pts[tr[0]]);
      }
      g[v] = s / 6.0;  // oriented out of hi: +g grows hi
      vpatch[v] = ctx.iface.triangle_patch[tris[0]];
    }
    for (size_t v = 0; v < n; ++v)
      if (vpatch[v] >= 0) G[vpatch[v]] += g[v].squaredNorm();
    Eigen::MatrixXd B = Eigen::MatrixXd::Zero(row.size(), np);
    for (size_t p = 0; p < np; ++p) {
      const auto& pa = ctx.iface.patches[p];
      if (G[p] == 0) continue;
      if (auto it = row.find(pa.hi); it != row.end()) B(it->second, p) += G[p];
      if (auto it = row.find(pa.lo); it != row.end()) B(it->second, p) -= G[p];
    }
    const Eigen::VectorXd mu = B.completeOrthogonalDecomposition().solve(rhs);
    std::vector<char> want(n, 0), ok(n, 0);
    for (size_t v = 0; v < n; ++v) want[v] = vpatch[v] >= 0 && mu[vpatch[v]] != 0;
    ForEachColoured(ctx, [&](int32_t v) { return want[v] != 0; },
                    [&](int32_t v) {
                      ok[v] = TryMove(ctx, v, mu[vpatch[v]] * g[v], Constraint::kBound, acceptance, 3) > 0;
                    });
    for (size_t v = 0; v < n; ++v)
      if (want[v] && !ok[v]) ++refused;
  }
  return refused;
}

}  // namespace tetflow
