// TrianglesStayClose for curve vertices: the interface triangles a curve vertex pulls along are
// judged against the input patch of one of their surface vertices, so a move that keeps the vertex
// near its curve but takes its triangles off their patches is refused, and a slide along the
// curve on flat patches is not.
#include <gtest/gtest.h>

#include "core/geometry/move_guard.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

// Four labels around the vertical line x = y = 3: a triple (here quadruple) curve between four
// flat patches, with corners where it meets the box.
int Quadrants(int i, int j, int) { return 1 + (i < 3 ? 1 : 0) + (j < 3 ? 2 : 0); }

TEST(MoveGuardCurveTriangles, RefusesTrianglesLeavingTheirPatchAcceptsSlidesAlongTheCurve) {
  SegmentedMesh m = testing::CubeGrid(6, Quadrants);
  const double max_distance = 0.1;
  auto c = MakeGeomContext(m, 45, max_distance, 0.0, 1);
  ASSERT_TRUE(c.ok()) << c.status();
  GeomContext& ctx = *c;
  int curve_vertices = 0;
  for (size_t v = 0; v < m.points.size(); ++v) {
    const Vec3& x = m.points[v];
    if (x.x() != 3 || x.y() != 3 || x.z() <= 0 || x.z() >= 6) continue;
    ASSERT_EQ(ctx.iface.vertex_class[v], VertexClass::kCurve) << "vertex " << v << " at z " << x.z();
    ++curve_vertices;
    const int32_t vi = int32_t(v);
    // Along the curve: its triangles stay in their planes.
    EXPECT_TRUE(TrianglesStayClose(ctx, vi, x + Vec3(0, 0, 0.3)));
    // Off the curve diagonally by 0.5: the midpoint towards a neighbour on the plane x = 3 is
    // 0.25 from that plane, past 1.5 max_distance.
    EXPECT_FALSE(TrianglesStayClose(ctx, vi, x + Vec3(0.5, 0.5, 0)));
    // A small offset, within the limit, is accepted.
    EXPECT_TRUE(TrianglesStayClose(ctx, vi, x + Vec3(0.05, 0.05, 0)));
  }
  EXPECT_EQ(curve_vertices, 5);
}

}  // namespace
}  // namespace tetflow
