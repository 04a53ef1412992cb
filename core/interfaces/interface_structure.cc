// Interface structure of a segmented mesh (paper §2.2): interface triangles, patches, curves,
// corners and vertex classes.
#include "core/interfaces/interface_structure.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "core/mesh/cancellable_setup.h"
#include "core/parallel/first_exception.h"
#include "core/parallel/sorted_in_parallel.h"

namespace tetflow {
namespace {

struct UnionFind {
  std::vector<int32_t> parent;
  explicit UnionFind(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int32_t find(int32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(int32_t a, int32_t b) {
    a = find(a), b = find(b);
    if (a == b) return;
    if (a < b) std::swap(a, b);
    parent[a] = b;  // smaller root wins: deterministic
  }
};

Vec3 TriNormal(const std::vector<Vec3>& p, const Tri& t) {
  return (p[t[1]] - p[t[0]]).cross(p[t[2]] - p[t[0]]);
}

}  // namespace

absl::StatusOr<InterfaceStructure> BuildInterfaceFromTriangles(
    size_t num_points, const std::vector<Vec3>& points, std::vector<Tri> triangles,
    std::vector<std::array<int32_t, 2>> pairs, std::vector<int32_t> triangle_tet,
    const SegmentedMesh* mesh, const VertexTets* vt, double feature_angle_deg,
    const CancelPoll& cancelled) {
  auto stop = [&] { return cancelled && cancelled(); };
  const auto kCancelled = [] { return absl::CancelledError("BuildInterfaceStructure: cancelled"); };
  InterfaceStructure s;
  s.triangles = std::move(triangles);
  s.triangle_labels = std::move(pairs);
  s.triangle_tet = std::move(triangle_tet);
  const int32_t nt = int32_t(s.triangles.size());

  // Edge -> triangles, as a sorted flat list of (edge key, triangle).
  // The pairs are distinct (one per triangle and edge): sorted in parallel, the same sequence.
  std::vector<std::pair<uint64_t, int32_t>> et(size_t(nt) * 3);
#pragma omp parallel for schedule(static) if (nt > 16384)
  for (int32_t t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) et[size_t(t) * 3 + k] = {EdgeKey(s.triangles[t][k], s.triangles[t][(k + 1) % 3]), t};
  SortInParallel(et);
  if (stop()) return kCancelled();

  // Patches: triangles of one label pair connected across edges with exactly two interface
  // triangles (a non-manifold edge separates patches).
  UnionFind uf(nt);
  for (size_t i = 0; i < et.size();) {
    size_t j = i;
    while (j < et.size() && et[j].first == et[i].first) ++j;
    if (j - i == 2 && s.triangle_labels[et[i].second] == s.triangle_labels[et[i + 1].second])
      uf.unite(et[i].second, et[i + 1].second);
    i = j;
  }
  s.triangle_patch.assign(nt, -1);
  std::vector<int32_t> root_patch(nt, -1);
  for (int32_t t = 0; t < nt; ++t) {
    const int32_t r = uf.find(t);
    if (root_patch[r] < 0) {
      root_patch[r] = int32_t(s.patches.size());
      s.patches.push_back({s.triangle_labels[t][0], s.triangle_labels[t][1]});
    }
    s.triangle_patch[t] = root_patch[r];
  }

  if (stop()) return kCancelled();
  // Curve edges: != 2 triangles, two patches, or a fold sharper than the feature angle.
  const double cos_feature = std::cos(feature_angle_deg * M_PI / 180.0);
  struct Candidate {
    uint64_t key;
    bool feature_only;  // a fold inside one patch (not a label-pair curve)
    std::array<int32_t, 3> patch_sig;
  };
  std::vector<Candidate> cand;
  for (size_t i = 0; i < et.size();) {
    size_t j = i;
    while (j < et.size() && et[j].first == et[i].first) ++j;
    bool curve = false, feature_only = false;
    if (j - i != 2) {
      curve = true;
    } else {
      const int32_t a = et[i].second, b = et[i + 1].second;
      if (s.triangle_patch[a] != s.triangle_patch[b]) {
        curve = true;
      } else {
        const Vec3 na = TriNormal(points, s.triangles[a]), nb = TriNormal(points, s.triangles[b]);
        const double la = na.norm(), lb = nb.norm();
        if (la > 0 && lb > 0 && na.dot(nb) < cos_feature * la * lb) curve = feature_only = true;
      }
    }
    if (curve) {
      std::vector<int32_t> ps;
      for (size_t k = i; k < j; ++k) ps.push_back(s.triangle_patch[et[k].second]);
      std::sort(ps.begin(), ps.end());
      ps.erase(std::unique(ps.begin(), ps.end()), ps.end());
      // A compact signature of the patch set (hash of the sorted list).
      uint64_t hsh = 1469598103934665603ull;
      for (int32_t p : ps) hsh = (hsh ^ uint64_t(p)) * 1099511628211ull;
      cand.push_back({et[i].first, feature_only,
                      {int32_t(ps.size()), int32_t(hsh & 0x7fffffff), int32_t(hsh >> 33)}});
    }
    i = j;
  }
  // Feature edges found by the angle test alone are noisy on meshes of sampled surfaces (a bumpy
  // patch has scattered sharp edges) and on staircase (voxel) interfaces, whose 90 degree steps
  // zigzag. Like the feature-graph cleaning of remeshers: (1) feature edges are joined into smooth
  // chains (through vertices with two feature edges turning less than the feature angle); chains
  // of fewer than kMinFeatureEdges edges, and chains with an end that is not a corner (fewer than
  // three curve edges there: a dangling end, or a zigzag's turn), are dropped, repeatedly;
  // (2) dangling feature chains are pruned. What remains are feature curves that run straight or
  // smoothly between corners or close on themselves: cube edges ending at cube corners, CAD
  // edges. A feature polyline with a kink of its own (two edges turning sharply) is dropped.
  constexpr int kMinFeatureEdges = 3;
  constexpr int kLongFeatureEdges = 6;
  {
    // Flat arrays, not hash maps: absl 20220623's maps do not survive a throwing growth
    // (std::bad_alloc must fail the job alone).
    std::vector<int32_t> degree(num_points, 0);
    for (const Candidate& c : cand) ++degree[int32_t(c.key >> 32)], ++degree[int32_t(c.key & 0xffffffffu)];
    std::vector<char> alive(cand.size(), 1);
    // Vertex -> its feature-only candidates, in index order: sorted (vertex, candidate) pairs.
    std::vector<std::pair<int32_t, int32_t>> at_list;
    for (int32_t k = 0; k < int32_t(cand.size()); ++k)
      if (cand[k].feature_only) {
        at_list.emplace_back(int32_t(cand[k].key >> 32), k);
        at_list.emplace_back(int32_t(cand[k].key & 0xffffffffu), k);
      }
    std::sort(at_list.begin(), at_list.end());
    auto at = [&](int32_t v) {
      auto lo = std::lower_bound(at_list.begin(), at_list.end(), std::pair<int32_t, int32_t>(v, INT32_MIN));
      auto hi = lo;
      while (hi != at_list.end() && hi->first == v) ++hi;
      return std::pair{lo, hi};
    };
    {
      UnionFind chains(cand.size());
      auto ends = [&](int32_t k) {
        return std::array<int32_t, 2>{int32_t(cand[k].key >> 32), int32_t(cand[k].key & 0xffffffffu)};
      };
      for (size_t i = 0; i < at_list.size();) {
        const int32_t v = at_list[i].first;
        size_t j = i;
        while (j < at_list.size() && at_list[j].first == v) ++j;
        const size_t n = j - i;
        const int32_t k0 = at_list[i].second, k1 = n == 2 ? at_list[i + 1].second : -1;
        i = j;
        if (n != 2 || degree[v] != 2) continue;
        const auto e0 = ends(k0), e1 = ends(k1);
        const int32_t a = e0[0] == v ? e0[1] : e0[0], b = e1[0] == v ? e1[1] : e1[0];
        const Vec3 d0 = points[v] - points[a], d1 = points[b] - points[v];
        const double l = d0.norm() * d1.norm();
        if (l > 0 && d0.dot(d1) > cos_feature * l) chains.unite(k0, k1);
      }
      // Iterate: drop chains that are short or end anywhere but at a vertex where at least three
      // curve edges meet (a corner), until nothing changes. A chain closing on itself has no end.
      std::vector<int32_t> root(cand.size(), -1);
      for (int32_t k = 0; k < int32_t(cand.size()); ++k)
        if (cand[k].feature_only) root[k] = chains.find(k);
      for (bool changed = true; changed;) {
        changed = false;
        std::vector<int32_t> size(cand.size(), 0);
        std::vector<uint64_t> chain_vertex;  // (root, vertex) once per edge of the chain there
        for (int32_t k = 0; k < int32_t(cand.size()); ++k) {
          if (!cand[k].feature_only || !alive[k]) continue;
          ++size[root[k]];
          for (int32_t v : ends(k)) chain_vertex.push_back((uint64_t(uint32_t(root[k])) << 32) | uint32_t(v));
        }
        std::sort(chain_vertex.begin(), chain_vertex.end());
        std::vector<char> bad_chain(cand.size(), 0);
        for (size_t i = 0; i < chain_vertex.size();) {
          const uint64_t key = chain_vertex[i];
          size_t j = i;
          while (j < chain_vertex.size() && chain_vertex[j] == key) ++j;
          const size_t count = j - i;
          i = j;
          const int32_t r = int32_t(key >> 32), v = int32_t(key & 0xffffffffu);
          // An end that is no corner: a dangling end, or the turn of a short zigzag run. Long
          // chains (CAD edges) may end where another long chain turns sharply from them.
          if (count == 1 && (degree[v] < 2 || (degree[v] == 2 && size[r] < kLongFeatureEdges))) bad_chain[r] = 1;
        }
        for (int32_t k = 0; k < int32_t(cand.size()); ++k) {
          if (!cand[k].feature_only || !alive[k]) continue;
          if (bad_chain[root[k]] || size[root[k]] < kMinFeatureEdges) {
            alive[k] = 0;
            for (int32_t v : ends(k)) --degree[v];
            changed = true;
          }
        }
      }
    }
    std::vector<int32_t> stack;
    for (int32_t k = 0; k < int32_t(cand.size()); ++k)
      if (cand[k].feature_only && alive[k]) stack.push_back(k);
    std::reverse(stack.begin(), stack.end());
    while (!stack.empty()) {
      const int32_t k = stack.back();
      stack.pop_back();
      if (!alive[k]) continue;
      const int32_t a = int32_t(cand[k].key >> 32), b = int32_t(cand[k].key & 0xffffffffu);
      if (degree[a] != 1 && degree[b] != 1) continue;
      alive[k] = 0;
      --degree[a], --degree[b];
      for (int32_t v : {a, b})
        if (degree[v] == 1)
          for (auto [it, end] = at(v); it != end; ++it)
            if (alive[it->second]) stack.push_back(it->second);
    }
    std::vector<Candidate> kept;
    for (size_t k = 0; k < cand.size(); ++k)
      if (alive[k]) kept.push_back(cand[k]);
    cand.swap(kept);
  }
  if (stop()) return kCancelled();
  std::vector<std::pair<int32_t, int32_t>> curve_edge_list;
  // For the corner test: the patch set of each curve edge.
  std::vector<std::array<int32_t, 3>> curve_edge_patches;
  for (const Candidate& c : cand) {
    s.curve_edges.insert(c.key);
    curve_edge_list.emplace_back(int32_t(c.key >> 32), int32_t(c.key & 0xffffffffu));
    curve_edge_patches.push_back(c.patch_sig);
  }

  // Vertex -> interface triangles and vertex -> curve edges (compressed rows).
  std::vector<int64_t> toff(num_points + 1, 0);
  for (const Tri& t : s.triangles)
    for (int32_t v : t) ++toff[v + 1];
  for (size_t v = 0; v < num_points; ++v) toff[v + 1] += toff[v];
  std::vector<int32_t> vtri(toff[num_points]);
  {
    std::vector<int64_t> fill(toff.begin(), toff.end() - 1);
    for (int32_t t = 0; t < nt; ++t)
      for (int32_t v : s.triangles[t]) vtri[fill[v]++] = t;
  }
  std::vector<int64_t> coff(num_points + 1, 0);
  for (auto [a, b] : curve_edge_list) ++coff[a + 1], ++coff[b + 1];
  for (size_t v = 0; v < num_points; ++v) coff[v + 1] += coff[v];
  std::vector<int32_t> vce(coff[num_points]);  // indices into curve_edge_list
  {
    std::vector<int64_t> fill(coff.begin(), coff.end() - 1);
    for (int32_t e = 0; e < int32_t(curve_edge_list.size()); ++e) {
      vce[fill[curve_edge_list[e].first]++] = e;
      vce[fill[curve_edge_list[e].second]++] = e;
    }
  }

  s.vertex_class.assign(num_points, VertexClass::kInterior);
  s.vertex_patch.assign(num_points, -1);
  s.vertex_curve.assign(num_points, -1);
  // Each vertex's class depends only on its own rows: the vertices are classified in parallel
  // (cancellation is polled before and after: only this thread may call it).
  if (stop()) return kCancelled();
  FirstException ex;  // the per-vertex lists allocate (core/parallel/first_exception.h)
#pragma omp parallel for schedule(dynamic, 256) if (num_points > 16384)
  for (int64_t vi = 0; vi < int64_t(num_points); ++vi) ex.Run([&] {
    const size_t v = size_t(vi);
    const int64_t t0 = toff[v], t1 = toff[v + 1];
    if (t0 == t1) return;  // no interface triangle: interior
    const int64_t ncurve = coff[v + 1] - coff[v];
    // Labels that the vertex may touch: those of its patches.
    thread_local std::vector<int32_t> plabels;
    thread_local std::vector<int32_t> vpatches;
    plabels.clear();
    vpatches.clear();
    for (int64_t k = t0; k < t1; ++k) {
      plabels.push_back(s.triangle_labels[vtri[k]][0]);
      plabels.push_back(s.triangle_labels[vtri[k]][1]);
      vpatches.push_back(s.triangle_patch[vtri[k]]);
    }
    std::sort(plabels.begin(), plabels.end());
    plabels.erase(std::unique(plabels.begin(), plabels.end()), plabels.end());
    std::sort(vpatches.begin(), vpatches.end());
    vpatches.erase(std::unique(vpatches.begin(), vpatches.end()), vpatches.end());
    bool manifold_labels = true;
    if (mesh != nullptr && vt != nullptr)
      for (int32_t t : vt->of(int32_t(v)))
        if (!std::binary_search(plabels.begin(), plabels.end(), mesh->labels[t])) manifold_labels = false;
    VertexClass c;
    if (!manifold_labels) {
      c = VertexClass::kFixed;
    } else if (ncurve == 0) {
      // Surface vertex: one patch and its triangles form one fan (a single cycle of the link).
      c = VertexClass::kSurface;
      if (vpatches.size() != 1) {
        c = VertexClass::kFixed;
      } else {
        const int64_t n = t1 - t0;
        std::vector<std::array<int32_t, 2>> link(n);
        for (int64_t k = 0; k < n; ++k) {
          const Tri& t = s.triangles[vtri[t0 + k]];
          const int li = t[0] == int32_t(v) ? 0 : t[1] == int32_t(v) ? 1 : 2;
          link[k] = {t[(li + 1) % 3], t[(li + 2) % 3]};
        }
        // Walk the cycle from link[0].
        std::vector<char> seen(n, 0);
        int64_t cur = 0, count = 0;
        int32_t next = link[0][1];
        seen[0] = 1, count = 1;
        for (;;) {
          int64_t found = -1;
          for (int64_t k = 0; k < n; ++k)
            if (!seen[k] && (link[k][0] == next || link[k][1] == next)) { found = k; break; }
          if (found < 0) break;
          seen[found] = 1, ++count;
          next = link[found][0] == next ? link[found][1] : link[found][0];
          cur = found;
        }
        (void)cur;
        if (count != n) c = VertexClass::kFixed;
        else s.vertex_patch[v] = vpatches[0];
      }
    } else if (ncurve == 2) {
      const int32_t e0 = vce[coff[v]], e1 = vce[coff[v] + 1];
      c = curve_edge_patches[e0] == curve_edge_patches[e1] ? VertexClass::kCurve : VertexClass::kFixed;
      // A curve that turns sharply at v (a kink) has a corner there.
      const int32_t a = curve_edge_list[e0].first == int32_t(v) ? curve_edge_list[e0].second : curve_edge_list[e0].first;
      const int32_t b = curve_edge_list[e1].first == int32_t(v) ? curve_edge_list[e1].second : curve_edge_list[e1].first;
      const Vec3 d0 = points[v] - points[a], d1 = points[b] - points[v];
      if (d0.dot(d1) <= cos_feature * d0.norm() * d1.norm()) c = VertexClass::kFixed;
    } else {
      c = VertexClass::kFixed;
    }
    s.vertex_class[v] = c;
  });
  ex.RethrowIfAny();

  if (stop()) return kCancelled();
  // Curves: walk from every fixed vertex along its curve edges, then close the loops left.
  std::vector<char> edge_used(curve_edge_list.size(), 0);
  auto other = [&](int32_t e, int32_t v) {
    return curve_edge_list[e].first == v ? curve_edge_list[e].second : curve_edge_list[e].first;
  };
  auto walk = [&](int32_t start, int32_t first_edge, bool closed) {
    InterfaceStructure::Curve c;
    c.closed = closed;
    c.vertices.push_back(start);
    int32_t e = first_edge, v = start;
    const int32_t id = int32_t(s.curves.size());
    for (;;) {
      edge_used[e] = 1;
      v = other(e, v);
      if (s.vertex_class[v] != VertexClass::kCurve) {  // reached a corner
        c.vertices.push_back(v);
        break;
      }
      if (closed && v == start) break;
      c.vertices.push_back(v);
      s.vertex_curve[v] = id;
      int32_t ne = -1;
      for (int64_t k = coff[v]; k < coff[v + 1]; ++k)
        if (!edge_used[vce[k]]) { ne = vce[k]; break; }
      if (ne < 0) break;  // closed loop back at start
      e = ne;
    }
    if (closed) s.vertex_curve[start] = id;
    s.curves.push_back(std::move(c));
  };
  for (size_t v = 0; v < num_points; ++v) {
    if (s.vertex_class[v] == VertexClass::kCurve) continue;
    for (int64_t k = coff[v]; k < coff[v + 1]; ++k)
      if (!edge_used[vce[k]]) walk(int32_t(v), vce[k], false);
  }
  for (size_t v = 0; v < num_points; ++v) {
    if (s.vertex_class[v] != VertexClass::kCurve || s.vertex_curve[v] >= 0) continue;
    walk(int32_t(v), vce[coff[v]], true);
  }
  return s;
}

absl::StatusOr<InterfaceStructure> BuildInterfaceStructure(const SegmentedMesh& mesh,
                                                           const TetNeighbors& neighbors,
                                                           double feature_angle_deg,
                                                           const CancelPoll& cancelled) {
  if (neighbors.size() != mesh.tets.size())
    return absl::InvalidArgumentError(absl::StrCat("BuildInterfaceStructure: ", neighbors.size(),
                                                   " neighbour rows for ", mesh.tets.size(), " tets"));
  // The interface faces in tet order: each block of tets lists its own in parallel, and the
  // lists are joined in block order.
  const int64_t nt = int64_t(mesh.tets.size());
  constexpr int64_t kBlock = 16384;
  const int64_t nblocks = (nt + kBlock - 1) / kBlock;
  std::vector<std::vector<int64_t>> faces(nblocks);  // per block: 4 * tet + face
  if (cancelled && cancelled()) return absl::CancelledError("BuildInterfaceStructure: cancelled");
  {
    FirstException ex;  // the lists allocate (core/parallel/first_exception.h)
#pragma omp parallel for schedule(dynamic, 1) if (nblocks > 1)
    for (int64_t b = 0; b < nblocks; ++b) ex.Run([&] {
      for (int64_t t = b * kBlock; t < std::min(nt, (b + 1) * kBlock); ++t) {
        const int32_t l = mesh.labels[t];
        for (int f = 0; f < 4; ++f) {
          const int32_t nb = neighbors[t][f];
          const int32_t ln = nb == kNoTet ? 0 : mesh.labels[nb];
          if (ln < l) faces[b].push_back(4 * t + f);  // from the hi side only (not inside a label)
        }
      }
    });
    ex.RethrowIfAny();
  }
  if (cancelled && cancelled()) return absl::CancelledError("BuildInterfaceStructure: cancelled");
  size_t count = 0;
  for (const auto& f : faces) count += f.size();
  std::vector<Tri> tris;
  std::vector<std::array<int32_t, 2>> pairs;
  std::vector<int32_t> ttet;
  tris.reserve(count), pairs.reserve(count), ttet.reserve(count);
  for (auto& list : faces) {
    for (int64_t code : list) {
      const int32_t t = int32_t(code >> 2), f = int32_t(code & 3);
      const int32_t nb = neighbors[t][f];
      const Tet& tv = mesh.tets[t];
      tris.push_back({tv[kTetFaces[f][0]], tv[kTetFaces[f][1]], tv[kTetFaces[f][2]]});
      pairs.push_back({nb == kNoTet ? 0 : mesh.labels[nb], mesh.labels[t]});
      ttet.push_back(t);
    }
    std::vector<int64_t>().swap(list);
  }
  if (cancelled && cancelled()) return absl::CancelledError("BuildInterfaceStructure: cancelled");
  auto vt = BuildVertexTets(mesh, cancelled);
  if (!vt.ok()) return vt.status();
  return BuildInterfaceFromTriangles(mesh.points.size(), mesh.points, std::move(tris), std::move(pairs),
                                     std::move(ttet), &mesh, &*vt, feature_angle_deg, cancelled);
}

absl::StatusOr<InterfaceStructure> BuildSurfaceInterfaceStructure(const SegmentedMesh& mesh,
                                                                  double feature_angle_deg,
                                                                  const CancelPoll& cancelled) {
  std::vector<std::array<int32_t, 2>> pairs;
  pairs.reserve(mesh.triangles.size());
  for (size_t t = 0; t < mesh.triangles.size(); ++t) {
    const int32_t ref = t < mesh.triangle_labels.size() ? mesh.triangle_labels[t] : 1;
    int32_t lo = ref / 1000, hi = ref % 1000;
    if (lo > hi) std::swap(lo, hi);
    if (ref < 0)
      return absl::InvalidArgumentError(absl::StrCat("triangle ", t, ": negative ref ", ref));
    pairs.push_back({lo, hi});
    for (int32_t v : mesh.triangles[t])
      if (v < 0 || size_t(v) >= mesh.points.size())
        return absl::InvalidArgumentError(absl::StrCat("triangle ", t, ": vertex ", v, " out of range"));
  }
  return BuildInterfaceFromTriangles(mesh.points.size(), mesh.points, mesh.triangles, std::move(pairs),
                                     std::vector<int32_t>(mesh.triangles.size(), -1), nullptr, nullptr,
                                     feature_angle_deg, cancelled);
}

}  // namespace tetflow
