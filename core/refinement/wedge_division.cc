// Division of a material wedge (vertex_operation.h): a new vertex inside a tet's material,
// joined to the edge of the tet's largest dihedral angle.
//
// Where a tet is the only tet of its label at an edge, both of its faces there lie on interfaces
// (or the boundary), so the label's wedge at the edge is the tet's own angle: splitting the edge
// or sliding its vertices along their patches leaves that angle as it is. Only a new vertex on
// the material's side, joined to the edge, divides it. Two ways of making one:
// - the split of the opposite edge (c, d): its new vertex lies on (c, d) or, where (c, d) runs
//   through the material, anywhere its new tets stay positive, and every tet around (c, d)
//   becomes two that share the split edge (a, b) -> the wedge at (a, b) is divided;
// - insertion into a cavity of the tet's label grown from the tet: every cavity that contains
//   the tet has its interface faces on its boundary, so the cone joins the new vertex to (a, b).
//   The cavities are searched wider than cavity insertion's (a beam of kBeam cavities per size,
//   each placed where its parent's vertex was): the greedy growth across the worst cone face,
//   its vertex at its start, stops at cavities whose cone is flat there, which for a flat bad
//   tet is every small one.
#include <algorithm>
#include <array>
#include <cmath>
#include <set>
#include <vector>

#include "core/mesh/orientation.h"
#include "core/quality/tet_quality.h"
#include "core/refinement/cavity.h"
#include "core/refinement/vertex_operation.h"
#include "core/topology/flip_measure.h"
#include "core/topology/legality.h"
#include "core/topology/vertex_placement.h"

