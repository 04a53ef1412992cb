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

DihedralRange DihedralMinMax(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  const auto ang = DihedralAngles(a, b, c, d);
  return {*std::min_element(ang.begin(), ang.end()), *std::max_element(ang.begin(), ang.end())};
}

}  // namespace tetflow
