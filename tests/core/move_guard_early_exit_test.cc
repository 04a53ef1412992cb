// The guard's early exits answer exactly what the full computations answer: PatchWithin (the
// closest-point walk stopped at the first triangle within the distance) against ClosestOnPatch,
// and WorstQualityAt's reject_below against the full scan.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/geometry/move_guard.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using testing::CubeGrid;

// A voxel ball: its interface is a staircase (folded patches, many local directions).
int Ball(int i, int j, int k) {
  const double x = i + 0.5 - 4, y = j + 0.5 - 4, z = k + 0.5 - 4;
  return x * x + y * y + z * z < 9 ? 2 : 1;
}

TEST(MoveGuardEarlyExit, PatchWithinAgreesWithTheFullWalk) {
  SegmentedMesh m = CubeGrid(8, Ball);
  auto c = MakeGeomContext(m, 45, 0.3, 0.0, 1);
  ASSERT_TRUE(c.ok()) << c.status();
  GeomContext& ctx = *c;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-0.8, 0.8);
  int checked = 0, within = 0, beyond = 0;
  for (size_t v = 0; v < m.points.size(); ++v) {
    if (ctx.iface.vertex_class[v] != VertexClass::kSurface) continue;
    for (int trial = 0; trial < 4; ++trial) {
      const Vec3 p = m.points[v] + Vec3(u(rng), u(rng), u(rng));
      int32_t h_full = ctx.hint[v];
      const double d2 = (ctx.original.ClosestOnPatch(ctx.orig_patch[v], p, &h_full) - p).squaredNorm();
      for (double r : {0.05, 0.2, 0.5, 1.0}) {
        int32_t h = ctx.hint[v];
        const bool w = ctx.original.PatchWithin(ctx.orig_patch[v], p, r * r, &h);
        EXPECT_EQ(w, d2 <= r * r) << "vertex " << v << " r " << r << " d " << std::sqrt(d2);
        ++checked;
        (w ? within : beyond) += 1;
      }
    }
  }
  EXPECT_GT(checked, 1000);
  EXPECT_GT(within, 100);  // both answers occur
  EXPECT_GT(beyond, 100);
}

TEST(MoveGuardEarlyExit, RejectBelowAnswersLikeTheFullScan) {
  SegmentedMesh m = CubeGrid(4, Ball);
  auto c = MakeGeomContext(m, 45, 0.3, 0.0, 1);
  ASSERT_TRUE(c.ok()) << c.status();
  const GeomContext& ctx = *c;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.45, 0.45);
  int rejected = 0, kept = 0;
  for (size_t v = 0; v < m.points.size(); ++v) {
    const Vec3 p = m.points[v] + Vec3(u(rng), u(rng), u(rng));
    bool valid_full, valid_cut;
    int bad_full = 0, bad_cut = 0;
    const double q = WorstQualityAt(ctx, int32_t(v), p, &valid_full, &bad_full);
    for (double floor : {0.05, 0.2, 0.4}) {
      const double qc = WorstQualityAt(ctx, int32_t(v), p, &valid_cut, &bad_cut, floor);
      EXPECT_EQ(valid_cut, valid_full && q >= floor) << "vertex " << v;
      if (valid_cut) {
        EXPECT_EQ(qc, q);
        EXPECT_EQ(bad_cut, bad_full);
        ++kept;
      } else if (valid_full) {
        ++rejected;
      }
    }
  }
  EXPECT_GT(rejected, 10);
  EXPECT_GT(kept, 10);
}

}  // namespace
}  // namespace tetflow
