#include "core/quality/tet_quality.h"

#include <algorithm>

namespace tetflow {

std::array<double, 6> DihedralAngles(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  const Vec3* p[4] = {&a, &b, &c, &d};
  std::array<Vec3, 4> n;  // outward (for a positive tet) normal of the face opposite vertex i
  for (int i = 0; i < 4; ++i) {
    const auto& f = kTetFaces[i];
    Vec3 v = (*p[f[1]] - *p[f[0]]).cross(*p[f[2]] - *p[f[0]]);
    const double len = v.norm();
    n[i] = len > 0 ? Vec3(v / len) : Vec3::Zero();
  }
  std::array<double, 6> out;
  for (int e = 0; e < 6; ++e) {
    // Edge (i, j) lies on the two faces opposite the other two vertices k, l.
    const int i = kTetEdges[e][0], j = kTetEdges[e][1];
    int k = -1, l = -1;
    for (int m = 0; m < 4; ++m)
      if (m != i && m != j) (k < 0 ? k : l) = m;
    if (n[k].isZero() || n[l].isZero()) {
      out[e] = 0.0;
      continue;
    }
    // interior angle = pi - angle(n_k, n_l) = atan2(|n_k x n_l|, -n_k . n_l)
    out[e] = std::atan2(n[k].cross(n[l]).norm(), -n[k].dot(n[l]));
  }
  return out;
}

namespace {
// The two faces (opposite vertices k < l) that meet at each edge of kTetEdges.
constexpr int kEdgeFaces[6][2] = {{2, 3}, {1, 3}, {1, 2}, {0, 3}, {0, 2}, {0, 1}};
}  // namespace

DihedralCosines ComputeDihedralCosines(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  const Vec3* p[4] = {&a, &b, &c, &d};
  DihedralCosines s;  // unit normals as in DihedralAngles
  for (int i = 0; i < 4; ++i) {
    const auto& f = kTetFaces[i];
    const Vec3 v = (*p[f[1]] - *p[f[0]]).cross(*p[f[2]] - *p[f[0]]);
    const double len = v.norm();
    s.n[i] = len > 0 ? Vec3(v / len) : Vec3::Zero();
    s.zero[i] = s.n[i].isZero();
  }
  for (int e = 0; e < 6; ++e) {
    const int k = kEdgeFaces[e][0], l = kEdgeFaces[e][1];
    // cos(interior) = cos(pi - angle(n_k, n_l)) = -n_k . n_l
    s.cosine[e] = s.zero[k] || s.zero[l] ? 1.0 : -s.n[k].dot(s.n[l]);
    if (s.cosine[e] > s.cosine[s.lo]) s.lo = e;
    if (s.cosine[e] < s.cosine[s.hi]) s.hi = e;
  }
  return s;
}

double DihedralCosines::Angle(int e) const {
  const int k = kEdgeFaces[e][0], l = kEdgeFaces[e][1];
  if (zero[k] || zero[l]) return 0.0;
  return std::atan2(n[k].cross(n[l]).norm(), -n[k].dot(n[l]));
}

DihedralSummary SummarizeDihedrals(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  const DihedralCosines dc = ComputeDihedralCosines(a, b, c, d);
  DihedralSummary s;
  s.cosine = dc.cosine;
  s.min = dc.Angle(dc.lo);
  s.max = dc.hi == dc.lo ? s.min : dc.Angle(dc.hi);
  return s;
}

DihedralRange DihedralMinMax(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  const auto ang = DihedralAngles(a, b, c, d);
  return {*std::min_element(ang.begin(), ang.end()), *std::max_element(ang.begin(), ang.end())};
}

}  // namespace tetflow
