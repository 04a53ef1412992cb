#include "support/independent_check.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <unordered_map>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace tetflow::testing {
namespace {

using Patch = std::pair<int32_t, int32_t>;

// det(b - a, c - a, d - a): six times the signed volume of (a, b, c, d). Plain doubles: the
// meshes judged here have no tet near a zero volume at the 1e-15 relative level, and a tet at
// exactly zero counts as inverted (the stricter reading).
double Orient(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  return (b - a).dot((c - a).cross(d - a));
}

// The face of tet t opposite its local vertex i, and that vertex.
constexpr int kFace[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};

struct FaceRef {
  std::array<int32_t, 3> key;  // sorted vertex ids
  int32_t tet;
  int8_t opposite;             // local index of the vertex opposite the face
};

// Every face of every tet, sorted so that equal faces are adjacent.
std::vector<FaceRef> FaceTable(const SegmentedMesh& m) {
  std::vector<FaceRef> f;
  f.reserve(m.tets.size() * 4);
  for (size_t t = 0; t < m.tets.size(); ++t)
    for (int i = 0; i < 4; ++i) {
      std::array<int32_t, 3> k = {m.tets[t][kFace[i][0]], m.tets[t][kFace[i][1]], m.tets[t][kFace[i][2]]};
      std::sort(k.begin(), k.end());
      f.push_back({k, int32_t(t), int8_t(i)});
    }
  std::sort(f.begin(), f.end(), [](const FaceRef& a, const FaceRef& b) {
    return a.key != b.key ? a.key < b.key : a.tet < b.tet;
  });
  return f;
}

bool IndicesOk(const SegmentedMesh& m, const Tet& t) {
  for (int i = 0; i < 4; ++i) {
    if (t[i] < 0 || size_t(t[i]) >= m.points.size()) return false;
    for (int j = 0; j < i; ++j)
      if (t[i] == t[j]) return false;
  }
  return true;
}

// Interface and boundary triangles per patch (label pair; exterior = 0).
std::map<Patch, std::vector<Tri>> PatchTriangles(const SegmentedMesh& m) {
  std::map<Patch, std::vector<Tri>> out;
  const std::vector<FaceRef> f = FaceTable(m);
  for (size_t i = 0; i < f.size();) {
    size_t j = i;
    while (j < f.size() && f[j].key == f[i].key) ++j;
    const Tri tri = {f[i].key[0], f[i].key[1], f[i].key[2]};
    if (j - i == 1) {
      out[{0, m.labels[f[i].tet]}].push_back(tri);
    } else if (j - i == 2) {
      const int32_t a = m.labels[f[i].tet], b = m.labels[f[i + 1].tet];
      if (a != b) out[{std::min(a, b), std::max(a, b)}].push_back(tri);
    }
    i = j;
  }
  return out;
}

// Triangles of one patch bucketed in a uniform grid of cell size `cell`, each in every cell its
// bounding box touches; the nearest triangle within `cell` of a point is then in the 27 cells
// around it.
class TriangleGrid {
 public:
  TriangleGrid(const std::vector<Vec3>& pts, const std::vector<Tri>& tris, double cell)
      : pts_(pts), tris_(tris), cell_(cell) {
    for (size_t t = 0; t < tris.size(); ++t) {
      Vec3 lo = pts[tris[t][0]], hi = lo;
      for (int k = 1; k < 3; ++k) {
        lo = lo.cwiseMin(pts[tris[t][k]]);
        hi = hi.cwiseMax(pts[tris[t][k]]);
      }
      const auto a = Cell(lo), b = Cell(hi);
      for (int64_t x = a[0]; x <= b[0]; ++x)
        for (int64_t y = a[1]; y <= b[1]; ++y)
          for (int64_t z = a[2]; z <= b[2]; ++z) cells_[Key({x, y, z})].push_back(int32_t(t));
    }
  }
  // Distance to the nearest triangle, or `cell` when none is within `cell`.
  double Distance(const Vec3& p) const {
    double best = cell_;
    const auto c = Cell(p);
    for (int64_t x = c[0] - 1; x <= c[0] + 1; ++x)
      for (int64_t y = c[1] - 1; y <= c[1] + 1; ++y)
        for (int64_t z = c[2] - 1; z <= c[2] + 1; ++z) {
          auto it = cells_.find(Key({x, y, z}));
          if (it == cells_.end()) continue;
          for (int32_t t : it->second)
            best = std::min(best, PointTriangleDistance(p, pts_[tris_[t][0]], pts_[tris_[t][1]],
                                                        pts_[tris_[t][2]]));
        }
    return best;
  }

