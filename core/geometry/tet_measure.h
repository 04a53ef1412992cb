// The quality measures the interior step maximizes, each with its gradient with respect to one
// vertex of the tet: the Liu-Joe Q of eq. (1), and a dihedral-angle measure aimed at what the
// targets judge (min dihedral >= 12 deg and max <= 160 deg), and their minimum.
#pragma once

#include "core/mesh/segmented_mesh.h"

namespace tetflow {

enum class TetMeasure {
  kQ,          // Liu-Joe Q, eq. (1)
  kDihedral,   // S = min over the six dihedral angles of w(theta) sin(theta), see below
  kQDihedral,  // min(Q, S)
  kTargets,    // aggressive mode's targets: min(Q / 0.3, angles scored against 25 and 140 deg)
  kQCapped,    // min(Q / 0.3, obtuse angles scored against 140 deg): Q that may not open past 140
};

// The dihedral measure of the targets: s(theta) = sin(theta) / sin(70.53 deg) for acute angles
// and sin(90 + (theta - 90) 78/70 deg) / sin(70.53 deg) for obtuse ones (a continuous warp,
// flat at 90 deg), so that a 12 deg and a 160 deg angle score the same (0.2205), an angle of
// 170.8 deg or more scores 0 or less, and the regular tet scores 1. The measure of a tet is the
// minimum over its six angles.
inline constexpr double kRegularDihedralSine = 0.9428090415820634;  // sin(acos(1/3)) = 2 sqrt(2)/3
inline constexpr double kObtuseWarp = 78.0 / 70.0;  // maps 160 deg to 168 = 180 - 12 deg

// Aggressive mode's targets (topology::TargetsMeasure, the same values): each angle scored
// sin(theta) / sin(25 deg) when acute and sin(theta) / sin(140 deg) when obtuse, Q as Q / 0.3; 1
// where a tet just meets Q 0.3, 25 deg and 140 deg.
inline constexpr double kTargetsQ = 0.3;
inline constexpr double kTargetsSinMin = 0.42261826174069944;  // sin(25 deg)
inline constexpr double kTargetsSinMax = 0.64278760968653925;  // sin(140 deg)

// kQCapped: Q / 0.3 capped by the obtuse-angle terms of the targets, sin(theta) / sin(140 deg)
// for each obtuse theta (acute angles are not scored): 1 where a tet has Q 0.3 and no angle over
// 140 deg, under 1 past 140 deg whatever its Q. Aggressive mode's Q polish raises it where an
// input wedge pins the targets' smallest-angle term (so the targets measure cannot raise Q) and
// Q alone would open tets past the max-angle target.

// Dihedral measure of the tet (p0..p3) and, when `grad` is given, its gradient with respect to
// vertex i (of the angle attaining the minimum); with `targets`, the angles scored as above.
double DihedralMeasure(const Vec3* p[4], int i = -1, Vec3* grad = nullptr, bool targets = false);

// Gradient of the Liu-Joe Q (eq. (1)) of tet (p0..p3) with respect to vertex i.
Vec3 LiuJoeQGradient(const Vec3* p[4], int i);

// The smooth parts of the measure (the six scored angles, Q) whose value is at most `limit`,
// as gradients with respect to vertex i written to grads[0..7); returns how many. The max-min
// step needs them all: raising the smallest angle of a sliver alone lowers its largest.
int MeasureComponents(TetMeasure m, const Vec3* p[4], int i, double limit, Vec3* grads);

// The measure of the tet, and (if grad) its gradient with respect to vertex i.
double MeasureTet(TetMeasure m, const Vec3* p[4], int i = -1, Vec3* grad = nullptr);

}  // namespace tetflow
