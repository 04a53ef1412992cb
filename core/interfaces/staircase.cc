#include "core/interfaces/staircase.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "core/parallel/sorted_in_parallel.h"

namespace tetflow {

StaircaseMeasure MeasureStaircase(const std::vector<Vec3>& points, const InterfaceStructure& iface,
                                  double fold_deg) {
  StaircaseMeasure m;
  const double cos_fold = std::cos(fold_deg * M_PI / 180.0);
  // The pairs are distinct (one per triangle and edge): sorted in parallel, the same sequence.
  const int32_t nt = int32_t(iface.triangles.size());
  std::vector<std::pair<uint64_t, int32_t>> et(size_t(nt) * 3);
#pragma omp parallel for schedule(static) if (nt > 16384)
  for (int32_t t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k)
      et[size_t(t) * 3 + k] = {EdgeKey(iface.triangles[t][k], iface.triangles[t][(k + 1) % 3]), t};
  SortInParallel(et);
  auto normal = [&](int32_t t) {
    const Tri& tr = iface.triangles[t];
    return Vec3((points[tr[1]] - points[tr[0]]).cross(points[tr[2]] - points[tr[0]]));
  };
  for (size_t i = 0; i < et.size();) {
    size_t j = i;
    while (j < et.size() && et[j].first == et[i].first) ++j;
    if (j - i == 2) {
      const int32_t a = et[i].second, b = et[i + 1].second;
      const int32_t u = int32_t(et[i].first >> 32), w = int32_t(et[i].first & 0xffffffffu);
      if (iface.triangle_patch[a] == iface.triangle_patch[b] && !iface.is_curve_edge(u, w)) {
        ++m.patch_edges;
        const Vec3 na = normal(a), nb = normal(b);
        const double l = na.norm() * nb.norm();
        if (l > 0 && na.dot(nb) < cos_fold * l) ++m.folded_edges;
      }
    }
    i = j;
  }
  return m;
}

}  // namespace tetflow
