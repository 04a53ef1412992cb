// Robust sign of a tet's volume (orientation), with the tolerance stated.
#pragma once

#include <cmath>
#include <limits>

#include "core/mesh/segmented_mesh.h"

namespace tetflow {

// 6 x signed volume: det(b-a, c-a, d-a). Positive for a positively oriented tet.
inline double Orient3d(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  const Vec3 u = b - a, v = c - a, w = d - a;
  return u.dot(v.cross(w));
}

// Sign of Orient3d that is certain in floating point: +1 or -1 when the computed
// determinant exceeds Shewchuk's forward error bound for orient3d,
//   |det| > (7 + 56 eps) eps * permanent,
// (with the permanent taken over the differences, as in his orient3dfast filter)
// and 0 when the sign cannot be certified, which callers treat as degenerate. This is
// conservative for every use in tetflow: an uncertain tet is never accepted as positive.
inline int CertainOrientation(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  const Vec3 u = b - a, v = c - a, w = d - a;
  const double m1 = v.y() * w.z(), m2 = v.z() * w.y();
  const double n1 = v.z() * w.x(), n2 = v.x() * w.z();
  const double p1 = v.x() * w.y(), p2 = v.y() * w.x();
  const double det = u.x() * (m1 - m2) + u.y() * (n1 - n2) + u.z() * (p1 - p2);
  const double permanent = std::abs(u.x()) * (std::abs(m1) + std::abs(m2)) +
                           std::abs(u.y()) * (std::abs(n1) + std::abs(n2)) +
                           std::abs(u.z()) * (std::abs(p1) + std::abs(p2));
  constexpr double eps = std::numeric_limits<double>::epsilon() / 2;  // unit roundoff
  // Bound for the differences b-a etc. being rounded too: a generous factor of 2 on
  // Shewchuk's errboundA covers the three subtractions.
  constexpr double kErrBound = 2.0 * (7.0 + 56.0 * eps) * eps;
  if (det > kErrBound * permanent) return 1;
  if (-det > kErrBound * permanent) return -1;
  return 0;
}

}  // namespace tetflow
