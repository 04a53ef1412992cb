// The checkers the suite relies on are shown to catch what they look for: ComputeStats' inverted
// count, CompareTopology().Violations() and the independent checker of tests/support, each given
// a mesh with the defect (the other tests only ever see them report nothing).
#include <gtest/gtest.h>

#include <string>

#include "core/interfaces/interface_structure.h"
#include "core/mesh/adjacency.h"
#include "core/quality/stats.h"
#include "core/topology/invariants.h"
#include "support/independent_check.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using testing::CheckIndependently;
using testing::CubeGrid;
using testing::InterfaceDistanceOverH;

int TwoLabels(int i, int, int) { return i < 2 ? 1 : 2; }

// An interior vertex of the grid (all coordinates in 1..n-1) and one on the label interface x = 2.
int32_t VertexAt(const SegmentedMesh& m, const Vec3& p) {
  for (size_t i = 0; i < m.points.size(); ++i)
    if ((m.points[i] - p).norm() < 1e-12) return int32_t(i);
  ADD_FAILURE() << "no vertex at " << p.transpose();
  return 0;
}

// ---- QualityStats.inverted

TEST(CheckersCatch, ComputeStatsCountsAnInvertedAndAZeroVolumeTet) {
  SegmentedMesh m = CubeGrid(2);
  ASSERT_EQ(ComputeStats(m).inverted, 0);
  std::swap(m.tets[3][0], m.tets[3][1]);  // same faces, negative orientation
  QualityStats s = ComputeStats(m);
  EXPECT_EQ(s.inverted, 1);
  EXPECT_LT(s.q_min, 0);
  EXPECT_EQ(s.q_bins[0], 1);  // Q < 0 counts in the first bin
  SegmentedMesh flat;  // four points of the plane z = 0, exactly: volume 0
  flat.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(1, 1, 0)};
  flat.tets = {{0, 1, 2, 3}};
  flat.labels = {1};
  EXPECT_EQ(ComputeStats(flat).inverted, 1);
  EXPECT_EQ(CheckIndependently(flat).inverted, 1);
}

TEST(CheckersCatch, ComputeStatsCountsTetsInvertedByAMovedVertex) {
  SegmentedMesh m = CubeGrid(3);
  const int32_t v = VertexAt(m, Vec3(1, 1, 1));
  m.points[v] = Vec3(2.6, 2.6, 2.6);  // across the cube's far corner: its star folds over
  const QualityStats s = ComputeStats(m);
  EXPECT_GT(s.inverted, 0);
  EXPECT_EQ(s.inverted, CheckIndependently(m).inverted);  // the two agree on the count
}

// ---- CompareTopology().Violations()

struct Compared {
  std::string violations;
  topology::InvariantReport report;
};

Compared Compare(const SegmentedMesh& before, const SegmentedMesh& after) {
  auto nb = BuildTetNeighbors(before);
  EXPECT_TRUE(nb.ok()) << nb.status();
  auto iface = BuildInterfaceStructure(before, *nb, 70.0);
  EXPECT_TRUE(iface.ok()) << iface.status();
  auto r = topology::CompareTopology(before, after, *iface);
  EXPECT_TRUE(r.ok()) << r.status();
  if (!r.ok()) return {};
  return {r->Violations(1e-3), *r};
}

TEST(CheckersCatch, CompareTopologyReportsNothingForAnUnchangedMesh) {
  const SegmentedMesh m = CubeGrid(3, TwoLabels);
  EXPECT_EQ(Compare(m, m).violations, "");
}

TEST(CheckersCatch, CompareTopologyReportsAnInvertedTet) {
  const SegmentedMesh before = CubeGrid(3, TwoLabels);
  SegmentedMesh after = before;
  std::swap(after.tets[5][1], after.tets[5][2]);
  const Compared c = Compare(before, after);
  EXPECT_EQ(c.report.not_positive, 1);
  EXPECT_NE(c.violations.find("1 tets not certainly positive"), std::string::npos) << c.violations;
}

