#include "core/topology/vertex_placement.h"

#include <algorithm>
#include <vector>

#include "core/mesh/orientation.h"
#include "core/topology/legality.h"

namespace tetflow::topology {
namespace {
// Steps after which a search that cannot reach what the caller needs gives up (measured on
// tetgen_regions_small's pipeline output: 5 keeps the result of 60 full steps at half the time).
constexpr int kProbe = 5;
// Tets this much above the worst at the start are left out of the first search.
constexpr double kActive = 0.3;
}  // namespace

double MaxMinVertexPosition(const std::vector<Vec3>& points, int32_t v, const Tet* tets, int n,
                            FlipMeasure measure, Vec3* pos, int max_iter, double want) {
  const Vec3 start = points[v];
  *pos = start;
  if (n <= 0) return kRefused;
  // Each tet as (v, a, b, c) by an even permutation (orientation kept), v's corner free.
  std::vector<Vec3> abc(3 * static_cast<size_t>(n));
  double mean = 0;
  for (int i = 0; i < n; ++i) {
    const Tet& t = tets[i];
    int k = 0;
    while (k < 4 && t[k] != v) ++k;
    if (k == 4) return kRefused;
    static constexpr int kEven[4][3] = {{1, 2, 3}, {0, 3, 2}, {3, 0, 1}, {2, 1, 0}};
    for (int j = 0; j < 3; ++j) {
      abc[3 * i + j] = points[t[kEven[k][j]]];
      mean += (abc[3 * i + j] - start).norm();
    }
    if (CertainOrientation(start, abc[3 * i], abc[3 * i + 1], abc[3 * i + 2]) <= 0)
      return kRefused;
  }
  mean /= 3.0 * n;
  // The minimum over the first `na` tets of `order` at x, stopping early once it cannot beat
  // `floor`. The worst ones are moved to the front, so that a rejected trial stops early.
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  int na = n;
  auto eval = [&](const Vec3& x, double floor, int* worst) {
    double q = 2.0;
    for (int j = 0; j < na; ++j) {
      const int i = order[j];
      const double qi = TetFlipMeasure(measure, x, abc[3 * i], abc[3 * i + 1], abc[3 * i + 2]);
      if (qi < q) {
        q = qi;
        if (worst) *worst = j;
        if (!(q > floor)) return q;
      }
    }
    return q;
  };
  static const Vec3 kAxes[6] = {Vec3(1, 0, 0), Vec3(-1, 0, 0), Vec3(0, 1, 0),
                                Vec3(0, -1, 0), Vec3(0, 0, 1), Vec3(0, 0, -1)};
  const double max_step = 0.25 * mean;
  const double stop = 1e-3 * mean;
  // The compass search over the first na tets from the start; returns the minimum reached.
  auto search = [&](Vec3* xp) {
    int worst = 0;  // position in `order`
    Vec3 x = start;
    double f = eval(x, -3.0, &worst);
    const double f0 = f;
    double step = max_step;
    for (int it = 0; it < max_iter && step > stop; ++it) {
      // Hopeless: twice the gain of the first steps would still not reach `want`.
      if (it == kProbe && f + 2 * (f - f0) < want) break;
      if (it == 3 * kProbe && f + (f - f0) < want) break;  // ... or the gain so far again
      // The worst tet to the front (the tets that were worst stay near it).
      std::swap(order[0], order[worst]);
      worst = 0;
      const int wi = order[0];
      // Directions: up the worst tet's own measure (forward differences, one tet: cheap), away
      // from its face opposite v (raises its height), then the six axes.
      const Vec3 *pa = &abc[3 * wi], *pb = pa + 1, *pc = pa + 2;
      const double h = 1e-6 * mean;
      const double q0 = TetFlipMeasure(measure, x, *pa, *pb, *pc);
      Vec3 grad;
      for (int k = 0; k < 3; ++k) {
        Vec3 xk = x;
        xk[k] += h;
        grad[k] = (TetFlipMeasure(measure, xk, *pa, *pb, *pc) - q0) / h;
      }
      const double glen = grad.norm();
      Vec3 nrm = (*pc - *pa).cross(*pb - *pa);
      const double len = nrm.norm();
      bool moved = false;
      for (int d = -2; d < 6 && !moved; ++d) {
        if (d == -2 && !(glen > 0)) continue;
        if (d == -1 && !(len > 0)) continue;
        const Vec3 dir = d == -2 ? Vec3(grad / glen) : d == -1 ? Vec3(nrm / len) : kAxes[d];
        const Vec3 y = x + step * dir;
        int w = worst;
        const double fy = eval(y, f, &w);
        if (fy > f) {
          x = y;
          f = fy;
          worst = w;  // eval scanned every tet (none was <= f)
          moved = true;
        }
      }
      step = moved ? std::min(2.0 * step, max_step) : 0.5 * step;
    }
    *xp = x;
    return f;
  };
  // First over the tets within kActive of the worst at the start only (the others, most of a
  // star, rarely matter: the search moves v by a fraction of its edges); when one of the others
  // ends below the minimum found, the search is redone over all.
  // (f_start is what eval(start, -3.0, nullptr) gives, from the same per-tet values.)
  std::vector<double> q_start(n);
  double f_start = 2.0;
  for (int i = 0; i < n; ++i) {
    q_start[i] = TetFlipMeasure(measure, start, abc[3 * i], abc[3 * i + 1], abc[3 * i + 2]);
    if (q_start[i] < f_start) f_start = q_start[i];
  }
  std::stable_partition(order.begin(), order.end(),
                        [&](int i) { return q_start[i] < f_start + kActive; });
  na = 0;
  while (na < n && q_start[order[na]] < f_start + kActive) ++na;
  Vec3 x;
  double f = search(&x);
  if (na < n) {
    na = n;
    if (eval(x, -3.0, nullptr) < f) f = search(&x);  // (a floor of f would stop at the worst)
  }
  for (int i = 0; i < n; ++i)
    if (CertainOrientation(x, abc[3 * i], abc[3 * i + 1], abc[3 * i + 2]) <= 0) return f_start;
  *pos = x;
  return f;
}

}  // namespace tetflow::topology
