// File triangles follow the tets after a change of connectivity.
#include "gtest/gtest.h"
#include "core/mesh/file_triangles.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

// Two tets sharing face (0 1 2), labels 1 and 2: the shared face is an interface.
SegmentedMesh TwoTets() {
  SegmentedMesh m;
  m.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0.2, 0.2, 1), Vec3(0.2, 0.2, -1)};
  m.tets = {{0, 1, 2, 3}, {0, 2, 1, 4}};
  m.labels = {1, 2};
  return m;
}

TEST(FileTriangles, UnchangedMeshKeepsItsTrianglesExactly) {
  SegmentedMesh m = TwoTets();
  m.triangles = {{0, 1, 2}, {0, 1, 3}};
  m.triangle_labels = {12, 7};
  EXPECT_EQ(RefreshFileTriangles(m), 0u);
  EXPECT_EQ(m.triangles, (std::vector<Tri>{{0, 1, 2}, {0, 1, 3}}));
  EXPECT_EQ(m.triangle_labels, (std::vector<int32_t>{12, 7}));
}

TEST(FileTriangles, StaleTriangleIsDroppedAndPatchesAreCompleted) {
  SegmentedMesh m = TwoTets();
  // (0 1 4): exterior face of label 2, ref 5; (1 2 3): exterior face of label 1, ref 9;
  // (2 1 0): the 1|2 interface, ref 12; (0 3 4): not a face (stale, as after a flip).
  m.triangles = {{0, 1, 4}, {1, 2, 3}, {2, 1, 0}, {0, 3, 4}};
  m.triangle_labels = {5, 9, 12, 12};
  EXPECT_EQ(RefreshFileTriangles(m), 1u);
  // The three faces kept in file order, then the other exterior faces of the pairs (0,1) and
  // (0,2), which the file listed partly: 2 more of each tet.
  ASSERT_EQ(m.triangles.size(), 7u);
  EXPECT_EQ(m.triangles[0], (Tri{0, 1, 4}));
  EXPECT_EQ(m.triangles[2], (Tri{2, 1, 0}));
  EXPECT_EQ(m.triangle_labels, (std::vector<int32_t>{5, 9, 12, 9, 9, 5, 5}));
}

TEST(FileTriangles, NewInterfaceFacesGetTheirPairsRef) {
  // A 2x1x1 grid of Kuhn cubes with labels 1 | 2: the plane x = 1 holds 2 interface triangles.
  SegmentedMesh m = testing::CubeGrid(2, [](int i, int, int) { return i == 0 ? 1 : 2; });
  // The file lists one interface face correctly and one bogus triangle of the same pair.
  Tri good{-1, -1, -1};
  for (size_t t = 0; t < m.tets.size() && good[0] < 0; ++t)
    for (int f = 0; f < 4; ++f) {
      const Tet& v = m.tets[t];
      const auto& fv = kTetFaces[f];
      bool on_plane = true;
      for (int k = 0; k < 3; ++k) on_plane &= m.points[v[fv[k]]].x() == 1.0;
      if (on_plane) {
        good = {v[fv[0]], v[fv[1]], v[fv[2]]};
        break;
      }
    }
  ASSERT_GE(good[0], 0);
  m.triangles = {good, {0, 1, 2}};
  m.triangle_labels = {120, 120};
  EXPECT_EQ(RefreshFileTriangles(m), 1u);
  // All 8 triangles of the plane x = 1 (2x2 squares, 2 each) are now listed with ref 120.
  ASSERT_EQ(m.triangles.size(), 8u);
  EXPECT_EQ(m.triangles[0], good);
  for (size_t i = 0; i < m.triangles.size(); ++i) {
    EXPECT_EQ(m.triangle_labels[i], 120);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(m.points[m.triangles[i][k]].x(), 1.0);
  }
}

}  // namespace
}  // namespace tetflow