TEST(CheckersCatch, CompareTopologyReportsAMovedInterfaceVertexButNotAnInteriorOne) {
  const SegmentedMesh before = CubeGrid(4, TwoLabels);
  SegmentedMesh after = before;
  after.points[VertexAt(after, Vec3(2, 2, 2))].y() += 0.1;  // on the x = 2 interface, in its plane
  Compared c = Compare(before, after);
  EXPECT_NE(c.violations.find("1 interface or boundary vertices moved"), std::string::npos) << c.violations;
  SegmentedMesh inner = before;
  inner.points[VertexAt(inner, Vec3(3, 2, 2))].y() += 0.1;  // inside label 2
  c = Compare(before, inner);
  EXPECT_EQ(c.violations, "");
  EXPECT_EQ(c.report.interior_vertices_moved, 1);
}

TEST(CheckersCatch, CompareTopologyReportsARelabelledTet) {
  const SegmentedMesh before = CubeGrid(4, TwoLabels);
  SegmentedMesh after = before;
  // A label-1 tet touching the x = 2 interface becomes label 2: the interface and the volumes change.
  size_t t = 0;
  for (; t < after.tets.size(); ++t) {
    bool touches = false;
    for (int32_t v : after.tets[t]) touches |= after.points[v].x() == 2.0;
    if (after.labels[t] == 1 && touches) break;
  }
  ASSERT_LT(t, after.tets.size());
  after.labels[t] = 2;
  const Compared c = Compare(before, after);
  EXPECT_NE(c.violations.find("vertices changed their patches"), std::string::npos) << c.violations;
  EXPECT_NE(c.violations.find("volume changed"), std::string::npos) << c.violations;
}

TEST(CheckersCatch, CompareTopologyReportsANewLabelPair) {
  const SegmentedMesh before = CubeGrid(3, TwoLabels);
  SegmentedMesh after = before;
  after.labels[0] = 7;  // a corner tet of a new label: pairs (0,7), (1,7) appear
  const Compared c = Compare(before, after);
  EXPECT_FALSE(c.report.same_label_pairs);
  EXPECT_NE(c.violations.find("the set of label pairs changed"), std::string::npos) << c.violations;
}

// ---- the independent checker (tests/support/independent_check)

TEST(CheckersCatch, IndependentCheckerPassesACleanGrid) {
  const testing::IndependentReport r = CheckIndependently(CubeGrid(3, TwoLabels));
  EXPECT_EQ(r.inverted, 0);
  EXPECT_EQ(r.folded_faces, 0);
  EXPECT_EQ(r.faces_over_two, 0);
  EXPECT_EQ(r.bad_indices, 0);
  EXPECT_EQ(r.patches.size(), 3u);  // (0,1), (0,2), (1,2)
  EXPECT_NEAR(r.label_volume.at(1), 2 * 3 * 3, 1e-12);
  EXPECT_NEAR(r.label_volume.at(2), 1 * 3 * 3, 1e-12);
  EXPECT_NEAR(r.dihedral_min, 45, 1e-9);  // Kuhn tets: 45, 60 and 90 degrees
  EXPECT_NEAR(r.dihedral_max, 90, 1e-9);
  const testing::IndependentReport reg = CheckIndependently(testing::RegularTet());
  EXPECT_NEAR(reg.q_min, 1.0, 1e-12);
  EXPECT_NEAR(reg.dihedral_min, 70.528779, 1e-5);
}

TEST(CheckersCatch, IndependentCheckerCatchesAFoldOfPositiveTets) {
  // Two positive tets on the same side of their common face: no tet is inverted, but the mesh
  // folds over itself there (what a conformity check must see and an inversion count cannot).
  SegmentedMesh m;
  m.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0.2, 0.2, 1), Vec3(0.3, 0.3, 0.5)};
  m.tets = {{0, 1, 2, 3}, {0, 1, 2, 4}};
  m.labels = {1, 1};
  const testing::IndependentReport r = CheckIndependently(m);
  EXPECT_EQ(r.inverted, 0);
  EXPECT_EQ(r.folded_faces, 1);
  // The same two tets on opposite sides are fine.
  m.points[4] = Vec3(0.3, 0.3, -0.5);
  m.tets[1] = {0, 2, 1, 4};
  const testing::IndependentReport ok = CheckIndependently(m);
  EXPECT_EQ(ok.inverted, 0);
  EXPECT_EQ(ok.folded_faces, 0);
}

