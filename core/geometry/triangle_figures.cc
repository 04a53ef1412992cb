#include "core/geometry/triangle_figures.h"

#include <algorithm>
#include <array>
#include <cmath>

#include <omp.h>

#include "core/geometry/move_guard.h"

namespace tetflow {

TriangleFigureSet MeasureTriangleFigures(const std::vector<Vec3>& points, const std::vector<Tri>& tris) {
  TriangleFigureSet f;
  f.angle_histogram.assign(180, 0);
  const int64_t n = int64_t(tris.size());
  if (n == 0) return f;
  // Allocated before the parallel loop: its body does not allocate (nothing can throw in it).
  std::vector<double> q(n);
  const int threads = std::max(1, omp_get_max_threads());
  std::vector<std::array<int64_t, 180>> hist(threads);
  for (auto& h : hist) h.fill(0);
  double amin = 180, amax = 0;
#pragma omp parallel num_threads(threads) if (n > 4096) reduction(min : amin) reduction(max : amax)
  {
    std::array<int64_t, 180>& h = hist[omp_get_thread_num()];
#pragma omp for schedule(static)
    for (int64_t t = 0; t < n; ++t) {
      const Vec3 &a = points[tris[t][0]], &b = points[tris[t][1]], &c = points[tris[t][2]];
      q[t] = TriangleQuality(a, b, c);
      const Vec3* p[3] = {&a, &b, &c};
      for (int k = 0; k < 3; ++k) {
        const Vec3 u = *p[(k + 1) % 3] - *p[k], w = *p[(k + 2) % 3] - *p[k];
        // The angle at corner k, atan2(|u x w|, u . w): accurate near 0 and 180 degrees.
        const double ang = std::atan2(u.cross(w).norm(), u.dot(w)) * 180.0 / M_PI;
        amin = std::min(amin, ang), amax = std::max(amax, ang);
        h[std::clamp(int(ang), 0, 179)]++;
      }
    }
  }
  // Counts and extrema do not depend on the order; the sum is taken in triangle order.
  for (const auto& h : hist)
    for (int k = 0; k < 180; ++k) f.angle_histogram[k] += h[k];
  double qmin = 1e300, qsum = 0;
  for (int64_t t = 0; t < n; ++t) qmin = std::min(qmin, q[t]), qsum += q[t];
  f.q_min = qmin;
  f.q_avg = qsum / double(n);
  f.angle_min = amin;
  f.angle_max = amax;
  return f;
}

}  // namespace tetflow
