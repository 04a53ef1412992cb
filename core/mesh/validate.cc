#include "core/mesh/validate.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_format.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/cancellable_setup.h"
#include "core/mesh/orientation.h"

namespace tetflow {
namespace {

std::string At(const TetLocator& where, size_t t) {
  std::string w = where ? where(t) : std::string();
  return w.empty() ? absl::StrCat("tet ", t + 1) : absl::StrCat("tet ", t + 1, " (", w, ")");
}

// Positive, consistently oriented tets can still overlap: the tets around an interior vertex
// (one on no exterior face) then cover its neighbourhood more than once, e.g. a star wound
// twice. Their solid angles at it (Van Oosterom & Strackee: tan(omega / 2) = |det(u, v, w)| /
// (|u||v||w| + (u.v)|w| + (u.w)|v| + (v.w)|u|)) sum to 4 pi times that covering degree, exactly
// but for rounding: more than a quarter off is refused.
absl::Status CheckCovering(const SegmentedMesh& mesh, const TetNeighbors& nb) {
  const int64_t nv = static_cast<int64_t>(mesh.points.size());
  const int64_t nt = static_cast<int64_t>(mesh.tets.size());
  std::vector<char> on_boundary(nv, 0), used(nv, 0);
  for (int64_t t = 0; t < nt; ++t)
    for (int f = 0; f < 4; ++f) {
      used[mesh.tets[t][f]] = 1;
      if (nb[t][f] == kNoTet)
        for (int k : kTetFaces[f]) on_boundary[mesh.tets[t][k]] = 1;
    }
  std::vector<double> angle(nv, 0.0);
#pragma omp parallel for schedule(static)
  for (int64_t t = 0; t < nt; ++t) {
    const Tet& q = mesh.tets[t];
    for (int i = 0; i < 4; ++i) {
      if (on_boundary[q[i]]) continue;
      const Vec3& a = mesh.points[q[i]];
      const Vec3 u = mesh.points[q[(i + 1) % 4]] - a, v = mesh.points[q[(i + 2) % 4]] - a,
                 w = mesh.points[q[(i + 3) % 4]] - a;
      const double lu = u.norm(), lv = v.norm(), lw = w.norm();
      const double num = std::abs(u.dot(v.cross(w)));
      const double den = lu * lv * lw + u.dot(v) * lw + u.dot(w) * lv + v.dot(w) * lu;
      const double omega = 2.0 * std::atan2(num, den);
#pragma omp atomic
      angle[q[i]] += omega;
    }
  }
  for (int64_t v = 0; v < nv; ++v) {
    if (!used[v] || on_boundary[v]) continue;
    const double cover = angle[v] / (4.0 * M_PI);
    if (std::abs(cover - 1.0) > 0.25)
      return absl::InvalidArgumentError(absl::StrFormat(
          "vertex %d: the tets around it cover its neighbourhood %.2f times (their solid angles "
          "sum to %.2f pi, 4 pi for a mesh that does not overlap itself): the mesh is tangled "
          "without any inverted tet (a star wound around more than once), which moving vertices "
          "one at a time does not repair",
          v + 1, cover, angle[v] / M_PI));
  }
  return absl::OkStatus();
}

// Whether edge (a, b) crosses triangle (p, q, r) properly: a and b strictly on opposite sides
// of its plane, each farther from it than `depth`, and the edge's line strictly inside the
// triangle (the three orientations of (a, b) with its edges certain and equal). Touching,
// coplanar and uncertain configurations are not crossings.
bool EdgeCrossesTriangle(const Vec3& a, const Vec3& b, const Vec3& p, const Vec3& q, const Vec3& r,
                         double depth) {
  const int sa = CertainOrientation(p, q, r, a), sb = CertainOrientation(p, q, r, b);
  if (sa == 0 || sb == 0 || sa == sb) return false;
  const int s1 = CertainOrientation(a, b, p, q), s2 = CertainOrientation(a, b, q, r),
            s3 = CertainOrientation(a, b, r, p);
  if (s1 == 0 || s1 != s2 || s2 != s3) return false;
  const double area2 = (q - p).cross(r - p).norm();
  return std::abs(Orient3d(p, q, r, a)) > depth * area2 && std::abs(Orient3d(p, q, r, b)) > depth * area2;
}

// Positive, consistently oriented tets whose interior stars each cover their neighbourhood once
// are locally injective; such a mesh overlaps itself only where its exterior boundary crosses
// itself (two components that overlap, a part folded through another without inverting a tet).
// Boundary triangles are bucketed in a uniform grid (cell: 2 mean boundary edge lengths) and
// the pairs that share no vertex are tested edge against triangle, counting only proper
// crossings deeper than 1e-6 of the longer triangle's longest edge: glued components (duplicate
// vertices on a shared face) and rounding-level contacts are not overlaps. A component wholly
// inside another (no crossing) is CheckNestedComponents' case.
absl::Status CheckBoundaryCrossing(const SegmentedMesh& mesh, const TetNeighbors& nb,
                                   const TetLocator& where) {
  struct BoundaryTri {
    std::array<int32_t, 3> v;
    int32_t tet;
    Vec3 lo, hi;
  };
  std::vector<BoundaryTri> tris;
  double edge_sum = 0;
  for (size_t t = 0; t < mesh.tets.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      if (nb[t][f] != kNoTet) continue;
      BoundaryTri b;
      for (int k = 0; k < 3; ++k) b.v[k] = mesh.tets[t][kTetFaces[f][k]];
      b.tet = int32_t(t);
      b.lo = b.hi = mesh.points[b.v[0]];
      for (int k = 0; k < 3; ++k) {
        const Vec3& x = mesh.points[b.v[k]];
        b.lo = b.lo.cwiseMin(x), b.hi = b.hi.cwiseMax(x);
        edge_sum += (mesh.points[b.v[(k + 1) % 3]] - x).norm();
      }
      tris.push_back(b);
    }
  if (tris.size() < 2) return absl::OkStatus();
  Vec3 lo = tris[0].lo, hi = tris[0].hi;
  for (const auto& b : tris) lo = lo.cwiseMin(b.lo), hi = hi.cwiseMax(b.hi);
  double cell = 2.0 * edge_sum / (3.0 * double(tris.size()));
  const double extent = (hi - lo).maxCoeff();
  if (!(extent > 0)) return absl::OkStatus();
  cell = std::max(cell, extent / double(1 << 20));
  std::vector<std::pair<int64_t, int32_t>> keys;  // (cell, triangle)
  std::array<int64_t, 3> dims{};
  auto index = [&](const Vec3& x, int a) {
    return std::clamp<int64_t>(int64_t((x[a] - lo[a]) / cell), 0, dims[a] - 1);
  };
  for (;;) {
    for (int a = 0; a < 3; ++a) dims[a] = int64_t((hi[a] - lo[a]) / cell) + 1;
    keys.clear();
    bool too_many = false;
    for (size_t i = 0; i < tris.size() && !too_many; ++i) {
      const auto& b = tris[i];
      int64_t cells = 1;
      for (int a = 0; a < 3; ++a) cells *= index(b.hi, a) - index(b.lo, a) + 1;
      if (int64_t(keys.size()) + cells > 64 * int64_t(tris.size())) {
        too_many = true;
        break;
      }
      for (int64_t x = index(b.lo, 0); x <= index(b.hi, 0); ++x)
        for (int64_t y = index(b.lo, 1); y <= index(b.hi, 1); ++y)
          for (int64_t z = index(b.lo, 2); z <= index(b.hi, 2); ++z)
            keys.push_back({(x * dims[1] + y) * dims[2] + z, int32_t(i)});
    }
    if (!too_many) break;
    cell *= 2;  // a few very large triangles: coarser cells
  }
  std::sort(keys.begin(), keys.end());
  int64_t crossings = 0;
  std::pair<int32_t, int32_t> first{-1, -1};
  // Pairs looked at, bounded: triangles of very different sizes can crowd one cell (a hostile
  // file); past the budget the rest is not checked (the mesh is accepted as far as seen).
  const int64_t budget = 64 * int64_t(tris.size()) + 10'000'000;
  int64_t looked = 0;
  for (size_t g = 0; g < keys.size() && looked <= budget;) {
    size_t e = g;
    while (e < keys.size() && keys[e].first == keys[g].first) ++e;
    for (size_t i = g; i < e && looked <= budget; ++i)
      for (size_t j = i + 1; j < e && ++looked <= budget; ++j) {
        const BoundaryTri &s = tris[keys[i].second], &u = tris[keys[j].second];
        if ((s.lo.array() > u.hi.array()).any() || (u.lo.array() > s.hi.array()).any()) continue;
        // Each pair once: in the cell of the lower corner of the boxes' overlap.
        const Vec3 corner = s.lo.cwiseMax(u.lo);
        if ((index(corner, 0) * dims[1] + index(corner, 1)) * dims[2] + index(corner, 2) != keys[g].first)
          continue;
        bool shared = false;
        for (int32_t a : s.v)
          for (int32_t b : u.v) shared |= a == b;
        if (shared) continue;
        double longest = 0;
        for (const BoundaryTri* w : {&s, &u})
          for (int k = 0; k < 3; ++k)
            longest = std::max(longest, (mesh.points[w->v[k]] - mesh.points[w->v[(k + 1) % 3]]).norm());
        const double depth = 1e-6 * longest;
        bool cross = false;
        for (int k = 0; k < 3 && !cross; ++k) {
          const auto& P = mesh.points;
          cross = EdgeCrossesTriangle(P[s.v[k]], P[s.v[(k + 1) % 3]], P[u.v[0]], P[u.v[1]], P[u.v[2]], depth) ||
                  EdgeCrossesTriangle(P[u.v[k]], P[u.v[(k + 1) % 3]], P[s.v[0]], P[s.v[1]], P[s.v[2]], depth);
        }
        if (!cross) continue;
        ++crossings;
        std::pair<int32_t, int32_t> pair{std::min(s.tet, u.tet), std::max(s.tet, u.tet)};
        if (first.first < 0 || pair < first) first = pair;
      }
    g = e;
  }
  if (crossings == 0) return absl::OkStatus();
  auto face = [&](int32_t t) {
    return absl::StrFormat("%s label %d", At(where, size_t(t)), mesh.labels[t]);
  };
  return absl::InvalidArgumentError(absl::StrFormat(
      "the mesh overlaps itself: its exterior boundary crosses itself (%d pairs of boundary "
      "faces cross; the first: a face of %s and one of %s), though no tet is inverted: two "
      "parts of the mesh (overlapping components, or a part folded through another) occupy the "
      "same space, which moving vertices does not repair",
      crossings, face(first.first), face(first.second)));
}

// Components that overlap without their boundaries crossing: one wholly inside another. Per
// face-connected component, a point strictly inside it (its first tet's centroid) and the box
// of its boundary; a component whose point lies in another's box gets that one's winding
// number (the sum of the signed solid angles of its outward boundary faces, Van Oosterom &
// Strackee, over 4 pi: 1 inside, 0 outside, also in a cavity of it; a tet's centroid is off
// every other component's boundary unless the two overlap). The work is bounded
// (kWindingBudget solid angles in all): past it the remaining pairs are not checked (thousands
// of inclusions meshed apart in one matrix would reach it).
absl::Status CheckNestedComponents(const SegmentedMesh& mesh, const TetNeighbors& nb,
                                   const TetLocator& where) {
  constexpr int64_t kWindingBudget = 20'000'000;
  const int32_t nt = int32_t(mesh.tets.size());
  std::vector<int32_t> comp(nt, -1);
  std::vector<int32_t> first_tet;
  std::vector<int32_t> stack;
  for (int32_t t0 = 0; t0 < nt; ++t0) {
    if (comp[t0] >= 0) continue;
    const int32_t c = int32_t(first_tet.size());
    first_tet.push_back(t0);
    comp[t0] = c;
    stack.assign(1, t0);
    while (!stack.empty()) {
      const int32_t t = stack.back();
      stack.pop_back();
      for (int32_t u : nb[t])
        if (u != kNoTet && comp[u] < 0) comp[u] = c, stack.push_back(u);
    }
  }
  const size_t nc = first_tet.size();
  if (nc < 2) return absl::OkStatus();
  std::vector<std::vector<std::array<int32_t, 3>>> faces(nc);
  std::vector<Vec3> lo(nc, Vec3::Constant(std::numeric_limits<double>::infinity())),
      hi(nc, Vec3::Constant(-std::numeric_limits<double>::infinity()));
  for (int32_t t = 0; t < nt; ++t)
    for (int f = 0; f < 4; ++f) {
      if (nb[t][f] != kNoTet) continue;
      std::array<int32_t, 3> v;
      for (int k = 0; k < 3; ++k) {
        v[k] = mesh.tets[t][kTetFaces[f][k]];
        lo[comp[t]] = lo[comp[t]].cwiseMin(mesh.points[v[k]]);
        hi[comp[t]] = hi[comp[t]].cwiseMax(mesh.points[v[k]]);
      }
      faces[comp[t]].push_back(v);
    }
  int64_t work = 0;
  for (size_t a = 0; a < nc; ++a) {
    const Tet& q = mesh.tets[first_tet[a]];
    const Vec3 x = 0.25 * (mesh.points[q[0]] + mesh.points[q[1]] + mesh.points[q[2]] + mesh.points[q[3]]);
    for (size_t b = 0; b < nc; ++b) {
      if (b == a || (x.array() < lo[b].array()).any() || (x.array() > hi[b].array()).any()) continue;
      work += int64_t(faces[b].size());
      if (work > kWindingBudget) return absl::OkStatus();
      double omega = 0;
      for (const auto& f : faces[b]) {
        const Vec3 u = mesh.points[f[0]] - x, v = mesh.points[f[1]] - x, w = mesh.points[f[2]] - x;
        const double lu = u.norm(), lv = v.norm(), lw = w.norm();
        omega += 2.0 * std::atan2(u.dot(v.cross(w)), lu * lv * lw + u.dot(v) * lw + u.dot(w) * lv + v.dot(w) * lu);
      }
      const double winding = omega / (4.0 * M_PI);
      if (std::abs(winding) > 0.5)
        return absl::InvalidArgumentError(absl::StrFormat(
            "the mesh overlaps itself: the part of %s (label %d; %d boundary faces) lies inside "
            "the part of %s (label %d), their boundaries apart, though no tet is inverted: two "
            "parts of the mesh occupy the same space, which moving vertices does not repair",
            At(where, size_t(first_tet[a])), mesh.labels[first_tet[a]], faces[a].size(),
            At(where, size_t(first_tet[b])), mesh.labels[first_tet[b]]));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateAndOrient(SegmentedMesh& mesh, const ValidateOptions& options,
                               const TetLocator& where, ValidateReport* report,
                               TetNeighbors* neighbors) {
  ValidateReport local;
  ValidateReport& r = report ? *report : local;
  r = {};
  const int64_t nv = static_cast<int64_t>(mesh.points.size());
  for (int64_t i = 0; i < nv; ++i) {
    const Vec3& p = mesh.points[i];
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.z()))
      return absl::InvalidArgumentError(absl::StrFormat(
          "vertex %d has a non-finite coordinate (%g %g %g)", i + 1, p.x(), p.y(), p.z()));
  }
  if (mesh.labels.size() != mesh.tets.size())
    return absl::InvalidArgumentError(absl::StrFormat(
        "%d tets but %d labels", mesh.tets.size(), mesh.labels.size()));
  // Per tet, in parallel; the first bad tet in file order is then described (the tets are
  // independent, so which tets were reoriented before it does not matter: the mesh is
  // rejected).
  auto tet_problem = [&](size_t t) -> std::string {
    const Tet& tet = mesh.tets[t];
    for (int i = 0; i < 4; ++i) {
      if (tet[i] < 0 || tet[i] >= nv)
        return absl::StrFormat("%s: vertex index %d is out of range 1..%d", At(where, t),
                               int64_t{tet[i]} + 1, nv);
      for (int j = 0; j < i; ++j)
        if (tet[i] == tet[j])
          return absl::StrFormat("%s: vertex %d appears twice", At(where, t), tet[i] + 1);
    }
    if (mesh.labels[t] < 1)
      return absl::StrFormat("%s: label %d; tet labels must be >= 1 (0 means the exterior)",
                             At(where, t), mesh.labels[t]);
    return absl::StrFormat(
        "%s: zero volume (vertices %d %d %d %d are coplanar to within rounding); "
        "accept such tets with the allow-degenerate option",
        At(where, t), tet[0] + 1, tet[1] + 1, tet[2] + 1, tet[3] + 1);
  };
  const int64_t nt = static_cast<int64_t>(mesh.tets.size());
  int64_t first_bad = nt;
#pragma omp parallel for schedule(static) reduction(min : first_bad)
  for (int64_t t = 0; t < nt; ++t) {
    const Tet& tet = mesh.tets[t];
    bool ok = mesh.labels[t] >= 1;
    for (int i = 0; i < 4; ++i) {
      ok &= tet[i] >= 0 && tet[i] < nv;
      for (int j = 0; j < i; ++j) ok &= tet[i] != tet[j];
    }
    if (!ok) first_bad = std::min(first_bad, t);
  }
  if (first_bad < nt)
    return absl::InvalidArgumentError(tet_problem(static_cast<size_t>(first_bad)));
  for (size_t i = 0; i < mesh.triangles.size(); ++i)
    for (int32_t v : mesh.triangles[i])
      if (v < 0 || v >= nv)
        return absl::InvalidArgumentError(absl::StrFormat(
            "triangle %d: vertex index %d is out of range 1..%d", i + 1, int64_t{v} + 1, nv));
  // Face matching on the file's vertex order (it does not depend on orientation): a face shared
  // by 3+ tets or a duplicate tet is a mesh no step can work on, refused here with the tets.
  FaceMatchError fe;
  auto nb = BuildTetNeighbors(mesh, &fe, options.cancelled);
  if (absl::IsCancelled(nb.status())) return nb.status();
  if (!nb.ok()) {
    std::string msg(nb.status().message());
    if (!fe.tets.empty() && where) {
      std::vector<std::string> parts;
      for (int32_t t : fe.tets) parts.push_back(At(where, t));
      msg += absl::StrCat("; ", absl::StrJoin(parts, ", "));
    }
    return absl::InvalidArgumentError(
        absl::StrCat(msg, " (the mesh is not conforming: every face must bound at most two tets)"));
  }
  size_t flipped = 0;
  if (absl::Status s = OrientConsistently(mesh, *nb, &flipped, where); !s.ok()) return s;
  r.reoriented = flipped;
  const TangleReport tangle = FindTangle(mesh, *nb);
  if (tangle.degenerate > 0 && !options.allow_degenerate && !options.allow_tangled) {
    for (int64_t t = 0; t < nt; ++t) {
      const Tet& tet = mesh.tets[t];
      if (CertainOrientation(mesh.points[tet[0]], mesh.points[tet[1]], mesh.points[tet[2]],
                             mesh.points[tet[3]]) == 0)
        return absl::InvalidArgumentError(tet_problem(static_cast<size_t>(t)));
    }
  }
  if (tangle.inverted > 0 && !options.allow_tangled)
    return absl::InvalidArgumentError(DescribeTangle(mesh, tangle, where));
  if (tangle.inverted == 0 && tangle.degenerate == 0)
    if (absl::Status s = CheckCovering(mesh, *nb); !s.ok()) return s;
  if (tangle.inverted == 0 && tangle.degenerate == 0)
    if (absl::Status s = CheckBoundaryCrossing(mesh, *nb, where); !s.ok()) return s;
  if (tangle.inverted == 0 && tangle.degenerate == 0)
    if (absl::Status s = CheckNestedComponents(mesh, *nb, where); !s.ok()) return s;
  r.degenerate = static_cast<size_t>(tangle.degenerate);
  r.inverted = static_cast<size_t>(tangle.inverted);
  r.folded_faces = static_cast<size_t>(tangle.folded_faces);
  if (neighbors) *neighbors = *std::move(nb);
  return absl::OkStatus();
}

namespace {

// Whether face (a, b, c) of one tet and face (d, e, f) of its neighbour (the same three
// vertices) are listed in the same cyclic order, i.e. the two tets induce the same
// orientation on it (an inconsistent pair).
bool SameCyclicOrder(const std::array<int32_t, 3>& x, const std::array<int32_t, 3>& y) {
  for (int k = 0; k < 3; ++k)
    if (y[k] == x[0]) return y[(k + 1) % 3] == x[1];
  return false;
}

std::array<int32_t, 3> FaceOf(const Tet& t, int f) {
  return {t[kTetFaces[f][0]], t[kTetFaces[f][1]], t[kTetFaces[f][2]]};
}

int FaceIndexOf(const TetNeighbors& nb, int32_t u, int32_t t) {
  for (int g = 0; g < 4; ++g)
    if (nb[u][g] == t) return g;
  return -1;
}

}  // namespace

absl::Status OrientConsistently(SegmentedMesh& mesh, TetNeighbors& nb, size_t* flipped,
                                const TetLocator& where) {
  const int32_t nt = static_cast<int32_t>(mesh.tets.size());
  // flip[t]: 0/1 relative to the component's root; -1 not reached yet.
  std::vector<int8_t> flip(nt, -1);
  std::vector<int32_t> component(nt, -1), queue;
  std::vector<double> component_volume;  // signed 6V with the flips relative to the root
  queue.reserve(1024);
  for (int32_t root = 0; root < nt; ++root) {
    if (flip[root] >= 0) continue;
    const int32_t c = static_cast<int32_t>(component_volume.size());
    component_volume.push_back(0);
    flip[root] = 0;
    component[root] = c;
    queue.assign(1, root);
    for (size_t head = 0; head < queue.size(); ++head) {
      const int32_t t = queue[head];
      const Tet& tt = mesh.tets[t];
      const double v6 = Orient3d(mesh.points[tt[0]], mesh.points[tt[1]], mesh.points[tt[2]],
                                 mesh.points[tt[3]]);
      component_volume[c] += flip[t] ? -v6 : v6;
      for (int f = 0; f < 4; ++f) {
        const int32_t u = nb[t][f];
        if (u == kNoTet) continue;
        const int g = FaceIndexOf(nb, u, t);
        if (g < 0) continue;  // BuildTetNeighbors' adjacency is symmetric; never taken
        const int8_t want =
            flip[t] ^ int8_t(SameCyclicOrder(FaceOf(tt, f), FaceOf(mesh.tets[u], g)));
        if (flip[u] < 0) {
          flip[u] = want;
          component[u] = c;
          queue.push_back(u);
        } else if (flip[u] != want) {
          const std::array<int32_t, 3> face = FaceOf(tt, f);
          auto name = [&](int32_t x) {
            std::string w = where ? where(size_t(x)) : std::string();
            return w.empty() ? absl::StrCat("tet ", x + 1) : absl::StrCat("tet ", x + 1, " (", w, ")");
          };
          return absl::InvalidArgumentError(absl::StrFormat(
              "%s and %s across face (%d %d %d) cannot be oriented consistently with the tets "
              "around them: the mesh's connectivity is not orientable, so no placement of its "
              "vertices is free of overlaps",
              name(t), name(u), face[0] + 1, face[1] + 1, face[2] + 1));
        }
      }
    }
  }
  size_t n = 0;
  for (int32_t t = 0; t < nt; ++t) {
    const bool f = (flip[t] != 0) != (component_volume[component[t]] < 0);
    if (!f) continue;
    std::swap(mesh.tets[t][2], mesh.tets[t][3]);
    std::swap(nb[t][2], nb[t][3]);
    ++n;
  }
  if (flipped) *flipped = n;
  return absl::OkStatus();
}

TangleReport CountInverted(const SegmentedMesh& mesh, size_t max_listed) {
  TangleReport r;
  const int64_t nt = static_cast<int64_t>(mesh.tets.size());
  int64_t inverted = 0, degenerate = 0;
#pragma omp parallel for schedule(static) reduction(+ : inverted, degenerate)
  for (int64_t t = 0; t < nt; ++t) {
    const Tet& tet = mesh.tets[t];
    const int s = CertainOrientation(mesh.points[tet[0]], mesh.points[tet[1]],
                                     mesh.points[tet[2]], mesh.points[tet[3]]);
    inverted += s < 0;
    degenerate += s == 0;
  }
  r.inverted = inverted;
  r.degenerate = degenerate;
  for (int64_t t = 0; t < nt && inverted > 0 && r.first_inverted.size() < max_listed; ++t) {
    const Tet& tet = mesh.tets[t];
    if (CertainOrientation(mesh.points[tet[0]], mesh.points[tet[1]], mesh.points[tet[2]],
                           mesh.points[tet[3]]) < 0)
      r.first_inverted.push_back(static_cast<int32_t>(t));
  }
  return r;
}

TangleReport FindTangle(const SegmentedMesh& mesh, const TetNeighbors& nb, size_t max_listed) {
  TangleReport r = CountInverted(mesh, max_listed);
  // Consistently oriented, two tets across a face lie on one side of it exactly when one of them
  // is negative: with every tet certainly positive nothing is folded.
  if (r.inverted == 0 && r.degenerate == 0) return r;
  const int64_t nt = static_cast<int64_t>(mesh.tets.size());
  int64_t folded = 0;
  // Face (a, b, c) of t and its neighbour u: folded when both opposite vertices lie certainly on
  // one side of it (CertainOrientation of both apexes against the same face order).
#pragma omp parallel for schedule(static) reduction(+ : folded)
  for (int64_t t = 0; t < nt; ++t) {
    const Tet& tet = mesh.tets[t];
    for (int f = 0; f < 4; ++f) {
      const int32_t u = nb[t][f];
      if (u == kNoTet || u < t) continue;  // each interior face once
      const int g = FaceIndexOf(nb, u, static_cast<int32_t>(t));
      if (g < 0) continue;
      const auto face = FaceOf(tet, f);
      const Vec3 &a = mesh.points[face[0]], &b = mesh.points[face[1]], &c = mesh.points[face[2]];
      const int s1 = CertainOrientation(a, b, c, mesh.points[tet[f]]);
      const int s2 = CertainOrientation(a, b, c, mesh.points[mesh.tets[u][g]]);
      folded += s1 != 0 && s1 == s2;
    }
  }
  r.folded_faces = folded;
  return r;
}

std::string DescribeTangle(const SegmentedMesh& mesh, const TangleReport& tangle,
                           const TetLocator& where) {
  std::vector<std::string> parts;
  for (int32_t t : tangle.first_inverted)
    parts.push_back(absl::StrCat(At(where, size_t(t)), " label ", mesh.labels[t]));
  std::string s = absl::StrFormat(
      "the mesh is tangled: %d of %d tets are inverted in space (negative volume once every tet "
      "is oriented like its neighbours: not a writer's orientation convention, which is "
      "reordered without complaint)",
      tangle.inverted, mesh.tets.size());
  if (tangle.folded_faces > 0)
    absl::StrAppendFormat(&s, ", %d interior faces are folded (both their tets on one side)",
                          tangle.folded_faces);
  if (tangle.degenerate > 0) absl::StrAppendFormat(&s, ", %d tets have zero volume", tangle.degenerate);
  if (!parts.empty())
    absl::StrAppend(&s, "; ", tangle.inverted > int64_t(parts.size()) ? "the first inverted: " : "inverted: ",
                    absl::StrJoin(parts, ", "));
  absl::StrAppend(&s, ". Repair it with --untangle=true (the engine option untangle), which "
                      "moves vertices until no tet is inverted before improving");
  return s;
}

}  // namespace tetflow
