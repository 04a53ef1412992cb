// §3.5: volume mesh regularization. Two objectives:
//  - "paper": descend the energy of eq. (17), E = 1/2 sum (1/Q - 1)^2 with Q of eq. (1) (the
//    paper prints 3^(3/2) in its inverse quality; the inverse of eq. (1) needs 3^(5/2), used here),
//    with a step that lowers E and does not lower the worst incident Q;
//  - "worst": raise the worst incident quality directly (non-smooth max-min, as Freitag &
//    Ollivier-Gooch and Stellar do): the steepest ascent direction is the minimum-norm point of
//    the convex hull of the active gradients, followed by a line search that must raise the worst.
// The quality is a TetMeasure: Liu-Joe Q, a dihedral-angle measure, or their minimum.
// Surface and curve vertices (move_interface) move in their tangent plane / along their curve and
// are projected back onto the original patch / curve before the quality is judged.
//
// Speed: each tet's measure is cached in a flat array (a vertex reads its worst from it); only an
// active set of vertices is visited: those with a tet below the target whose star changed since
// they were last tried (a vertex whose star did not change would fail again: the method is
// deterministic). The set starts from what changed since the previous call (fairing moves a few
// interface vertices) and shrinks as vertices converge. A vertex's star is gathered once into
// thread-local flat arrays (no allocation once warm), and a trial position is rejected as soon as
// one tet falls below what the move must beat.
#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/geometry/steps.h"
#include "core/geometry/tet_measure.h"
#include "core/quality/dihedral_floor.h"
#include "core/mesh/orientation.h"
#include "core/quality/tet_quality.h"

