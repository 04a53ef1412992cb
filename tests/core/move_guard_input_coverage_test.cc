// InputStaysCovered, the input-to-output half of the move guard's interface test: a vertex that
// slides along its curve or patch stays on the input, but where the input bends, the new chords
// cut the bend off and leave the input's vertex there farther from the output than the limit.
// TrianglesStayClose's output-to-input test alone accepts these slides (every point of the new
// triangles is near the input); the converse refuses them, and still accepts slides where the
// input is flat or straight.
#include <cmath>

#include <gtest/gtest.h>

#include "core/geometry/input_coverage.h"
#include "core/geometry/move_guard.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

// A right angle of the folds is no feature here: the bends below are inside one patch or along
// one curve, as on a rounded mesher edge.
constexpr double kFeatureAngle = 120;
constexpr double kMaxDistance = 0.3;                        // the guard's limit is 1.5 x this
constexpr double kLimit2 = (1.5 * kMaxDistance) * (1.5 * kMaxDistance);

int32_t VertexAt(const SegmentedMesh& m, const Vec3& x) {
  for (size_t v = 0; v < m.points.size(); ++v)
    if ((m.points[v] - x).norm() < 1e-12) return int32_t(v);
  return -1;
}

double PointSegmentDistance(const Vec3& y, const Vec3& a, const Vec3& b) {
  return (ClosestPointOnSegment(y, a, b) - y).norm();
}

// Three labels around a triple curve that turns twice by a right angle: up x = y = 3 to z = 3,
// along x to (4, 3, 3), then up x = 4.
int KinkedTriple(int i, int j, int k) {
  if (i >= 3 + (k >= 3 ? 1 : 0)) return 3;
  return j < 3 ? 1 : 2;
}

TEST(MoveGuardInputCoverage, CurveSlidePastAKinkIsRefusedAlongAStraightPartAccepted) {
  SegmentedMesh m = testing::CubeGrid(6, KinkedTriple);
  auto c = MakeGeomContext(m, kFeatureAngle, kMaxDistance, 0.0, 1);
  ASSERT_TRUE(c.ok()) << c.status();
  GeomContext& ctx = *c;
  const Vec3 kink(3, 3, 3), below(3, 3, 2), along(4, 3, 3);
  const int32_t v = VertexAt(m, kink);
  ASSERT_GE(v, 0);
  ASSERT_EQ(ctx.iface.vertex_class[v], VertexClass::kCurve);
  ASSERT_TRUE(ctx.iface.is_curve_edge(v, VertexAt(m, below)));
  ASSERT_TRUE(ctx.iface.is_curve_edge(v, VertexAt(m, along)));

  // Sliding the kink vertex 0.6 along the curve keeps it on the curve, but the chord from its
  // neighbour below passes 0.51 from the input's kink: past the limit of 0.45.
  const Vec3 slid = kink + Vec3(0.6, 0, 0);
  ASSERT_GT(PointSegmentDistance(kink, below, slid), 1.5 * kMaxDistance + 0.05);
  EXPECT_FALSE(InputStaysCovered(ctx, v, slid, kLimit2));
  EXPECT_FALSE(TrianglesStayClose(ctx, v, slid));
  // 0.2 along: the chord passes 0.2 from the kink, within the limit.
  const Vec3 near = kink + Vec3(0.2, 0, 0);
  ASSERT_LT(PointSegmentDistance(kink, below, near), 1.5 * kMaxDistance - 0.2);
  EXPECT_TRUE(InputStaysCovered(ctx, v, near, kLimit2));
  EXPECT_TRUE(TrianglesStayClose(ctx, v, near));

  // On the straight part below, a slide as long leaves the input on the chords.
  const int32_t w = VertexAt(m, Vec3(3, 3, 1));
  ASSERT_GE(w, 0);
  ASSERT_EQ(ctx.iface.vertex_class[w], VertexClass::kCurve);
  EXPECT_TRUE(InputStaysCovered(ctx, w, Vec3(3, 3, 1.6), kLimit2));
  EXPECT_TRUE(TrianglesStayClose(ctx, w, Vec3(3, 3, 1.6)));
}

// Two labels: label 2 is the block x >= 3, z >= 3, so the interface folds by a right angle
// along the line x = z = 3 (a ridge inside one patch, no feature curve at this feature angle).
int FoldedBlock(int i, int, int k) { return i >= 3 && k >= 3 ? 2 : 1; }

TEST(MoveGuardInputCoverage, SurfaceSlideOffARidgeIsRefusedOnAFlatPartAccepted) {
  SegmentedMesh m = testing::CubeGrid(6, FoldedBlock);
  auto c = MakeGeomContext(m, kFeatureAngle, kMaxDistance, 0.0, 1);
  ASSERT_TRUE(c.ok()) << c.status();
  GeomContext& ctx = *c;
  const Vec3 ridge(3, 3, 3);
  const int32_t v = VertexAt(m, ridge);
  ASSERT_GE(v, 0);
  ASSERT_EQ(ctx.iface.vertex_class[v], VertexClass::kSurface);

  // Up the face x = 3 by `t`: on the patch, but the fan no longer reaches the ridge point.
  for (double t : {0.7, 0.9}) {
    const Vec3 slid = ridge + Vec3(0, 0, t);
    EXPECT_FALSE(InputStaysCovered(ctx, v, slid, kLimit2)) << "slide " << t;
    EXPECT_FALSE(TrianglesStayClose(ctx, v, slid)) << "slide " << t;
  }
  EXPECT_TRUE(InputStaysCovered(ctx, v, ridge + Vec3(0, 0, 0.2), kLimit2));

  // On the flat face z = 3, a slide as long keeps the input under the fan.
  const int32_t u = VertexAt(m, Vec3(5, 3, 3));
  ASSERT_GE(u, 0);
  ASSERT_EQ(ctx.iface.vertex_class[u], VertexClass::kSurface);
  EXPECT_TRUE(InputStaysCovered(ctx, u, Vec3(4.2, 3, 3), kLimit2));
  EXPECT_TRUE(InputStaysCovered(ctx, u, Vec3(5, 3.8, 3), kLimit2));
}

}  // namespace
}  // namespace tetflow
