// The dihedral floor's test: the cosine of a tet's smallest dihedral angle. The geometric steps'
// guards and the topology step compare it with cos(floor), so that no move or operation makes
// the smallest angle around it smaller than min(what it was, the floor).
#pragma once

#include <algorithm>
#include <array>

#include "core/mesh/segmented_mesh.h"

namespace tetflow {

// cos(theta_e) = -N_k . N_l / (|N_k| |N_l|) for the outward normals N_k, N_l of the two faces at
// edge e; the largest over the six edges. Exact enough for a floor (the normals are cross
// products of edge vectors; a valid, non-degenerate tet is assumed, degenerate faces are skipped).
inline double SmallestDihedralCos(const std::array<Vec3, 4>& c) {
  static constexpr int kFace[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
  Vec3 n[4];
  double len[4];
  for (int k = 0; k < 4; ++k) {
    const Vec3& a = c[kFace[k][0]];
    n[k] = (c[kFace[k][1]] - a).cross(c[kFace[k][2]] - a);
    if (n[k].dot(c[k] - a) > 0) n[k] = -n[k];  // outward, whatever the tet's orientation
    len[k] = n[k].norm();
  }
  double worst = -1;
  for (int k = 0; k < 4; ++k)
    for (int l = k + 1; l < 4; ++l)
      if (len[k] > 0 && len[l] > 0) worst = std::max(worst, -n[k].dot(n[l]) / (len[k] * len[l]));
  return worst;
}

}  // namespace tetflow
