// Per-tet measures: signed volume, Liu-Joe aspect ratio Q (paper eq. 1), dihedral angles.
#pragma once

#include <array>
#include <cmath>

#include "core/mesh/segmented_mesh.h"

namespace tetflow {

// det(b-a, c-a, d-a) / 6.
inline double SignedVolume(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  return (b - a).dot((c - a).cross(d - a)) / 6.0;
}

// Sum of the six squared edge lengths.
inline double SumSquaredEdges(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  return (b - a).squaredNorm() + (c - a).squaredNorm() + (d - a).squaredNorm() +
         (c - b).squaredNorm() + (d - b).squaredNorm() + (d - c).squaredNorm();
}

// 8 * 3^(5/2), the constant that makes Q = 1 for the regular tet.
inline constexpr double kLiuJoeConstant = 124.70765814495917;  // 8 * 3^2.5, as pow(3.0, 2.5) rounds

// eq. (1): Q = 8 3^(5/2) V / (sum e_j^2)^(3/2), in [0, 1] for a positive tet, negative when
// inverted, 0 for a tet with all vertices equal.
inline double LiuJoeQ(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  const double s = SumSquaredEdges(a, b, c, d);
  if (!(s > 0)) return 0.0;
  return kLiuJoeConstant * SignedVolume(a, b, c, d) / (s * std::sqrt(s));
}

// The six interior dihedral angles, in radians, at the edges in kTetEdges order. Each is
// pi minus the angle between the outward normals of the two faces at that edge, computed with
// atan2 (accurate near 0 and pi). Independent of orientation. A face of zero area gives 0.
std::array<double, 6> DihedralAngles(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d);

// Smallest and largest dihedral angle, radians.
struct DihedralRange {
  double min, max;
};
DihedralRange DihedralMinMax(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d);

// The cosines of the six interior dihedral angles (kTetEdges order; 1, i.e. angle 0, at an
// edge of a face of zero area) and the smallest and largest angle in radians. The extremes
// are computed with atan2 exactly as DihedralAngles does, but only at the two edges of
// largest and smallest cosine, so the other four angles need no trigonometry. Binning the
// cosines against cos(k degrees) agrees with binning the angles except within rounding of a
// bin edge.
struct DihedralSummary {
  std::array<double, 6> cosine;
  double min, max;
};
DihedralSummary SummarizeDihedrals(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d);

// SummarizeDihedrals in two parts, for a caller that needs the extreme angles of few tets: the
// cosines and the edges of largest (lo) and smallest (hi) cosine, first of equals; then Angle(e),
// the same atan2 as SummarizeDihedrals' min (e = lo) and max (e = hi).
struct DihedralCosines {
  std::array<double, 6> cosine;
  int lo = 0, hi = 0;
  Vec3 n[4];  // unit face normals; zero for a face of zero area
  bool zero[4];
  double Angle(int e) const;
};
DihedralCosines ComputeDihedralCosines(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d);

// Convenience overloads on a mesh tet.
inline double TetQ(const SegmentedMesh& m, size_t t) {
  const Tet& v = m.tets[t];
  return LiuJoeQ(m.points[v[0]], m.points[v[1]], m.points[v[2]], m.points[v[3]]);
}
inline double TetVolume(const SegmentedMesh& m, size_t t) {
  const Tet& v = m.tets[t];
  return SignedVolume(m.points[v[0]], m.points[v[1]], m.points[v[2]], m.points[v[3]]);
}

}  // namespace tetflow
