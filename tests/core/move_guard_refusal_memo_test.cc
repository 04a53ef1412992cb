// RefusalMemo answers "refused again" only for a refused displacement asked again with nothing
// around the vertex moved, and then TryMove does refuse it again.
#include <gtest/gtest.h>

#include "core/geometry/move_guard.h"
#include "core/geometry/refusal_memo.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using testing::CubeGrid;

TEST(RefusalMemo, RemembersOnlyWhatTryMoveWouldRefuseAgain) {
  SegmentedMesh m = CubeGrid(4, [](int i, int, int) { return i < 2 ? 1 : 2; });
  auto c = MakeGeomContext(m, 45, 0.3, 0.1, 1);
  ASSERT_TRUE(c.ok()) << c.status();
  GeomContext& ctx = *c;
  RefusalMemo memo(ctx);
  int refused = 0, accepted = 0;
  int s = 0;  // sweep numbers increase from vertex to vertex: what happened before is older
  for (size_t vi = 0; vi < m.points.size(); ++vi) {
    const int32_t v = int32_t(vi);
    if (ctx.iface.vertex_class[v] != VertexClass::kSurface || m.points[v].x() != 2) continue;
    // Across the grid along the plane (three trials, the shortest 1.5 edges): each inverts a tet.
    const Vec3 far(0, 3.0, 2.5);
    s += 3;
    ASSERT_FALSE(memo.Refused(ctx, v, far, s));
    const Vec3 x0 = m.points[v];
    EXPECT_EQ(TryMove(ctx, v, far, Constraint::kProjectKeepVolume, Acceptance::kFloor, 2), 0);
    memo.Record(v, far, s, false);
    EXPECT_TRUE(memo.Refused(ctx, v, far, s + 1));
    EXPECT_FALSE(memo.Refused(ctx, v, 0.5 * far, s + 1));  // another displacement: not known
    EXPECT_EQ(TryMove(ctx, v, far, Constraint::kProjectKeepVolume, Acceptance::kFloor, 2), 0);
    EXPECT_EQ(m.points[v], x0);
    ++refused;
    // A neighbour (a vertex of one of v's tets) moves later: v must be tried again.
    int32_t u = -1;
    for (int32_t t : ctx.vt.of(v))
      for (int32_t w : m.tets[t])
        if (w != v && ctx.movable(w)) u = w;
    ASSERT_GE(u, 0);
    memo.Record(u, Vec3(0.01, 0, 0), s + 1, true);
    EXPECT_FALSE(memo.Refused(ctx, v, far, s + 1));
    // A small move along the plane is accepted; v's own move clears its refusal.
    const Vec3 small(0, 0.05, 0.02);
    if (TryMove(ctx, v, small, Constraint::kProjectKeepVolume, Acceptance::kFloor) > 0) {
      memo.Record(v, small, s + 2, true);
      EXPECT_FALSE(memo.Refused(ctx, v, small, s + 2));
      ++accepted;
    }
  }
  EXPECT_GT(refused, 0);
  EXPECT_GT(accepted, 0);
}

}  // namespace
}  // namespace tetflow
