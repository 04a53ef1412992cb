// §3.5: volume mesh regularization. Two objectives:
//  - "paper": descend the energy of eq. (17), E = 1/2 sum (1/Q - 1)^2 with Q of eq. (1) (the
//    paper prints 3^(3/2) in its inverse quality; the inverse of eq. (1) needs 3^(5/2), used here),
//    with a step that lowers E and does not lower the worst incident Q;
//  - "worst": raise the worst incident Q directly (non-smooth max-min, as Freitag &
//    Ollivier-Gooch and Stellar do): the steepest ascent direction is the minimum-norm point of
//    the convex hull of the active gradients, followed by a line search that must raise the worst.
// Surface and curve vertices (move_interface) move in their tangent plane / along their curve and
// are projected back onto the original patch / curve before the quality is judged.
#include <algorithm>
#include <cmath>

#include "core/geometry/steps.h"
#include "core/mesh/orientation.h"
#include "core/quality/tet_quality.h"

namespace tetflow {

// Gradient of eq. (1), Q = C V / S^(3/2): grad Q = C (grad V / S^(3/2) - 3/2 V grad S / S^(5/2)),
// grad V = -N_i / 6 with N_i the outward (unnormalized, 2 x area) normal of the face opposite i,
// grad S = 2 sum_j (x_i - x_j).
Vec3 LiuJoeQGradient(const Vec3* p[4], int i) {
  const auto& f = kTetFaces[i];
  const Vec3 N = (*p[f[1]] - *p[f[0]]).cross(*p[f[2]] - *p[f[0]]);
  const Vec3 gV = -N / 6.0;
  Vec3 gS = Vec3::Zero();
  for (int j = 0; j < 4; ++j)
    if (j != i) gS += 2.0 * (*p[i] - *p[j]);
  const double S = SumSquaredEdges(*p[0], *p[1], *p[2], *p[3]);
  const double V = SignedVolume(*p[0], *p[1], *p[2], *p[3]);
  if (!(S > 0)) return Vec3::Zero();
  const double s15 = S * std::sqrt(S);
  return kLiuJoeConstant * (gV / s15 - 1.5 * V * gS / (s15 * S));
}

namespace {

// Minimum-norm point of the convex hull of `g` (Frank-Wolfe with exact line search).
Vec3 MinNormPoint(const std::vector<Vec3>& g) {
  Vec3 d = Vec3::Zero();
  for (const Vec3& x : g) d += x;
  d /= double(g.size());
  for (int it = 0; it < 64; ++it) {
    size_t k = 0;
    double best = 1e300;
    for (size_t j = 0; j < g.size(); ++j) {
      const double s = g[j].dot(d);
      if (s < best) best = s, k = j;
    }
    const double gap = d.squaredNorm() - best;
    if (gap <= 1e-12 * d.squaredNorm()) break;
    const Vec3 diff = d - g[k];
    const double dd = diff.squaredNorm();
    if (!(dd > 0)) break;
    const double gamma = std::clamp(diff.dot(d) / dd, 0.0, 1.0);
    d -= gamma * diff;
  }
  return d;
}

constexpr double kBad = 0.2;  // the paper's first quality bin: [0, 0.2)

struct Local {
  std::vector<double> q;  // per incident tet
  double worst = 1;
  int bad = 0;            // incident tets with Q < kBad
  double energy = 0;      // eq. (17) restricted to the incident tets
};

Local Evaluate(const GeomContext& ctx, int32_t v, const Vec3& x, bool* valid) {
  Local L;
  L.worst = 1e300;
  *valid = true;
  const auto& pts = ctx.mesh->points;
  for (int32_t t : ctx.vt.of(v)) {
    const Tet& tv = ctx.mesh->tets[t];
    const Vec3* q[4];
    for (int k = 0; k < 4; ++k) q[k] = tv[k] == v ? &x : &pts[tv[k]];
    if (CertainOrientation(*q[0], *q[1], *q[2], *q[3]) <= 0) {
      *valid = false;
      return L;
    }
    const double Q = LiuJoeQ(*q[0], *q[1], *q[2], *q[3]);
    L.q.push_back(Q);
    L.worst = std::min(L.worst, Q);
    L.bad += Q < kBad;
    // eq. (17): 1/2 (1/Q - 1)^2, 1/Q being the paper's inverse quality.
    L.energy += 0.5 * (1.0 / Q - 1.0) * (1.0 / Q - 1.0);
  }
  return L;
}

// Projector on the directions v may move in: identity, tangent plane, or curve tangent.
Eigen::Matrix3d MoveProjector(GeomContext& ctx, int32_t v) {
  const VertexClass c = ctx.iface.vertex_class[v];
  if (c == VertexClass::kSurface) {
    const Vec3 n = VertexNormal(ctx, v);
    return Eigen::Matrix3d::Identity() - n * n.transpose();
  }
  if (c == VertexClass::kCurve) {
    const Vec3 t = ctx.original.SegmentDirection(ctx.orig_curve[v], ctx.hint[v]);
    return t * t.transpose();
  }
  return Eigen::Matrix3d::Identity();
}

// Returns true when the vertex moved.
bool OptimizeVertex(GeomContext& ctx, int32_t v, const std::string& objective, int64_t* evals) {
  auto& pts = ctx.mesh->points;
  bool valid;
  Local cur = Evaluate(ctx, v, pts[v], &valid);
  if (!valid || cur.q.empty()) return false;
  const bool constrained = ctx.iface.vertex_class[v] != VertexClass::kInterior;
  // Local length scale: mean length of the edges at v.
  double L = 0;
  int ne = 0;
  for (int32_t t : ctx.vt.of(v))
    for (int32_t u : ctx.mesh->tets[t])
      if (u != v) L += (pts[u] - pts[v]).norm(), ++ne;
  L /= std::max(ne, 1);
  bool moved = false;
  const auto tets = ctx.vt.of(v);
  auto try_line = [&](const Vec3& dir, double r, bool energy_mode) {
    for (int ls = 0; ls < 8; ++ls, r *= 0.5) {
      Vec3 p = pts[v] + r * dir;
      if (constrained) {
        Vec3 c;
        if (!ConstrainToClass(ctx, v, p, Constraint::kProjectKeepVolume, &c)) continue;
        p = c;
      }
      bool ok;
      ++*evals;
      Local nl = Evaluate(ctx, v, p, &ok);
      if (!ok) continue;
      // Energy mode: eq. (17) decreases, worst incident Q not lowered. Max-min mode: the worst
      // rises and no tet is pushed into the lowest bin (a lexicographic max-min: raising one
      // sliver must not make several new bad tets).
      const bool accept = energy_mode ? (nl.energy < cur.energy && nl.worst >= cur.worst)
                                      : (nl.worst > cur.worst + 1e-9 && nl.bad <= cur.bad && nl.energy <= cur.energy);
      if (accept) {
        pts[v] = p;
        cur = std::move(nl);
        return true;
      }
    }
    return false;
  };
  const bool do_paper = objective == "paper" || objective == "paper+worst";
  const bool do_worst = objective == "worst" || objective == "paper+worst";
  if (do_paper) {
    for (int it = 0; it < 3; ++it) {
      const Eigen::Matrix3d P = MoveProjector(ctx, v);
      Vec3 d = Vec3::Zero();
      for (size_t k = 0; k < tets.size(); ++k) {
        const Tet& tv = ctx.mesh->tets[tets[k]];
        const Vec3* q[4];
        for (int j = 0; j < 4; ++j) q[j] = &pts[tv[j]];
        const double Q = cur.q[k];
        // dE/dx = sum (1/Q - 1) d(1/Q)/dx = -sum (1/Q - 1) grad Q / Q^2 (§3.5's d_i).
        d += -(1.0 / Q - 1.0) / (Q * Q) * LiuJoeQGradient(q, LocalIndex(tv, v));
      }
      d = -(P * d);
      const double dl = d.norm();
      if (!(dl > 0) || !std::isfinite(dl)) break;
      if (!try_line(d / dl, 0.25 * L, true)) break;
      moved = true;
    }
  }
  if (do_worst) {
    for (int it = 0; it < 5; ++it) {
      const Eigen::Matrix3d P = MoveProjector(ctx, v);
      std::vector<Vec3> g;
      const double tol = cur.worst * 0.05 + 1e-4;  // active set: within 5 % of the worst
      for (size_t k = 0; k < tets.size(); ++k) {
        if (cur.q[k] > cur.worst + tol) continue;
        const Tet& tv = ctx.mesh->tets[tets[k]];
        const Vec3* q[4];
        for (int j = 0; j < 4; ++j) q[j] = &pts[tv[j]];
        g.push_back(P * LiuJoeQGradient(q, LocalIndex(tv, v)));
      }
      const Vec3 d = MinNormPoint(g);
      const double dl = d.norm();
      if (!(dl > 1e-14) || !std::isfinite(dl)) break;
      // First step: the linear model's gain, capped at 0.25 L.
      const double r = std::min(0.25 * L, std::max(1e-3 * L, 0.5 * cur.worst / dl));
      if (!try_line(d / dl, r, false)) break;
      moved = true;
    }
  }
  return moved;
}

}  // namespace

StepOutcome InteriorSmoothing(GeomContext& ctx, const InteriorOptions& options) {
  StepOutcome out;
  if (ctx.surface_only) return out;
  auto& pts = ctx.mesh->points;
  const std::vector<Vec3> start = pts;
  const size_t n = pts.size();
  std::vector<char> moved(n, 0);
  std::vector<int64_t> evals(n, 0);
  int64_t total_moved = 0, total_evals = 0;
  for (int it = 0; it < options.iterations; ++it) {
    auto want = [&](int32_t v) {
      const VertexClass c = ctx.iface.vertex_class[v];
      if (c == VertexClass::kFixed) return false;
      if (c != VertexClass::kInterior && !options.move_interface) return false;
      if (options.target_quality >= 1) return true;
      bool valid;
      return WorstQualityAt(ctx, v, pts[v], &valid) < options.target_quality;
    };
    std::fill(moved.begin(), moved.end(), 0);
    if (!ForEachColoured(ctx, want, [&](int32_t v) { moved[v] = OptimizeVertex(ctx, v, options.objective, &evals[v]); })) {
      out.cancelled = true;
      break;
    }
    int64_t m = 0;
    for (size_t v = 0; v < n; ++v) m += moved[v];
    total_moved += m;
    // Converged enough: fewer than 0.5 % of the vertices still move.
    if (m * 200 < int64_t(n)) break;
  }
  for (size_t v = 0; v < n; ++v) total_evals += evals[v];
  out.counters["vertex_moves"] = total_moved;
  out.counters["evaluations"] = total_evals;
  out.max_displacement = MaxDisplacement(start, pts);
  return out;
}

}  // namespace tetflow
