#include "core/topology/invariants.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/orientation.h"
#include "core/quality/tet_quality.h"

namespace tetflow::topology {
namespace {

struct IfaceTri {
  std::array<int32_t, 3> v;  // sorted
  int32_t lo, hi;
  Vec3 normal;  // unit, pointing out of hi into lo
  double area;
};

uint64_t PairKey(int32_t lo, int32_t hi) { return EdgeKey(lo, hi); }

absl::StatusOr<std::vector<IfaceTri>> InterfaceTriangles(const SegmentedMesh& m) {
  auto nb = BuildTetNeighbors(m);
  if (!nb.ok()) return nb.status();
  std::vector<IfaceTri> out;
  for (size_t t = 0; t < m.tets.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      const int32_t n = (*nb)[t][f];
      const int32_t l = m.labels[t];
      const int32_t ln = n == kNoTet ? 0 : m.labels[n];
      if (ln == l) continue;
      if (n != kNoTet && l < ln) continue;  // count each interior interface face once, from hi
      const Tet& tv = m.tets[t];
      const Vec3& a = m.points[tv[kTetFaces[f][0]]];
      Vec3 nrm = (m.points[tv[kTetFaces[f][1]]] - a).cross(m.points[tv[kTetFaces[f][2]]] - a);
      IfaceTri tri;
      tri.v = {tv[kTetFaces[f][0]], tv[kTetFaces[f][1]], tv[kTetFaces[f][2]]};
      std::sort(tri.v.begin(), tri.v.end());
      tri.lo = std::min(l, ln);
      tri.hi = std::max(l, ln);
      tri.area = nrm.norm() / 2;
      // Outward of tet t (label l); orient out of hi.
      if (l != tri.hi) nrm = -nrm;
      tri.normal = tri.area > 0 ? Vec3(nrm.normalized()) : Vec3::Zero();
      out.push_back(tri);
    }
  return out;
}

}  // namespace

std::string InvariantReport::Violations(double volume_tolerance) const {
  std::string s;
  if (not_positive) absl::StrAppend(&s, not_positive, " tets not certainly positive; ");
  if (vertices_changed)
    absl::StrAppend(&s, vertices_changed, " interface or boundary vertices moved; ");
  if (!same_label_pairs) absl::StrAppend(&s, "the set of label pairs changed; ");
  if (vertex_patch_mismatches)
    absl::StrAppend(&s, vertex_patch_mismatches, " vertices changed their patches; ");
  if (curve_edges_changed) absl::StrAppend(&s, curve_edges_changed, " curve edges changed; ");
  if (max_relative_volume_change > volume_tolerance)
    absl::StrAppend(&s, absl::StrFormat("a label's volume changed by %.3g (relative) > %.3g; ",
                                        max_relative_volume_change, volume_tolerance));
  return s;
}

absl::StatusOr<InvariantReport> CompareTopology(const SegmentedMesh& before,
                                                const SegmentedMesh& after,
                                                const InterfaceStructure& iface) {
  if (before.points.size() != after.points.size())
    return absl::InvalidArgumentError(absl::StrFormat(
        "vertex count changed: %d -> %d", before.points.size(), after.points.size()));
  InvariantReport r;
  auto tb = InterfaceTriangles(before);
  if (!tb.ok()) return absl::InvalidArgumentError(absl::StrCat("before: ", tb.status().message()));
  {
    std::vector<uint8_t> on_surface(before.points.size(), 0);
    for (const IfaceTri& t : *tb)
      for (int32_t v : t.v) on_surface[v] = 1;
    for (size_t i = 0; i < before.points.size(); ++i)
      if (before.points[i] != after.points[i]) ++(on_surface[i] ? r.vertices_changed : r.interior_vertices_moved);
  }
  for (size_t t = 0; t < after.tets.size(); ++t) {
    const Tet& v = after.tets[t];
    const auto& p = after.points;
    if (CertainOrientation(p[v[0]], p[v[1]], p[v[2]], p[v[3]]) <= 0) ++r.not_positive;
  }
  for (size_t t = 0; t < before.tets.size(); ++t)
    r.volume_before[before.labels[t]] += TetVolume(before, t);
  for (size_t t = 0; t < after.tets.size(); ++t)
    r.volume_after[after.labels[t]] += TetVolume(after, t);
  for (const auto& [l, v] : r.volume_before) {
    const double w = r.volume_after.count(l) ? r.volume_after.at(l) : 0.0;
    r.max_relative_volume_change = std::max(r.max_relative_volume_change, std::abs(w - v) / std::abs(v));
  }
  for (const auto& [l, v] : r.volume_after)
    if (!r.volume_before.count(l)) r.max_relative_volume_change = INFINITY;

  auto ta = InterfaceTriangles(after);
  if (!ta.ok()) return absl::InvalidArgumentError(absl::StrCat("after: ", ta.status().message()));
  r.interface_triangles_before = static_cast<int64_t>(tb->size());
  r.interface_triangles_after = static_cast<int64_t>(ta->size());

  // Label pairs, areas, per-vertex pair sets, per-edge pair sets.
  const size_t nv = before.points.size();
  auto collect = [&](const std::vector<IfaceTri>& tris, std::map<std::pair<int32_t, int32_t>, double>& area,
                     std::vector<std::vector<uint64_t>>& vpairs,
                     std::vector<std::pair<uint64_t, uint64_t>>& epairs) {
    vpairs.assign(nv, {});
    for (const IfaceTri& t : tris) {
      area[{t.lo, t.hi}] += t.area;
      const uint64_t pk = PairKey(t.lo, t.hi);
      for (int32_t v : t.v) vpairs[v].push_back(pk);
      for (int e = 0; e < 3; ++e) {
        const uint64_t ek = EdgeKey(t.v[e], t.v[(e + 1) % 3]);
        if (iface.curve_edges.contains(ek)) epairs.emplace_back(ek, pk);
      }
    }
    for (auto& v : vpairs) {
      std::sort(v.begin(), v.end());
      v.erase(std::unique(v.begin(), v.end()), v.end());
    }
    std::sort(epairs.begin(), epairs.end());  // per edge a multiset: count of triangles
  };
  std::vector<std::vector<uint64_t>> vb, va;
  // (curve edge, label pair) of each triangle on it: sorted flat lists, not absl's maps, whose
  // growth does not survive std::bad_alloc in absl 20220623.
  std::vector<std::pair<uint64_t, uint64_t>> eb, ea;
  collect(*tb, r.area_before, vb, eb);
  collect(*ta, r.area_after, va, ea);
  if (r.area_before.size() != r.area_after.size()) r.same_label_pairs = false;
  for (const auto& [k, a] : r.area_before) {
    auto it = r.area_after.find(k);
    if (it == r.area_after.end()) {
      r.same_label_pairs = false;
      continue;
    }
    r.max_relative_area_change = std::max(r.max_relative_area_change, std::abs(it->second - a) / a);
  }
  for (size_t v = 0; v < nv; ++v)
    if (vb[v] != va[v]) ++r.vertex_patch_mismatches;
  auto pairs_on = [](const std::vector<std::pair<uint64_t, uint64_t>>& e, uint64_t ek) {
    auto lo = std::lower_bound(e.begin(), e.end(), std::pair<uint64_t, uint64_t>(ek, 0));
    auto hi = lo;
    while (hi != e.end() && hi->first == ek) ++hi;
    return std::pair{lo, hi};
  };
  for (uint64_t ek : iface.curve_edges) {
    const auto [b0, b1] = pairs_on(eb, ek);
    const auto [a0, a1] = pairs_on(ea, ek);
    if (!std::equal(b0, b1, a0, a1)) ++r.curve_edges_changed;
  }

  // New interface triangles against input ones of the same pair sharing a vertex.
  std::vector<std::pair<uint64_t, int>> old_index;  // (hash of sorted triple + pair, triangle)
  auto tri_key = [](const IfaceTri& t) {
    uint64_t h = 1469598103934665603ull;
    for (int32_t x : {t.v[0], t.v[1], t.v[2], t.lo, t.hi}) h = (h ^ uint32_t(x)) * 1099511628211ull;
    return h;
  };
  std::vector<std::vector<int32_t>> old_at_vertex(nv);
  for (size_t i = 0; i < tb->size(); ++i) {
    old_index.emplace_back(tri_key((*tb)[i]), static_cast<int>(i));
    for (int32_t v : (*tb)[i].v) old_at_vertex[v].push_back(static_cast<int32_t>(i));
  }
  std::sort(old_index.begin(), old_index.end());
  for (const IfaceTri& t : *ta) {
    // The last input triangle of that hash (as a map assigned in input order would keep).
    const uint64_t key = tri_key(t);
    auto it = std::upper_bound(old_index.begin(), old_index.end(), std::pair<uint64_t, int>(key, INT_MAX));
    if (it != old_index.begin() && (--it)->first == key && (*tb)[it->second].v == t.v) continue;
    ++r.interface_triangles_new;
    double best = 180.0;
    for (int32_t v : t.v)
      for (int32_t o : old_at_vertex[v]) {
        const IfaceTri& ot = (*tb)[o];
        if (ot.lo != t.lo || ot.hi != t.hi) continue;
        const double c = std::clamp(ot.normal.dot(t.normal), -1.0, 1.0);
        best = std::min(best, std::acos(c) * 180.0 / M_PI);
      }
    r.max_new_triangle_angle_deg = std::max(r.max_new_triangle_angle_deg, best);
  }
  return r;
}

}  // namespace tetflow::topology
