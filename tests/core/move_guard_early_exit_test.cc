// The guard's early exits answer exactly what the full computations answer: PatchWithin (the
// closest-point walk stopped at the first triangle within the distance) against ClosestOnPatch,
// ClosestOnPatch (bounding spheres, precomputed rings) against the plain greedy walk, and
// WorstQualityAt's reject_below against the full scan.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <utility>
#include <vector>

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

// The plain greedy walk: from the hint, the closest (then lowest-numbered) of the current triangle
// and the triangles of `patch` sharing a corner with it, until none is closer (at most 16 rounds).
std::pair<Vec3, int32_t> PlainWalk(const OriginalInterface& o, const std::vector<std::vector<int32_t>>& vtris,
                                   int32_t patch, const Vec3& p, int32_t hint) {
  auto closest = [&](int32_t t) {
    const Tri& tr = o.triangles()[t];
    return ClosestPointOnTriangle(p, o.points()[tr[0]], o.points()[tr[1]], o.points()[tr[2]]);
  };
  int32_t best = hint;
  Vec3 q = closest(best);
  double d = (q - p).squaredNorm();
  for (int round = 0; round < 16; ++round) {
    const int32_t start = best;
    for (int32_t corner : o.triangles()[start])
      for (int32_t t : vtris[corner]) {
        if (o.triangle_patch()[t] != patch) continue;
        const Vec3 qt = closest(t);
        const double dt = (qt - p).squaredNorm();
        if (dt < d || (dt == d && t < best)) best = t, q = qt, d = dt;
      }
    if (best == start) break;
  }
  return {q, best};
}

// The ball cut in two materials: three patches meeting at a curve.
int HalfBalls(int i, int j, int k) {
  const int l = Ball(i, j, k);
  return l == 2 && i < 4 ? 3 : l;
}

TEST(MoveGuardEarlyExit, ClosestOnPatchIsThePlainWalk) {
  SegmentedMesh m = CubeGrid(8, HalfBalls);
  auto c = MakeGeomContext(m, 45, 0.3, 0.0, 1);
  ASSERT_TRUE(c.ok()) << c.status();
  const GeomContext& ctx = *c;
  const OriginalInterface& o = ctx.original;
  std::vector<std::vector<int32_t>> vtris(o.points().size());
  for (int32_t t = 0; t < int32_t(o.triangles().size()); ++t)
    for (int32_t v : o.triangles()[t]) vtris[v].push_back(t);
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  int checked = 0, moved = 0, foreign = 0;
  for (size_t v = 0; v < m.points.size(); ++v) {
    if (ctx.iface.vertex_class[v] != VertexClass::kSurface) continue;
    const int32_t patch = ctx.orig_patch[v];
    for (int trial = 0; trial < 4; ++trial) {
      const Vec3 p = m.points[v] + Vec3(u(rng), u(rng), u(rng));
      // The vertex's own hint, and (where there is one) a hint on another patch.
      std::vector<int32_t> hints = {ctx.hint[v]};
      for (int32_t t : vtris[v])
        for (int32_t w : o.triangles()[t])
          for (int32_t x : vtris[w])
            if (o.triangle_patch()[x] != patch && hints.size() < 2) hints.push_back(x);
      for (int32_t h0 : hints) {
        int32_t h = h0;
        const Vec3 q = o.ClosestOnPatch(patch, p, &h);
        const auto [q_ref, h_ref] = PlainWalk(o, vtris, patch, p, h0);
        EXPECT_EQ(h, h_ref) << "vertex " << v;
        EXPECT_EQ(q, q_ref) << "vertex " << v;
        ++checked;
        moved += h != h0;
        foreign += h0 != ctx.hint[v];
      }
    }
  }
  EXPECT_GT(checked, 1000);
  EXPECT_GT(moved, 100);  // walks of several rounds occur
  EXPECT_GT(foreign, 100);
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