namespace tetflow::refinement {
namespace {

using topology::kSinTargetMax;
using topology::kSinTargetMin;
using topology::kTargetQ;

// Cavities of up to this many tets, the kBeam most promising of each size grown further.
constexpr int kMaxCavityTets = 10;
constexpr int kBeam = 6;

// A new tet's angle at a wedge the bad tet keeps (its own, unchanged) is computed again from
// new points: it may come out this much (measure units) below the bad tet's.
constexpr double kKeepTolerance = 1e-9;

// The targets measure (topology::TargetsMeasure) with the smallest-dihedral target
// theta_f instead of 25 deg:
//   T_f = min(Q / 0.3, sin(theta_min) / sin(theta_f), sin(theta_max) / sin(140 deg))
// and T itself (T_f at 25 deg); false unless the tet is certainly positive.
bool Measures(const std::vector<Vec3>& p, const Tet& t, double sin_floor, double* plain,
              double* floored) {
  const Vec3 &a = p[t[0]], &b = p[t[1]], &c = p[t[2]], &d = p[t[3]];
  if (CertainOrientation(a, b, c, d) <= 0) return false;
  topology::ExtremeDihedrals x;
  if (!topology::FindExtremeDihedrals(a, b, c, d, &x)) return false;
  const double q = LiuJoeQ(a, b, c, d) / kTargetQ;
  const double s_min = x.n[x.kmax].cross(x.n[x.lmax]).norm();
  const double t_max = (x.cmin >= 0 ? 1.0 : x.n[x.kmin].cross(x.n[x.lmin]).norm()) / kSinTargetMax;
  *plain = std::min({q, s_min / kSinTargetMin, t_max});
  *floored = std::min({q, s_min / sin_floor, t_max});
  return true;
}

// What a wedge division is judged by, with the new vertex where it is: the worst T_f of the new
// tets, where every new tet keeps T >= `keep` (the bad tet's T: the angle that bounds it is a
// wedge of the input, which the operation must not narrow). A tet below `keep` gives
// T - keep - 1: lower than any accepted value, and rising towards acceptance; kRefused when a new
// tet is not certainly positive.
double Objective(const std::vector<Vec3>& p, const std::vector<Tet>& tets, double sin_floor,
                 double keep) {
  double worst = 2e300;
  for (const Tet& t : tets) {
    double plain, floored;
    if (!Measures(p, t, sin_floor, &plain, &floored)) return kRefused;
    worst = std::min(worst, plain >= keep - kKeepTolerance ? floored : plain - keep - 1.0);
  }
  return worst;
}

// Compass search for the max of eval from p (objective *best there): the axes and the cube's
// diagonals, the steepest gain of each step taken, the step doubled after a gain and halved
// otherwise, from a quarter of `scale` down to 1e-3 of it. eval(x, &at) scores the trial at x
// (or at the point it maps x to, written to at); on_step_best runs whenever a trial becomes
// its step's best. Returns the final point; *best is its objective.
template <typename Eval, typename OnStepBest>
Vec3 CompassSearch(Vec3 p, double* best, double scale, Eval eval, OnStepBest on_step_best) {
  static const std::array<Vec3, 14> kDirs = [] {
    std::array<Vec3, 14> d;
    for (int i = 0; i < 3; ++i) d[2 * i] = Vec3::Unit(i), d[2 * i + 1] = -Vec3::Unit(i);
    int k = 6;
    for (int sx = -1; sx <= 1; sx += 2)
      for (int sy = -1; sy <= 1; sy += 2)
        for (int sz = -1; sz <= 1; sz += 2) d[k++] = Vec3(sx, sy, sz) / std::sqrt(3.0);
    return d;
  }();
  const double h_max = 0.25 * scale;
  double h = h_max;
  for (int it = 0; it < 200 && h > 1e-3 * scale; ++it) {
    Vec3 step_best = p;
    double q_best = *best;
    for (const Vec3& d : kDirs) {
      Vec3 at;
      const double q = eval(p + h * d, &at);
      if (q > q_best) q_best = q, step_best = at, on_step_best();
    }
    if (q_best > *best) {
      *best = q_best, p = step_best;
      h = std::min(2 * h, h_max);
    } else {
      h *= 0.5;
    }
  }
  return p;
}

// Max-min placement of the trial vertex nv by the objective above: CompassSearch from `start`.
// Returns the objective at *pos.
double PlaceByObjective(const VertexOpContext& ctx, MutableMesh& m, const std::vector<Tet>& tets,
                        double sin_floor, double keep, const Vec3& start, double scale,
                        Vec3* pos) {
  Vec3 p = start;
  MoveTrial(ctx, m, p);
  double best = Objective(m.points(), tets, sin_floor, keep);
  if (best == kRefused) return kRefused;
  p = CompassSearch(
      p, &best, scale,
      [&](const Vec3& x, Vec3* at) {
        *at = x;
        MoveTrial(ctx, m, x);
        return Objective(m.points(), tets, sin_floor, keep);
      },
      [] {});
  MoveTrial(ctx, m, p);
  *pos = p;
  return best;
}

// The smallest angle of t at an edge where t is the only tet of its label (both faces there
// on an interface or the boundary), in radians; 2 pi when there is none.
double SmallestOwnWedge(const MutableMesh& m, int32_t t, const std::array<double, 6>& angle) {
  double w = 2 * M_PI;
  for (int k = 0; k < 6; ++k) {
    // The two faces at edge k are those opposite the tet's other two vertices.
    bool alone = true;
    for (int v = 0; v < 4 && alone; ++v) {
      if (v == kTetEdges[k][0] || v == kTetEdges[k][1]) continue;
      const int32_t n = m.neighbor(t, v);
      alone = n == kNoTet || m.label(n) != m.label(t);
    }
    if (alone) w = std::min(w, angle[k]);
  }
  return w;
}

// The best cone over a connected set of tets of t's label containing t, by the max-min position
// of its new interior vertex (topology::MaxMinVertexPosition), if one beats ctx.bound. A beam
// search: the cavities of each size are grown by one tet of the label across any of their
// faces; the kBeam best by the worst cone tet with the vertex where their parent's placement left
// it are placed (from there) and grown again, up to kMaxCavityTets tets.
bool BestCavity(const VertexOpContext& ctx, MutableMesh& m, int32_t t, VertexCandidate* c) {
  const int32_t label = m.label(t);
  Vec3 start = Vec3::Zero();
  for (int32_t v : m.tet(t)) start += 0.25 * m.points()[v];
  const int32_t nv = BeginTrial(ctx, m, start);
  if (nv < 0) return false;
  struct Node {
    std::vector<int32_t> cav;  // sorted
    Vec3 pos;                  // its vertex's max-min position
    double q;                  // the worst cone tet there
  };
  std::vector<CavityFace> faces;
  std::vector<Tet> cone;
  auto make_cone = [&](const std::vector<int32_t>& cav) {
    CavityBoundary(m, cav, &faces);
    cone.clear();
    for (const CavityFace& f : faces) cone.push_back(Cone(m, f, nv));
  };
  auto worst_at = [&](const Vec3& p) {
    MoveTrial(ctx, m, p);
    double q = 2e300;
    for (const Tet& x : cone) q = std::min(q, topology::NewTetQuality(m.points(), x, m.measure()));
    return q;
  };
  auto place = [&](const Vec3& from, Vec3* pos) {
    MoveTrial(ctx, m, from);
    *pos = from;
    return topology::MaxMinVertexPosition(m.points(), nv, cone.data(), int(cone.size()),
                                          m.measure(), pos, 60);
  };
  double best_q = ctx.bound;
  std::vector<int32_t> best_cav;
  Vec3 best_pos = start;
  std::vector<Node> level(1);
  level[0].cav = {t};
  make_cone(level[0].cav);
  level[0].q = place(start, &level[0].pos);
  std::set<std::vector<int32_t>> seen;
  std::vector<std::pair<double, Node>> children;
  for (int size = 1; size <= kMaxCavityTets && !level.empty(); ++size) {
    for (const Node& n : level) {
      if (!(n.q > best_q)) continue;
      CavityBoundary(m, n.cav, &faces);
      if (ConeIsSound(m, n.cav, faces, nullptr, false)) best_q = n.q, best_cav = n.cav, best_pos = n.pos;
    }
    if (size == kMaxCavityTets) break;
    children.clear();
    for (const Node& n : level)
      for (int32_t x : n.cav)
        for (int f = 0; f < 4; ++f) {
          const int32_t y = m.neighbor(x, f);
          if (y == kNoTet || m.label(y) != label || std::binary_search(n.cav.begin(), n.cav.end(), y))
            continue;
          Node child;
          child.cav = n.cav;
          child.cav.insert(std::upper_bound(child.cav.begin(), child.cav.end(), y), y);
          if (!seen.insert(child.cav).second) continue;
          make_cone(child.cav);
          child.pos = n.pos;
          children.emplace_back(worst_at(n.pos), std::move(child));
        }
    const size_t keep = std::min(children.size(), size_t(kBeam));
    std::partial_sort(children.begin(), children.begin() + keep, children.end(),
                      [](const auto& x, const auto& y) { return x.first > y.first; });
    level.clear();
    for (size_t i = 0; i < keep; ++i) {
      Node& n = children[i].second;
      make_cone(n.cav);
      const Vec3 from = n.pos;
      n.q = place(from, &n.pos);
      if (n.q == kRefused) n.q = place(start, &n.pos);  // its parent's position is outside it
      if (n.q != kRefused) level.push_back(std::move(n));
    }
  }
  EndTrial(ctx, m);
  if (best_cav.empty()) return false;
  make_cone(best_cav);
  c->old_tets = best_cav;
  c->new_tets = cone;
  c->new_labels.assign(cone.size(), label);
  c->SetInsertion(VertexOp::kCavityInsertion, best_q, nv, best_pos, VertexClass::kInterior, -1);
  return true;
}

// The per-label volume change of replacing c's old tets by its new ones (the trial vertex where
// it is) into *delta; false when the budget does not allow it.
bool VolumeChange(const VertexOpContext& ctx, const MutableMesh& m, const VertexCandidate& c,
                  std::vector<std::pair<int32_t, double>>* delta) {
  delta->clear();
  auto add = [&](int32_t label, double dv) {
    for (auto& [l, x] : *delta)
      if (l == label) {
        x += dv;
        return;
      }
    delta->push_back({label, dv});
  };
  const std::vector<Vec3>& p = m.points();
  auto volume = [&](const Tet& t) { return SignedVolume(p[t[0]], p[t[1]], p[t[2]], p[t[3]]); };
  for (int32_t t : c.old_tets) add(m.label(t), -volume(m.tet(t)));
  for (size_t k = 0; k < c.new_tets.size(); ++k) add(c.new_labels[k], volume(c.new_tets[k]));
  if (ctx.flips->budget == nullptr) return true;
  for (auto [l, dv] : *delta)
    if (!ctx.flips->budget->Allows(l, dv)) return false;
  return true;
}

// A new surface vertex of the split of ring's edge placed on the input patch rather than on the
// edge: where the patch is curved or creased between the edge's ends (a material sheet one tet
// thick bends over it), a point off the edge opens the wedge the edge's faces make. A compass
// search (CompassSearch), every trial point projected onto the patch, from `start` (on
// the edge). A point is wanted only where the budget allows the volume change and the new
// interface edges' midpoints and triangles' centroids stay within the interface bound of the
// patch. Returns the objective at *pos (kRefused: none), its volume change in *delta.
double PlaceOnPatch(const VertexOpContext& ctx, MutableMesh& m, const topology::EdgeRing& ring,
                    const VertexCandidate& c, int32_t patch, int32_t hint, double sin_floor,
                    double keep, const Vec3& start, Vec3* pos,
                    std::vector<std::pair<int32_t, double>>* delta) {
  // The vertices the new vertex joins on the interface: the edge's ends and the third vertices
  // of the interface faces around it.
  std::vector<int32_t> joined = {ring.a, ring.b};
  if (!ring.closed) joined.push_back(ring.verts[0]), joined.push_back(ring.verts[ring.nt]);
  for (int s = 0; s + (ring.closed ? 0 : 1) < ring.nt; ++s)
    if (m.label(ring.tets[s]) != m.label(ring.tets[(s + 1) % ring.nt])) joined.push_back(ring.verts[s + 1]);
  const int nj = int(joined.size());
  std::vector<std::pair<int32_t, double>> dv;
  auto score = [&](const Vec3& q) {
    MoveTrial(ctx, m, q);
    const double f = Objective(m.points(), c.new_tets, sin_floor, keep);
    if (f == kRefused || !VolumeChange(ctx, m, c, &dv)) return kRefused;
    const std::vector<Vec3>& p = m.points();
    int32_t h = hint;
    for (int i = 0; i < nj; ++i)
      if (!ctx.patches.near(patch, 0.5 * (q + p[joined[i]]), &h)) return kRefused;
    // The new triangles (q, a or b, third vertex).
    for (int i = 2; i < nj; ++i)
      for (int e = 0; e < 2; ++e)
        if (!ctx.patches.near(patch, (q + p[joined[e]] + p[joined[i]]) / 3.0, &h)) return kRefused;
    return f;
  };
  const double scale = (m.points()[ring.b] - m.points()[ring.a]).norm();
  Vec3 p = ctx.patches.closest(patch, start, &hint);
  double best = score(p);
  if (best == kRefused) return kRefused;
  *delta = dv;
  p = CompassSearch(
      p, &best, scale,
      [&](const Vec3& x, Vec3* at) {
        int32_t th = hint;
        *at = ctx.patches.closest(patch, x, &th);
        return score(*at);
      },
      [&] { *delta = dv; });
  MoveTrial(ctx, m, p);
  *pos = p;
  return best;
}

// The split of ring's edge judged by T_f (floor sin_floor), every new tet keeping T >= t's
// (EvalWedgeDivision).
bool FlooredSplit(const VertexOpContext& ctx, MutableMesh& m, int32_t t,
                  const topology::EdgeRing& ring, double sin_floor, double margin,
                  VertexCandidate* c) {
  const double q0 = m.quality(t);
  double plain0, floored0;
  if (!Measures(m.points(), m.tet(t), sin_floor, &plain0, &floored0)) return false;
  VertexOpContext any = ctx;
  any.bound = kRefused;  // the split's structure (its tets, class, parent); placed again below
  if (!EvalEdgeSplit(any, m, ring, c)) return false;
  const Vec3 pa = m.points()[ring.a], pb = m.points()[ring.b];
  const int32_t nv = BeginTrial(ctx, m, 0.5 * (pa + pb));
  if (nv != c->vertex) {
    EndTrial(ctx, m);
    return false;
  }
  double best = kRefused;
  Vec3 best_pos = c->point;
  if (c->cls == VertexClass::kInterior) {
    const double scale = (pb - pa).norm();
    for (const Vec3& s : {Vec3(0.5 * (pa + pb)), c->point}) {
      Vec3 pos = s;
      const double q = PlaceByObjective(ctx, m, c->new_tets, sin_floor, q0, s, scale, &pos);
      if (q > best) best = q, best_pos = pos;
    }
  } else {
    // On an interface or curve the vertex stays on the segment (no label's volume changes).
    for (int i = 1; i < 20; ++i) {
      const Vec3 s = pa + (0.05 * i) * (pb - pa);
      MoveTrial(ctx, m, s);
      const double q = Objective(m.points(), c->new_tets, sin_floor, q0);
      if (q > best) best = q, best_pos = s;
    }
    // A surface vertex may also leave the edge for the input patch.
    int32_t hint = c->patch_hint;
    const int32_t patch = c->cls != VertexClass::kSurface ? -1
                          : c->parent < 0                 ? c->patch
                          : ctx.patches.of_vertex         ? ctx.patches.of_vertex(c->parent, &hint)
                                                          : -1;
    if (patch >= 0 && hint >= 0 && ctx.patches.closest && ctx.patches.near && best != kRefused) {
      Vec3 pos = best_pos;
      std::vector<std::pair<int32_t, double>> delta;
      const double q = PlaceOnPatch(ctx, m, ring, *c, patch, hint, sin_floor, q0, best_pos, &pos, &delta);
      if (q > best) best = q, best_pos = pos, c->volume_delta = std::move(delta);
    }
  }
  // The plain measure of the new tets at the chosen point (what the step ranks by).
  MoveTrial(ctx, m, best_pos);
  double worst_plain = 2e300;
  for (const Tet& nt : c->new_tets)
    worst_plain = std::min(worst_plain, topology::NewTetQuality(m.points(), nt, m.measure()));
  EndTrial(ctx, m);
  if (!(best > floored0 + margin) || !(worst_plain >= q0 - kKeepTolerance)) return false;
  c->min_q = worst_plain;
  c->point = best_pos;
  return true;
}

}  // namespace

bool EvalWedgeDivision(const VertexOpContext& ctx, MutableMesh& m, int32_t t, double margin,
                       VertexCandidate* c) {
  if (!ctx.allow_insertion) return false;
  const Tet tv = m.tet(t);
  const std::vector<Vec3>& p = m.points();
  const std::array<double, 6> angle = DihedralAngles(p[tv[0]], p[tv[1]], p[tv[2]], p[tv[3]]);
  const int k_max = int(std::max_element(angle.begin(), angle.end()) - angle.begin());
  const double theta_min = *std::min_element(angle.begin(), angle.end());
  const double q0 = m.quality(t);
  // The split of the edge opposite the largest angle.
  topology::EdgeRing ring;
  const int k_opp = 5 - k_max;  // kTetEdges pairs edge k with edge 5 - k, its opposite
  const bool have_ring = topology::WalkEdgeRing(m, t, kTetEdges[k_opp][0], kTetEdges[k_opp][1], &ring);
  // Where the tet's measure is its smallest angle's term, what lowers its largest angle or
  // raises its Q does not show in it: the split is judged by T_f with that angle as the
  // smallest-angle target, every new tet keeping T >= the tet's (no angle becomes smaller).
  const bool min_binds = theta_min < std::asin(kSinTargetMin) &&
                         std::sin(theta_min) / kSinTargetMin <= q0 * (1 + 1e-9);
  if (min_binds && have_ring && FlooredSplit(ctx, m, t, ring, std::sin(theta_min), margin, c))
    return true;
  // A smallest angle that is a wedge of the tet's own bounds it whatever is done, and a cavity
  // would divide it too (its faces are on the cavity's boundary).
  if (min_binds && SmallestOwnWedge(m, t, angle) <= theta_min) return false;
  // Otherwise the plain targets measure judges, as everywhere in the step (ctx.bound = the
  // tet's measure + margin).
  bool found = false;
  VertexCandidate scratch;
  if (have_ring && EvalEdgeSplit(ctx, m, ring, &scratch)) {
    std::swap(*c, scratch);
    found = true;
  }
  VertexOpContext wider = ctx;
  if (found) wider.bound = std::max(ctx.bound, c->min_q);
  if (BestCavity(wider, m, t, &scratch)) {
    std::swap(*c, scratch);
    found = true;
  }
  return found;
}

}  // namespace tetflow::refinement

