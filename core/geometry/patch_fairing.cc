// §3.3: patch fairing by the volume-preserving averaged mean curvature flow (AMCF).
#include <cmath>

#include "core/geometry/steps.h"

namespace tetflow {
namespace {

// Discrete mean curvature normal (Meyer, Desbrun, Schroeder & Barr; paper refs [8, 20]):
// Hvec_i = 1/(4 A_i) sum_j (cot a_ij + cot b_ij) (x_j - x_i), which is H n with |H| = 1/R on a
// sphere of radius R, pointing to the centre of curvature; A_i is the mixed area of Fig. 4
// (Voronoi area for non-obtuse triangles, else area/2 at an obtuse x_i and area/4 otherwise).
void MeanCurvatureNormal(const GeomContext& ctx, int32_t v, Vec3* hvec, double* area) {
  const auto& p = ctx.mesh->points;
  Vec3 lap = Vec3::Zero();
  double A = 0;
  for (int32_t t : ctx.tris_of(v)) {
    const Tri& tr = ctx.iface.triangles[t];
    const int li = tr[0] == v ? 0 : tr[1] == v ? 1 : 2;
    const Vec3& x = p[v];
    const Vec3& xj = p[tr[(li + 1) % 3]];
    const Vec3& xk = p[tr[(li + 2) % 3]];
    const Vec3 u = xj - x, w = xk - x, r = xk - xj;
    const double dbl = u.cross(w).norm();  // 2 * area
    if (!(dbl > 0)) continue;
    // cot of the angle at xk (opposite edge x-xj) and at xj (opposite edge x-xk).
    const double cot_k = (x - xk).dot(xj - xk) / dbl;
    const double cot_j = (x - xj).dot(xk - xj) / dbl;
    lap += cot_k * u + cot_j * w;
    const double area_t = 0.5 * dbl;
    const bool obtuse_v = u.dot(w) < 0, obtuse_j = (-u).dot(r) < 0, obtuse_k = (-w).dot(-r) < 0;
    if (!obtuse_v && !obtuse_j && !obtuse_k)
      A += (u.squaredNorm() * cot_k + w.squaredNorm() * cot_j) / 8.0;  // Voronoi region
    else
      A += obtuse_v ? area_t / 2 : area_t / 4;
  }
  *area = A;
  *hvec = A > 0 ? Vec3(lap / (4 * A)) : Vec3::Zero();
}

int32_t CurrentPatch(const GeomContext& ctx, int32_t v) {
  auto tris = ctx.tris_of(v);
  return tris.empty() ? -1 : ctx.iface.triangle_patch[tris[0]];
}

}  // namespace

StepOutcome PatchFairing(GeomContext& ctx, int iterations, double step) {
  StepOutcome out;
  auto& pts = ctx.mesh->points;
  const std::vector<Vec3> start = pts;
  const size_t n = pts.size();
  std::vector<Vec3> disp(n, Vec3::Zero());
  std::vector<char> has(n, 0), ok(n, 0);
  int64_t moved = 0, rejected = 0, corr_rejected = 0;
  const double tau = step * ctx.h * ctx.h;
  const std::map<int32_t, double> vol0 = LabelVolumeMap(*ctx.mesh);
  for (int it = 0; it < iterations; ++it) {
    // h(t) = sum H_i A_i / sum A_i over each patch's free vertices (paper, after eq. (14)).
    std::vector<double> hsum(ctx.iface.patches.size(), 0.0), asum(ctx.iface.patches.size(), 0.0);
    std::vector<double> H(n, 0.0);
    std::vector<Vec3> nrm(n, Vec3::Zero());
    for (size_t v = 0; v < n; ++v) {
      if (ctx.iface.vertex_class[v] != VertexClass::kSurface) continue;
      const int32_t pt = CurrentPatch(ctx, int32_t(v));
      if (pt < 0) continue;
      Vec3 hv;
      double A;
      MeanCurvatureNormal(ctx, int32_t(v), &hv, &A);
      nrm[v] = VertexNormal(ctx, int32_t(v));
      H[v] = hv.dot(nrm[v]);
      hsum[pt] += H[v] * A;
      asum[pt] += A;
      has[v] = 1;
    }
    for (size_t v = 0; v < n; ++v) {
      if (!has[v]) continue;
      const int32_t pt = CurrentPatch(ctx, int32_t(v));
      const double hbar = asum[pt] > 0 ? hsum[pt] / asum[pt] : 0;
      // eq. (14), explicit Euler: x_i += tau (H_i - h) n_i.
      disp[v] = tau * (H[v] - hbar) * nrm[v];
    }
    if (!ForEachColoured(ctx, [&](int32_t v) { return has[v] != 0; },
                         [&](int32_t v) {
                           ok[v] = TryMove(ctx, v, disp[v], Constraint::kBound, Acceptance::kFloor) > 0;
                         })) {
      out.cancelled = true;
      break;
    }
    for (size_t v = 0; v < n; ++v)
      if (has[v]) ok[v] ? ++moved : ++rejected;
    std::fill(has.begin(), has.end(), 0);
    corr_rejected += LabelVolumeCorrection(ctx, vol0, 3);
  }
  out.counters["surface_moves"] = moved;
  out.counters["surface_moves_rejected"] = rejected;
  out.counters["volume_correction_rejected"] = corr_rejected;
  out.max_displacement = MaxDisplacement(start, pts);
  return out;
}

}  // namespace tetflow
