// The per-tet measure the flips rank candidates by and trigger on. The targets judge the min
// Liu-Joe Q and the dihedral angles (min >= 12 deg, max <= 160 deg); a tet with Q 0.3 can still
// have a 9 or a 165 deg dihedral, so ranking by Q alone keeps such tets. kQDihedral is
// min(Q, S), S the dihedral score of the interior step's measure (core/geometry/tet_measure.h,
// same formula, so both halves of the engine pull towards the same tets):
//   s(theta) = sin(theta) / sin(70.53 deg)                        theta <= 90 deg
//   s(theta) = sin(90 deg + (theta - 90 deg) 78/70) / sin(70.53)  theta >  90 deg
// so 12 deg and 160 deg both score 0.2205, the regular tet scores 1, and S of a tet is the
// minimum over its six angles (attained at its smallest or its largest angle).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

#include "core/mesh/segmented_mesh.h"
#include "core/quality/tet_quality.h"

namespace tetflow::topology {

enum class FlipMeasure : uint8_t {
  kQ,          // Liu-Joe Q, eq. (1) (the paper's Algorithm 1)
  kQDihedral,  // min(Q, S)
  kTargets,    // TargetsMeasure: the aggressive-mode targets, 1 where a tet meets them all
};

inline constexpr double kRegularDihedralSin = 0.9428090415820634;  // sin(acos(1/3))
inline constexpr double kObtuseDihedralWarp = 78.0 / 70.0;

// s(theta) of one dihedral angle (radians).
inline double DihedralAngleScore(double theta) {
  const double s = theta <= M_PI / 2 ? std::sin(theta)
                                     : std::cos((theta - M_PI / 2) * kObtuseDihedralWarp);
  return s / kRegularDihedralSin;
}

// The four unit face normals of tet (a, b, c, d) (face i opposite vertex i, one winding) and
// the face pairs of its smallest and largest dihedral angles: the edge opposite faces (k, l)
// has interior angle pi - angle(n_k, n_l), cos = -n_k . n_l (smallest angle: largest cosine).
// False when a face has zero area.
struct ExtremeDihedrals {
  Vec3 n[4];
  double cmax = -2, cmin = 2;  // cosines of the smallest and the largest angle
  int kmax = 0, lmax = 1, kmin = 0, lmin = 1;
};
inline bool FindExtremeDihedrals(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d,
                                 ExtremeDihedrals* x) {
  const Vec3* p[4] = {&a, &b, &c, &d};
  for (int i = 0; i < 4; ++i) {
    const auto& f = kTetFaces[i];
    const Vec3 v = (*p[f[1]] - *p[f[0]]).cross(*p[f[2]] - *p[f[0]]);
    const double len = v.norm();
    if (!(len > 0)) return false;
    x->n[i] = v / len;
  }
  for (int k = 0; k < 4; ++k)
    for (int l = k + 1; l < 4; ++l) {
      const double cs = -x->n[k].dot(x->n[l]);
      if (cs > x->cmax) x->cmax = cs, x->kmax = k, x->lmax = l;
      if (cs < x->cmin) x->cmin = cs, x->kmin = k, x->lmin = l;
    }
  return true;
}

// min(S, cap) of the tet (a, b, c, d), any orientation (S = 0 when a face has zero area). The
// cap lets the obtuse angle's trigonometry be skipped when a cheap lower bound of its score,
// sin(theta) - (warp - 1) (pi / 2) |cos(theta)| (|cos(k phi) - cos(phi)| <= (k - 1) phi and
// phi <= (pi / 2) sin(phi) for phi = theta - 90 deg), is already no lower than the minimum.
inline double DihedralScore(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d,
                            double cap = 2.0) {
  ExtremeDihedrals x;
  if (!FindExtremeDihedrals(a, b, c, d, &x)) return 0.0;
  const Vec3* n = x.n;
  const double cmin = x.cmin;
  const double low = std::min(cap * kRegularDihedralSin,
                              n[x.kmax].cross(n[x.lmax]).norm());  // sin of the smallest angle
  const double sin_large = n[x.kmin].cross(n[x.lmin]).norm();
  double s_large;
  if (cmin >= 0) {
    s_large = sin_large;  // largest angle <= 90 deg
  } else if (sin_large + (kObtuseDihedralWarp - 1) * (M_PI / 2) * cmin >= low) {
    s_large = low;  // its score is no lower than `low`: no need for it
  } else {
    const double theta = std::atan2(sin_large, cmin);
    s_large = std::cos((theta - M_PI / 2) * kObtuseDihedralWarp);  // < 0 beyond 170.8 deg
  }
  return std::min(low, s_large) / kRegularDihedralSin;
}

// The aggressive-mode targets as one number, 1 where a tet just meets them all (Q 0.3, smallest
// dihedral 25 deg, largest 140 deg):
//   T = min(Q / 0.3, sin(theta_min) / sin(25 deg), sin(theta_max) / sin(140 deg))
// with the last term taken as 1 / sin(140 deg) for theta_max <= 90 deg (sin is not monotone
// there). Each term falls to about 0.5 at the default-mode bounds (Q 0.15, 12 deg, 160 deg), so
// the max-min over T balances the three. `q` is the tet's Liu-Joe Q (> 0).
inline constexpr double kTargetQ = 0.3;
inline constexpr double kSinTargetMin = 0.42261826174069944;  // sin(25 deg)
inline constexpr double kSinTargetMax = 0.64278760968653925;  // sin(140 deg)
// T's three terms {Q / 0.3, sin(theta_min) / sin(25 deg), sin(theta_max) / sin(140 deg)};
// false (terms unset) where the tet has no dihedral angles to measure (degenerate).
inline bool TargetsTerms(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d, double q,
                         std::array<double, 3>* terms) {
  ExtremeDihedrals x;
  if (!FindExtremeDihedrals(a, b, c, d, &x)) return false;
  const double t_min = x.n[x.kmax].cross(x.n[x.lmax]).norm() / kSinTargetMin;
  const double t_max = (x.cmin >= 0 ? 1.0 : x.n[x.kmin].cross(x.n[x.lmin]).norm()) / kSinTargetMax;
  *terms = {q / kTargetQ, t_min, t_max};
  return true;
}
inline double TargetsMeasure(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d,
                             double q) {
  std::array<double, 3> t;
  if (!TargetsTerms(a, b, c, d, q, &t)) return 0.0;
  return std::min({t[0], t[1], t[2]});
}

// The measure of tet (a, b, c, d) (positive orientation assumed; an inverted tet's Q < 0).
inline double TetFlipMeasure(FlipMeasure m, const Vec3& a, const Vec3& b, const Vec3& c,
                             const Vec3& d) {
  const double q = LiuJoeQ(a, b, c, d);
  if (m == FlipMeasure::kQ || !(q > 0)) return q;
  if (m == FlipMeasure::kTargets) return TargetsMeasure(a, b, c, d, q);
  return DihedralScore(a, b, c, d, q);  // min(q, S)
}

}  // namespace tetflow::topology
