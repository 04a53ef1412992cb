#include "core/mesh/example_meshes.h"

#include <algorithm>
#include <cmath>

#include "core/mesh/orientation.h"

namespace tetflow {
namespace {

// splitmix64: a fixed, portable generator, so the example is the same on every machine.
uint64_t SplitMix(uint64_t& state) {
  uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}
double Uniform(uint64_t& state) {  // in [-1, 1)
  return static_cast<double>(SplitMix(state) >> 11) * 0x1.0p-52 - 1.0;
}

int PhantomLabel(double x, double y, double z) {
  const double dx = x - 0.5, dy = y - 0.5, dz = z - 0.5;
  if (dx * dx + dy * dy + dz * dz < 0.3 * 0.3) return 2;
  if (x > 0.7 && y > 0.15 && y < 0.45 && z > 0.2 && z < 0.8) return 3;
  return 1;
}

}  // namespace

SegmentedMesh MakeLabeledGrid(int n, double h, const std::function<int(int, int, int)>& label) {
  SegmentedMesh m;
  auto id = [n](int i, int j, int k) { return (k * (n + 1) + j) * (n + 1) + i; };
  for (int k = 0; k <= n; ++k)
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) m.points.emplace_back(i * h, j * h, k * h);
  const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const int l = label ? label(i, j, k) : 1;
        for (const auto& p : perms) {
          int c[3] = {i, j, k};
          Tet t;
          t[0] = id(c[0], c[1], c[2]);
          for (int s = 0; s < 3; ++s) {
            c[p[s]] += 1;
            t[s + 1] = id(c[0], c[1], c[2]);
          }
          if (Orient3d(m.points[t[0]], m.points[t[1]], m.points[t[2]], m.points[t[3]]) < 0)
            std::swap(t[2], t[3]);
          m.tets.push_back(t);
          m.labels.push_back(l);
        }
      }
  return m;
}

SegmentedMesh MakeVoxelPhantom(const PhantomOptions& o) {
  const int n = std::max(1, o.n);
  const double h = 1.0 / n;
  SegmentedMesh m = MakeLabeledGrid(n, h, [h](int i, int j, int k) {
    return PhantomLabel((i + 0.5) * h, (j + 0.5) * h, (k + 0.5) * h);
  });
  auto id = [n](int i, int j, int k) { return (k * (n + 1) + j) * (n + 1) + i; };
  if (o.jitter > 0) {
    // Kuhn tets of a unit cube stay positive for moves below 1/6 of the voxel size per
    // coordinate (a conservative bound); larger requests are clamped to it.
    const double amp = std::min(o.jitter, 0.16) * h;
    uint64_t state = o.seed;
    for (int k = 0; k <= n; ++k)
      for (int j = 0; j <= n; ++j)
        for (int i = 0; i <= n; ++i) {
          Vec3& p = m.points[id(i, j, k)];
          const Vec3 d(Uniform(state), Uniform(state), Uniform(state));
          if (i > 0 && i < n) p.x() += amp * d.x();
          if (j > 0 && j < n) p.y() += amp * d.y();
          if (k > 0 && k < n) p.z() += amp * d.z();
        }
  }
  return m;
}

}  // namespace tetflow