 private:
  std::array<int64_t, 3> Cell(const Vec3& p) const {
    return {int64_t(std::floor(p.x() / cell_)), int64_t(std::floor(p.y() / cell_)),
            int64_t(std::floor(p.z() / cell_))};
  }
  static uint64_t Key(const std::array<int64_t, 3>& c) {
    const uint64_t m = (1u << 21) - 1;
    return (uint64_t(c[0]) & m) | ((uint64_t(c[1]) & m) << 21) | ((uint64_t(c[2]) & m) << 42);
  }
  const std::vector<Vec3>& pts_;
  const std::vector<Tri>& tris_;
  double cell_;
  std::unordered_map<uint64_t, std::vector<int32_t>> cells_;
};

// max over samples of `from`'s triangles of the distance to `to`'s triangles: the vertices, and
// unless vertices_only the edge midpoints and centroids too.
double OneSided(const std::vector<Vec3>& from_pts, const std::vector<Tri>& from,
                const TriangleGrid& to, bool vertices_only = false) {
  double worst = 0;
  for (const Tri& t : from) {
    const Vec3& a = from_pts[t[0]];
    const Vec3& b = from_pts[t[1]];
    const Vec3& c = from_pts[t[2]];
    for (const Vec3& s : {a, b, c}) worst = std::max(worst, to.Distance(s));
    if (vertices_only) continue;
    for (const Vec3& s : {Vec3((a + b) / 2), Vec3((b + c) / 2), Vec3((c + a) / 2), Vec3((a + b + c) / 3)})
      worst = std::max(worst, to.Distance(s));
  }
  return worst;
}


}  // namespace

// Both distances; `two_sided` false: only `out`'s vertices to `ref`.
double PatchDistanceOverH(const SegmentedMesh& ref, const SegmentedMesh& out, double h,
                          double search_radius, std::string* worst_patch, bool two_sided);

double PointTriangleDistance(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  // Closest point on a triangle by its Voronoi regions (Ericson, Real-Time Collision Detection 5.1.5).
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return (p - a).norm();
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return (p - b).norm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return (p - (a + ab * (d1 / (d1 - d3)))).norm();
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return (p - c).norm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return (p - (a + ac * (d2 / (d2 - d6)))).norm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return (p - (b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))))).norm();
  const double denom = 1.0 / (va + vb + vc);
  return (p - (a + ab * (vb * denom) + ac * (vc * denom))).norm();
}

