// Interface structure (paper §2.2): patches, curves, corners and vertex classes on meshes whose
// answer is known by construction.
#include <gtest/gtest.h>

#include "core/interfaces/interface_structure.h"
#include "core/io/mesh_io.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/orientation.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using testing::CubeGrid;

InterfaceStructure Build(const SegmentedMesh& m, double angle = 45) {
  auto nb = BuildTetNeighbors(m);
  EXPECT_TRUE(nb.ok());
  auto s = BuildInterfaceStructure(m, *nb, angle);
  EXPECT_TRUE(s.ok()) << s.status();
  return std::move(*s);
}

std::array<int, 4> CountClasses(const InterfaceStructure& s) {
  std::array<int, 4> c{};
  for (auto v : s.vertex_class) c[int(v)]++;
  return c;
}

TEST(InterfaceStructure, SingleLabelCubeHasCubeEdgesAsCurvesAndCornersFixed) {
  const int n = 4;
  SegmentedMesh m = CubeGrid(n);
  InterfaceStructure s = Build(m);
  ASSERT_EQ(s.patches.size(), 1u);  // the exterior of label 1, one connected patch
  EXPECT_EQ(s.triangles.size(), size_t(6 * n * n * 2));
  const auto c = CountClasses(s);
  EXPECT_EQ(c[int(VertexClass::kInterior)], (n - 1) * (n - 1) * (n - 1));
  EXPECT_EQ(c[int(VertexClass::kSurface)], 6 * (n - 1) * (n - 1));
  EXPECT_EQ(c[int(VertexClass::kCurve)], 12 * (n - 1));  // the cube edges: 90 degree folds
  EXPECT_EQ(c[int(VertexClass::kFixed)], 8);             // the cube corners
  EXPECT_EQ(s.curves.size(), 12u);
  for (const auto& cv : s.curves) {
    EXPECT_FALSE(cv.closed);
    EXPECT_EQ(cv.vertices.size(), size_t(n + 1));
    EXPECT_EQ(s.vertex_class[cv.vertices.front()], VertexClass::kFixed);
    EXPECT_EQ(s.vertex_class[cv.vertices.back()], VertexClass::kFixed);
  }
  // A feature angle above 90 degrees: no curve, and the corners are surface vertices.
  InterfaceStructure flat = Build(m, 100);
  EXPECT_TRUE(flat.curves.empty());
  EXPECT_EQ(CountClasses(flat)[int(VertexClass::kFixed)], 0);
}

TEST(InterfaceStructure, TrianglesPointFromHiIntoLo) {
  SegmentedMesh m = CubeGrid(4, [](int i, int, int) { return i < 2 ? 1 : 2; });
  InterfaceStructure s = Build(m);
  for (size_t t = 0; t < s.triangles.size(); ++t) {
    const auto [lo, hi] = s.triangle_labels[t];
    ASSERT_LT(lo, hi);
    const int32_t tet = s.triangle_tet[t];
    ASSERT_EQ(m.labels[tet], hi);
    // The hi tet's fourth vertex lies behind the triangle's normal.
    int32_t other = -1;
    for (int32_t v : m.tets[tet])
      if (v != s.triangles[t][0] && v != s.triangles[t][1] && v != s.triangles[t][2]) other = v;
    const Tri& tr = s.triangles[t];
    EXPECT_EQ(CertainOrientation(m.points[tr[0]], m.points[tr[1]], m.points[tr[2]], m.points[other]), -1);
  }
}

TEST(InterfaceStructure, TwoLabelsMeetAlongClosedCurveOnTheBoundary) {
  // Wide enough that each half of a cube edge along x has kMinFeatureEdges (3) edges.
  const int n = 6;
  SegmentedMesh m = CubeGrid(n, [](int i, int, int) { return i < 3 ? 1 : 2; });
  InterfaceStructure s = Build(m);
  // Patches: (1,2) on the plane x = 3, (0,1) and (0,2) around it.
  ASSERT_EQ(s.patches.size(), 3u);
  int inner = -1;
  for (size_t p = 0; p < s.patches.size(); ++p)
    if (s.patches[p].lo == 1 && s.patches[p].hi == 2) inner = int(p);
  ASSERT_GE(inner, 0);
  for (size_t v = 0; v < m.points.size(); ++v) {
    const Vec3& x = m.points[v];
    const bool on_plane = x.x() == 3;
    const bool on_boundary = x.minCoeff() == 0 || x.maxCoeff() == n;
    if (on_plane && !on_boundary) {
      EXPECT_EQ(s.vertex_class[v], VertexClass::kSurface) << v;
      EXPECT_EQ(s.vertex_patch[v], inner);
    }
    if (on_plane && on_boundary) {
      // The square where the interface meets the cube: curve, except where it crosses cube
      // edges (y, z in {0, n}): there three curves meet, a corner.
      const bool cube_edge = (x.y() == 0 || x.y() == n) && (x.z() == 0 || x.z() == n);
      EXPECT_EQ(s.vertex_class[v], cube_edge ? VertexClass::kFixed : VertexClass::kCurve) << x.transpose();
    }
  }
  EXPECT_TRUE(s.is_curve_edge(3, 3 + (n + 1)));  // (3,0,0)-(3,1,0): the interface on the face z=0
}

TEST(InterfaceStructure, SurfaceOnlyMeshGivesTheSameClasses) {
  SegmentedMesh m = CubeGrid(4, [](int i, int j, int) { return i < 2 ? 1 : (j < 2 ? 2 : 3); });
  InterfaceStructure s = Build(m);
  SegmentedMesh surf;
  surf.points = m.points;
  for (size_t t = 0; t < s.triangles.size(); ++t) {
    surf.triangles.push_back(s.triangles[t]);
    surf.triangle_labels.push_back(1000 * s.triangle_labels[t][0] + s.triangle_labels[t][1]);
  }
  ASSERT_TRUE(surf.is_surface_only());
  auto ss = BuildSurfaceInterfaceStructure(surf, 45);
  ASSERT_TRUE(ss.ok()) << ss.status();
  EXPECT_EQ(ss->patches.size(), s.patches.size());
  EXPECT_EQ(ss->curves.size(), s.curves.size());
  for (size_t v = 0; v < m.points.size(); ++v) {
    // Vertices inside label 1 have no triangle in the surface mesh: interior there as well.
    EXPECT_EQ(ss->vertex_class[v], s.vertex_class[v]) << v;
  }
}

TEST(InterfaceStructure, CorpusPoly52CornersMatchTheChecker) {
  CORPUS_OR_SKIP(path, "poly52_small.mesh");
  auto m = ReadMesh(path);
  ASSERT_TRUE(m.ok()) << m.status();
  // Label-pair curves only (feature angle 180): the corpus README counts 300 corners and
  // 282 label pairs for this mesh.
  InterfaceStructure s = Build(*m, 180);
  EXPECT_EQ(CountClasses(s)[int(VertexClass::kFixed)], 300);
  std::set<std::pair<int, int>> pairs;
  for (const auto& p : s.patches) pairs.insert({p.lo, p.hi});
  EXPECT_EQ(pairs.size(), 282u);
}

}  // namespace
}  // namespace tetflow