namespace tetflow {

double SmallestMaterialWedge(const SegmentedMesh& mesh, const TetNeighbors& nb, double below) {
  const std::vector<Vec3>& p = mesh.points;
  const double below_rad = below * M_PI / 180.0;
  // The dihedral angle of tet t at its edge (a, b): between c - a and d - a, both made
  // perpendicular to the edge (atan2 of their cross and dot products).
  auto angle_at = [&](int32_t t, int32_t a, int32_t b) {
    int32_t cd[2], n = 0;
    for (int32_t x : mesh.tets[t])
      if (x != a && x != b) cd[n++] = x;
    const Vec3 e = (p[b] - p[a]).normalized();
    Vec3 u = p[cd[0]] - p[a], w = p[cd[1]] - p[a];
    u -= u.dot(e) * e, w -= w.dot(e) * e;
    return std::atan2(u.cross(w).norm(), u.dot(w));
  };
  auto local = [](const Tet& v, int32_t x) {
    for (int i = 0; i < 4; ++i)
      if (v[i] == x) return i;
    return -1;
  };
  // Label l's angle sum at edge (a, b) of tet t: the ring walked both ways within the label.
  auto wedge = [&](int32_t t, int32_t a, int32_t b) {
    const Tet& v = mesh.tets[t];
    int32_t others[2], n = 0;
    for (int32_t x : v)
      if (x != a && x != b) others[n++] = x;
    double sum = angle_at(t, a, b);
    for (int dir = 0; dir < 2; ++dir) {
      // Leaving cur across the face opposite exit_opp (it holds a, b and keep) into u, whose
      // fourth vertex z is then left behind across the face opposite keep.
      int32_t cur = t, exit_opp = others[dir], keep = others[1 - dir];
      for (int steps = 0; steps < 64; ++steps) {
        const int32_t u = nb[cur][local(mesh.tets[cur], exit_opp)];
        if (u == kNoTet || mesh.labels[u] != mesh.labels[t]) break;
        if (u == t) return 2 * M_PI;  // the whole ring is the label's
        sum += angle_at(u, a, b);
        int32_t z = -1;
        for (int32_t x : mesh.tets[u])
          if (x != a && x != b && x != keep) z = x;
        exit_opp = keep, keep = z, cur = u;
      }
    }
    return sum;
  };
  double smallest = M_PI;
  const int64_t n = int64_t(mesh.tets.size());
#pragma omp parallel for schedule(static) reduction(min : smallest)
  for (int64_t t = 0; t < n; ++t) {
    const Tet& v = mesh.tets[t];
    if (!(DihedralMinMax(p[v[0]], p[v[1]], p[v[2]], p[v[3]]).min < below_rad)) continue;
    const auto ang = DihedralAngles(p[v[0]], p[v[1]], p[v[2]], p[v[3]]);
    for (int k = 0; k < 6; ++k)
      if (ang[k] < below_rad) smallest = std::min(smallest, wedge(int32_t(t), v[kTetEdges[k][0]], v[kTetEdges[k][1]]));
  }
  return std::min(180.0, smallest * 180.0 / M_PI);
}

}  // namespace tetflow