TEST(CheckersCatch, IndependentCheckerCatchesAFoldFromAMovedVertex) {
  SegmentedMesh m = CubeGrid(3);
  m.points[VertexAt(m, Vec3(1, 1, 1))] = Vec3(2.6, 2.6, 2.6);
  const testing::IndependentReport r = CheckIndependently(m);
  EXPECT_GT(r.inverted, 0);
  EXPECT_GT(r.folded_faces, 0);
}

TEST(CheckersCatch, IndependentCheckerCatchesBadIdsAFaceOfThreeTetsAndBadLabels) {
  SegmentedMesh m;
  m.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1), Vec3(0, 0, -1), Vec3(1, 1, 1)};
  m.tets = {{0, 1, 2, 3}, {0, 2, 1, 4}, {0, 1, 2, 5}};
  m.labels = {1, 1, 0};
  testing::IndependentReport r = CheckIndependently(m);
  EXPECT_EQ(r.faces_over_two, 1);
  EXPECT_EQ(r.bad_labels, 1);
  m.tets.push_back({0, 1, 2, 9});
  m.labels.push_back(1);
  r = CheckIndependently(m);
  EXPECT_EQ(r.bad_indices, 1);
  m.tets.back() = {0, 1, 1, 2};
  EXPECT_EQ(CheckIndependently(m).bad_indices, 1);
}

TEST(CheckersCatch, IndependentInterfaceDistanceSeesAMovedInterfaceVertex) {
  const SegmentedMesh before = CubeGrid(4, TwoLabels);
  const double h = CheckIndependently(before).mean_edge;
  EXPECT_LT(InterfaceDistanceOverH(before, before, h), 1e-12);
  SegmentedMesh after = before;
  // Out of the interface plane x = 2 by 0.4 (the neighbours' tets stay positive).
  after.points[VertexAt(after, Vec3(2, 2, 2))].x() += 0.4;
  std::string worst;
  const double d = InterfaceDistanceOverH(before, after, h, 2.0, &worst);
  EXPECT_NEAR(d, 0.4 / h, 1e-9);  // the moved vertex itself is the farthest sample
  EXPECT_EQ(worst, "1/2");
  // A patch that appears is reported at the search radius.
  SegmentedMesh relabelled = before;
  relabelled.labels[0] = 7;
  EXPECT_EQ(InterfaceDistanceOverH(before, relabelled, h, 2.0), 2.0);
}

TEST(CheckersCatch, PointTriangleDistanceInEachRegion) {
  const Vec3 a(0, 0, 0), b(1, 0, 0), c(0, 1, 0);
  EXPECT_NEAR(testing::PointTriangleDistance(Vec3(0.2, 0.2, 0.5), a, b, c), 0.5, 1e-15);   // face
  EXPECT_NEAR(testing::PointTriangleDistance(Vec3(-1, -1, 0), a, b, c), std::sqrt(2.0), 1e-15);  // vertex a
  EXPECT_NEAR(testing::PointTriangleDistance(Vec3(0.5, -2, 0), a, b, c), 2.0, 1e-15);      // edge ab
  EXPECT_NEAR(testing::PointTriangleDistance(Vec3(1, 1, 0), a, b, c), std::sqrt(0.5), 1e-15);  // edge bc
  EXPECT_NEAR(testing::PointTriangleDistance(Vec3(2, 0, 0), a, b, c), 1.0, 1e-15);        // vertex b
  EXPECT_NEAR(testing::PointTriangleDistance(Vec3(-3, 0.5, 4), a, b, c), 5.0, 1e-15);     // edge ca
}

}  // namespace
}  // namespace tetflow