namespace tetflow {
namespace {

// Minimum-norm point of the convex hull of g[0..n) (Frank-Wolfe with exact line search).
Vec3 MinNormPoint(const Vec3* g, int n) {
  Vec3 d = Vec3::Zero();
  for (int j = 0; j < n; ++j) d += g[j];
  d /= double(n);
  for (int it = 0; it < 64; ++it) {
    int k = 0;
    double best = 1e300;
    for (int j = 0; j < n; ++j) {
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

// The tets around one vertex, gathered into flat arrays (thread-local, reused).
struct Star {
  std::vector<int32_t> tet;
  std::vector<std::array<Vec3, 4>> p;  // corner positions; v's slot is overwritten per trial
  std::vector<uint8_t> slot;           // local index of v in each tet
  std::vector<double> q, q_try;        // measure per tet: current, last trial
  std::vector<Vec3> g;                 // gradient scratch
  std::vector<int32_t> order;          // local tets, lowest measure first (at Gather)
  double worst = 1, energy = 0;
  int bad = 0;
  double max_cos = 2;  // the dihedral floor (GeomContext::dihedral_floor_cos) for this star, or 2
  int size() const { return int(tet.size()); }
};

// eq. (17) restricted to one tet: 1/2 (1/q - 1)^2, 1/q being the paper's inverse quality.
inline double TetEnergy(double q) { return q > 0 ? 0.5 * (1.0 / q - 1.0) * (1.0 / q - 1.0) : 1e300; }

void Gather(const GeomContext& ctx, int32_t v, const std::vector<double>& tq, Star& s) {
  const auto& pts = ctx.mesh->points;
  const auto tets = ctx.vt.of(v);
  const int n = int(tets.size());
  s.tet.assign(tets.begin(), tets.end());
  s.p.resize(n), s.slot.resize(n), s.q.resize(n), s.q_try.resize(n);
  if (s.g.size() < size_t(n)) s.g.resize(n);
  s.worst = 1e300, s.energy = 0, s.bad = 0;
  for (int k = 0; k < n; ++k) {
    const Tet& tv = ctx.mesh->tets[tets[k]];
    for (int j = 0; j < 4; ++j) s.p[k][j] = pts[tv[j]];
    s.slot[k] = uint8_t(LocalIndex(tv, v));
    s.q[k] = tq[tets[k]];
    s.worst = std::min(s.worst, s.q[k]);
    s.bad += s.q[k] < kBadQuality;
    s.energy += TetEnergy(s.q[k]);
  }
  // Trials are refused as soon as one tet falls below what the move must beat: the tets lowest
  // now are the likeliest to, so Evaluate measures them first (insertion sort: n is ~20).
  s.order.resize(n);
  for (int k = 0; k < n; ++k) {
    int j = k;
    for (; j > 0 && s.q[s.order[j - 1]] > s.q[k]; --j) s.order[j] = s.order[j - 1];
    s.order[j] = k;
  }
  // The dihedral floor: no trial may take the star's smallest angle below min(itself, the floor).
  s.max_cos = 2;
  if (ctx.dihedral_floor_cos <= 1) {
    s.max_cos = ctx.dihedral_floor_cos;
    for (int k = 0; k < n; ++k) s.max_cos = std::max(s.max_cos, SmallestDihedralCos(s.p[k]));
  }
}

struct Trial {
  double worst = 1e300, energy = 0;
  int bad = 0;
};

// Evaluates the star with v at x into s.q_try. Returns false when a tet would be inverted (or its
// orientation is uncertain) or its measure falls below `reject_below` (checked tet by tet: most
// refused trials stop early).
// The tets are measured in s.order (lowest first: refusals come early); the energy is then
// summed in star order, so that the result does not depend on the order of measuring.
bool Evaluate(Star& s, const Vec3& x, TetMeasure measure, double reject_below, Trial* t) {
  *t = Trial{};
  for (int k : s.order) {
    std::array<Vec3, 4> c = s.p[k];
    c[s.slot[k]] = x;
    if (CertainOrientation(c[0], c[1], c[2], c[3]) <= 0) return false;
    const Vec3* q[4] = {&c[0], &c[1], &c[2], &c[3]};
    double m;
    if (measure == TetMeasure::kQDihedral) {
      // min(Q, S) as MeasureTet computes it, with the dear dihedral score S skipped when Q alone
      // already refuses the trial.
      const double lq = LiuJoeQ(c[0], c[1], c[2], c[3]);
      if (lq < reject_below) return false;
      const double sd = DihedralMeasure(q);
      m = sd < lq ? sd : lq;
    } else {
      m = MeasureTet(measure, q);
    }
    if (m < reject_below) return false;
    if (s.max_cos <= 1 && SmallestDihedralCos(c) > s.max_cos) return false;
    s.q_try[k] = m;
    t->worst = std::min(t->worst, m);
    t->bad += m < kBadQuality;
  }
  for (int k = 0; k < s.size(); ++k) t->energy += TetEnergy(s.q_try[k]);
  return true;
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

// A move that raises the worst incident measure by less than this, and lowers the energy of
// eq. (17) around the vertex by less than this fraction, does not wake the vertex's neighbours:
// they were tried with a star that is practically the same.
constexpr double kSignificantGain = 1e-3;

// Tries to improve vertex v: 0 when it did not move, 1 when it moved a little, 2 when the move
// was significant (kSignificantGain). `tq` is updated for its tets.
int OptimizeVertex(GeomContext& ctx, int32_t v, const InteriorOptions& o, TetMeasure measure,
                    std::vector<double>& tq, int64_t* evals) {
  thread_local Star s;
  auto& pts = ctx.mesh->points;
  Gather(ctx, v, tq, s);
  if (s.size() == 0 || !(s.worst < o.target_quality)) return 0;
  const double worst0 = s.worst, energy0 = s.energy;
  const bool constrained = ctx.iface.vertex_class[v] != VertexClass::kInterior;
  // Local length scale: mean length of the edges at v (each counted once per tet).
  double L = 0;
  for (int k = 0; k < s.size(); ++k)
    for (int j = 0; j < 4; ++j)
      if (j != s.slot[k]) L += (s.p[k][j] - pts[v]).norm();
  L /= 3.0 * s.size();
  bool moved = false;
  Eigen::Matrix3d vn;
  if (constrained) vn = VolumeNeutralProjector(ctx, v);
  auto accept = [&](const Vec3& p) {
    pts[v] = p;
    for (int k = 0; k < s.size(); ++k) s.p[k][s.slot[k]] = p;
    std::swap(s.q, s.q_try);
    moved = true;
  };
  // Line search from r along dir, halving; the first acceptable position is taken. Returns the
  // step taken, 0 if none.
  auto try_line = [&](const Vec3& dir, double r, bool energy_mode, int steps) -> double {
    for (int ls = 0; ls < steps; ++ls, r *= 0.5) {
      Vec3 p = pts[v] + r * dir;
      if (constrained) {
        Vec3 c;
        if (!ConstrainToClass(ctx, v, p, Constraint::kProjectKeepVolume, &c, &vn)) continue;
        p = c;
      }
      if (p == pts[v]) return 0;
      ++*evals;
      Trial t;
      // Energy mode: eq. (17) decreases, worst incident quality not lowered. Max-min mode: the
      // worst rises (by a relative 1e-4 at least, so that vertices converge) and no tet is
      // pushed into the lowest bin (a lexicographic max-min: raising one sliver must not make
      // several new bad tets), and the energy does not rise.
      const double floor = energy_mode ? s.worst : s.worst + 1e-4 * std::abs(s.worst) + 1e-9;
      if (!Evaluate(s, p, measure, floor, &t)) continue;
      const bool ok = energy_mode ? (t.energy < s.energy * (1 - 1e-4) && t.worst >= s.worst)
                                  : (t.bad <= s.bad && t.energy <= s.energy);
      if (ok && constrained && !TrianglesStayClose(ctx, v, p)) continue;
      if (ok) {
        accept(p);
        s.worst = t.worst, s.energy = t.energy, s.bad = t.bad;
        return r;
      }
    }
    return 0;
  };
  const bool do_paper = o.objective == "paper" || o.objective == "paper+worst";
  const bool do_worst = o.objective == "worst" || o.objective == "paper+worst";
  auto grad = [&](int k) {
    const std::array<Vec3, 4>& c = s.p[k];
    const Vec3* q[4] = {&c[0], &c[1], &c[2], &c[3]};
    Vec3 g;
    MeasureTet(measure, q, s.slot[k], &g);
    return g;
  };
  if (do_paper) {
    // Each descent step starts from twice the previous accepted one (at most 0.25 L): the
    // energy's scale around a vertex changes little between its steps.
    double r0 = 0.25 * L;
    for (int it = 0; it < 3; ++it) {
      const Eigen::Matrix3d P = MoveProjector(ctx, v);
      Vec3 d = Vec3::Zero();
      // dE/dx = sum (1/q - 1) d(1/q)/dx = -sum (1/q - 1) grad q / q^2 (§3.5's d_i); descent is -d.
      for (int k = 0; k < s.size(); ++k) {
        const double q = s.q[k];
        d += (1.0 / q - 1.0) / (q * q) * grad(k);
      }
      d = P * d;
      const double dl = d.norm();
      if (!(dl > 0) || !std::isfinite(dl)) break;
      const double r = try_line(d / dl, r0, true, 8);
      if (!(r > 0)) break;
      r0 = std::min(0.25 * L, 2 * r);
    }
  }
  if (do_worst) {
    for (int it = 0; it < 5 && s.worst < o.target_quality; ++it) {
      const Eigen::Matrix3d P = MoveProjector(ctx, v);
      int na = 0;
      const double tol = std::abs(s.worst) * 0.05 + 1e-4;  // active set: within 5 % of the worst
      for (int k = 0; k < s.size(); ++k) {
        if (s.q[k] > s.worst + tol) continue;
        if (int(s.g.size()) < na + 7) s.g.resize(na + 7);
        const std::array<Vec3, 4>& c = s.p[k];
        const Vec3* q[4] = {&c[0], &c[1], &c[2], &c[3]};
        const int nc = MeasureComponents(measure, q, s.slot[k], s.worst + tol, &s.g[na]);
        for (int j = na; j < na + nc; ++j) s.g[j] = P * s.g[j];
        na += nc;
      }
      if (na == 0) break;
      const Vec3 d = MinNormPoint(s.g.data(), na);
      const double dl = d.norm();
      if (!(dl > 1e-14) || !std::isfinite(dl)) break;
      // First step: where the linear model of the active tets would gain half the worst (at
      // least 0.05: dihedral measures of near-flat tets are 0 or negative), within [1e-3 L, 0.25 L].
      const double r = std::min(0.25 * L, std::max(1e-3 * L, 0.5 * std::max(s.worst, 0.05) / dl));
      if (!(try_line(d / dl, r, false, 8) > 0)) break;
    }
  }
  if (!moved) return 0;
  for (int k = 0; k < s.size(); ++k) tq[s.tet[k]] = s.q[k];
  const bool significant = s.worst > worst0 + kSignificantGain || s.energy < energy0 * (1 - kSignificantGain);
  return significant ? 2 : 1;
}

TetMeasure MeasureOf(const std::string& name) {
  if (name == "dihedral") return TetMeasure::kDihedral;
  if (name == "q+dihedral") return TetMeasure::kQDihedral;
  if (name == "targets") return TetMeasure::kTargets;
  if (name == "q-capped") return TetMeasure::kQCapped;
  return TetMeasure::kQ;
}

}  // namespace

StepOutcome InteriorSmoothing(GeomContext& ctx, const InteriorOptions& options) {
  StepOutcome out;
  if (ctx.surface_only) return out;
  auto& pts = ctx.mesh->points;
  const auto& tets = ctx.mesh->tets;
  const std::vector<Vec3> start = pts;
  const size_t n = pts.size();
  const int64_t nt = int64_t(tets.size());
  const TetMeasure measure = MeasureOf(options.measure);
  std::vector<double> tq(nt);
#pragma omp parallel for schedule(static) num_threads(ctx.threads)
  for (int64_t t = 0; t < nt; ++t) {
    const Tet& tv = tets[t];
    const Vec3* q[4] = {&pts[tv[0]], &pts[tv[1]], &pts[tv[2]], &pts[tv[3]]};
    tq[t] = MeasureTet(measure, q);
  }
  auto worst_of = [&](int32_t v) {
    double w = 1e300;
    for (int32_t t : ctx.vt.of(v)) w = std::min(w, tq[t]);
    return w;
  };
  auto eligible = [&](int32_t v) {
    const VertexClass c = ctx.iface.vertex_class[v];
    if (c == VertexClass::kFixed) return false;
    if (c != VertexClass::kInterior && !options.move_interface) return false;
    return worst_of(v) < options.target_quality;
  };
  // What the previous call left settled, if its options were these and the tets are the same.
  const std::string key = absl::StrCat(options.objective, "/", options.measure, "/", options.target_quality, "/",
                                       options.move_interface, "/", nt);
  const bool resume = ctx.interior_key == key && ctx.interior_snapshot.size() == n;
  // The per-vertex loops below are independent per vertex (or only set flags to 1): parallel,
  // with the same result at any thread count.
  const int64_t nv = int64_t(n);
  std::vector<char> changed(n, 1);
  if (resume) {
#pragma omp parallel for schedule(dynamic, 1024) num_threads(ctx.threads)
    for (int64_t v = 0; v < nv; ++v) changed[v] = pts[v] != ctx.interior_snapshot[v];
  }
  std::vector<char> active(n, 0), moved(n, 0);
#pragma omp parallel for schedule(static) num_threads(ctx.threads)
  for (int64_t v = 0; v < nv; ++v) {
    bool dirty = !resume || !ctx.interior_settled[v];
    if (!dirty)
      for (int32_t t : ctx.vt.of(int32_t(v)))
        for (int32_t u : tets[t]) dirty |= changed[u] != 0;
    active[v] = dirty && eligible(int32_t(v));
  }
  std::vector<int64_t> evals(n, 0);
  int64_t total_moved = 0, total_evals = 0, total_visits = 0;
  int sweeps = 0;
  for (int it = 0; it < options.iterations; ++it) {
    int64_t visits = 0;
#pragma omp parallel for schedule(static) num_threads(ctx.threads) reduction(+ : visits)
    for (int64_t v = 0; v < nv; ++v) visits += active[v];
    if (visits == 0) break;
    total_visits += visits;
    ++sweeps;
    std::fill(moved.begin(), moved.end(), 0);
    if (!ForEachColoured(ctx, [&](int32_t v) { return active[v] != 0; },
                         [&](int32_t v) { moved[v] = OptimizeVertex(ctx, v, options, measure, tq, &evals[v]); })) {
      out.cancelled = true;
      break;
    }
    // Next: the vertices whose star changed significantly (a vertex that moved significantly and
    // its neighbours), still eligible.
    std::fill(active.begin(), active.end(), 0);
    int64_t m = 0;
#pragma omp parallel for schedule(dynamic, 1024) num_threads(ctx.threads) reduction(+ : m)
    for (int64_t v = 0; v < nv; ++v) {
      if (!moved[v]) continue;
      ++m;
      if (moved[v] < 2) continue;
      // Threads may set the same flag: relaxed atomic stores of the same value.
      for (int32_t t : ctx.vt.of(int32_t(v)))
        for (int32_t u : tets[t]) std::atomic_ref<char>(active[u]).store(1, std::memory_order_relaxed);
    }
#pragma omp parallel for schedule(static) num_threads(ctx.threads)
    for (int64_t v = 0; v < nv; ++v)
      if (active[v]) active[v] = eligible(int32_t(v));
    total_moved += m;
  }
  ctx.interior_key = key;
  ctx.interior_snapshot = pts;
  ctx.interior_settled.assign(n, 1);
  for (size_t v = 0; v < n; ++v) ctx.interior_settled[v] = !active[v];
  for (size_t v = 0; v < n; ++v) total_evals += evals[v];
  out.counters["vertex_moves"] = total_moved;
  out.counters["vertex_visits"] = total_visits;
  out.counters["evaluations"] = total_evals;
  out.counters["sweeps"] = sweeps;
  out.max_displacement = MaxDisplacement(start, pts);
  return out;
}

}  // namespace tetflow