IndependentReport CheckIndependently(const SegmentedMesh& m) {
  IndependentReport r;
  r.q_min = 1e300;
  r.dihedral_min = 180;
  r.dihedral_max = 0;
  const double kQScale = 8.0 * std::pow(3.0, 2.5);
  std::vector<std::pair<int32_t, int32_t>> edges;
  edges.reserve(m.tets.size() * 6);
  for (size_t t = 0; t < m.tets.size(); ++t) {
    const Tet& tet = m.tets[t];
    if (!IndicesOk(m, tet)) {
      ++r.bad_indices;
      continue;
    }
    const int32_t label = t < m.labels.size() ? m.labels[t] : 0;
    if (label < 1) ++r.bad_labels;
    const Vec3* p[4] = {&m.points[tet[0]], &m.points[tet[1]], &m.points[tet[2]], &m.points[tet[3]]};
    const double vol = Orient(*p[0], *p[1], *p[2], *p[3]) / 6.0;
    if (vol <= 0) ++r.inverted;
    r.label_volume[label] += vol;
    double sum_e2 = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j) {
        sum_e2 += (*p[j] - *p[i]).squaredNorm();
        edges.push_back({std::min(tet[i], tet[j]), std::max(tet[i], tet[j])});
        // Dihedral angle at edge (i, j): between the parts of the other two vertices' offsets
        // perpendicular to the edge.
        int k = 0;
        while (k == i || k == j) ++k;
        int l = k + 1;
        while (l == i || l == j) ++l;
        const Vec3 e = (*p[j] - *p[i]).normalized();
        Vec3 u = *p[k] - *p[i], v = *p[l] - *p[i];
        u -= e * e.dot(u);
        v -= e * e.dot(v);
        const double ang = std::atan2(u.cross(v).norm(), u.dot(v)) * 180.0 / M_PI;
        r.dihedral_min = std::min(r.dihedral_min, ang);
        r.dihedral_max = std::max(r.dihedral_max, ang);
      }
    const double q = kQScale * vol / std::pow(sum_e2, 1.5);
    r.q_min = std::min(r.q_min, q);
    if (q < 0.2) ++r.q_below_0_2;
  }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  double len = 0;
  for (auto [a, b] : edges) len += (m.points[b] - m.points[a]).norm();
  r.mean_edge = edges.empty() ? 0 : len / double(edges.size());
  if (r.bad_indices) return r;  // the face table needs valid ids

  const std::vector<FaceRef> f = FaceTable(m);
  for (size_t i = 0; i < f.size();) {
    size_t j = i;
    while (j < f.size() && f[j].key == f[i].key) ++j;
    const int32_t la = m.labels[f[i].tet];
    if (j - i == 1) {
      r.patches.insert({0, la});
    } else if (j - i == 2) {
      const int32_t lb = m.labels[f[i + 1].tet];
      if (la != lb) r.patches.insert({std::min(la, lb), std::max(la, lb)});
      // The two opposite vertices must be strictly on opposite sides of the face's plane.
      const Vec3& a = m.points[f[i].key[0]];
      const Vec3& b = m.points[f[i].key[1]];
      const Vec3& c = m.points[f[i].key[2]];
      const double s1 = Orient(a, b, c, m.points[m.tets[f[i].tet][f[i].opposite]]);
      const double s2 = Orient(a, b, c, m.points[m.tets[f[i + 1].tet][f[i + 1].opposite]]);
      if (!((s1 > 0 && s2 < 0) || (s1 < 0 && s2 > 0))) ++r.folded_faces;
    } else {
      ++r.faces_over_two;
    }
    i = j;
  }
  return r;
}

std::string ToString(const IndependentReport& r) {
  return absl::StrFormat(
      "bad_indices %d bad_labels %d inverted %d faces_over_two %d folded_faces %d labels %d "
      "patches %d Q_min %.4f Q<0.2 %d dihedral %.2f..%.2f mean_edge %.4g",
      r.bad_indices, r.bad_labels, r.inverted, r.faces_over_two, r.folded_faces,
      r.label_volume.size(), r.patches.size(), r.q_min, r.q_below_0_2, r.dihedral_min,
      r.dihedral_max, r.mean_edge);
}

double InterfaceDistanceOverH(const SegmentedMesh& ref, const SegmentedMesh& out, double h,
                              double search_radius, std::string* worst_patch) {
  return PatchDistanceOverH(ref, out, h, search_radius, worst_patch, true);
}

double InterfaceVertexDistanceOverH(const SegmentedMesh& ref, const SegmentedMesh& out, double h,
                                    double search_radius, std::string* worst_patch) {
  return PatchDistanceOverH(ref, out, h, search_radius, worst_patch, false);
}

double PatchDistanceOverH(const SegmentedMesh& ref, const SegmentedMesh& out, double h,
                          double search_radius, std::string* worst_patch, bool two_sided) {
  const auto a = PatchTriangles(ref), b = PatchTriangles(out);
  const double cell = search_radius * h;
  double worst = 0;
  auto note = [&](const Patch& p, double d) {
    if (d > worst || (worst_patch && worst_patch->empty())) {
      worst = std::max(worst, d);
      if (worst_patch) *worst_patch = absl::StrCat(p.first, "/", p.second);
    }
  };
  for (const auto& [patch, tris] : a) {
    auto it = b.find(patch);
    if (it == b.end()) {
      note(patch, search_radius);
      continue;
    }
    const TriangleGrid to_ref(ref.points, tris, cell);
    double d = OneSided(out.points, it->second, to_ref, !two_sided);
    if (two_sided) d = std::max(d, OneSided(ref.points, tris, TriangleGrid(out.points, it->second, cell)));
    note(patch, d / h);
  }
  for (const auto& [patch, tris] : b)
    if (!a.count(patch)) note(patch, search_radius);
  return worst;
}

}  // namespace tetflow::testing
