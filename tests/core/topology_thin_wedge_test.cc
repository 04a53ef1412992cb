// Interface changes on a bent (not coplanar) interface, legality.h SurfaceChangeAllowed: a flat
// tet lying with two faces on an interface that kinks at their common edge is given to the
// other label when the wedge is thin (gap between old and new surface <= thin_wedge_gap x its
// mean edge) and the triangles are within the thin-wedge angle; refused when too thick, too
// bent, over the volume budget, on a curve edge, or with the rule off. The accepted operation
// keeps every invariant (CompareTopology) and moves exactly the sliver's volume.
#include <cmath>
#include <memory>

#include "gtest/gtest.h"
#include "core/mesh/adjacency.h"
#include "core/quality/tet_quality.h"
#include "core/topology/edge_ring.h"
#include "core/topology/invariants.h"
#include "core/topology/operations.h"
#include "core/topology/topology.h"

namespace tetflow::topology {
namespace {

// Labels 1 (below) | 2 (above). The interface is the ridge (a, b, c) u (a, b, d) along
// a-b, kinked by 2 atan(t) degrees; under it the flat L1 tet (a, b, c, d), and under that two L1
// tets with apex f. Above, two L2 tets with apex e. Vertices: a 0, b 1, c 2, d 3, e 4, f 5.
SegmentedMesh Ridge(double t) {
  SegmentedMesh m;
  m.points = {Vec3(-1, 0, 0), Vec3(1, 0, 0), Vec3(0, -1, -t), Vec3(0, 1, -t), Vec3(0, 0, 1),
              Vec3(0, 0, -1)};
  const std::vector<Tet> tets = {{0, 1, 2, 3}, {0, 1, 2, 4}, {0, 1, 3, 4}, {0, 2, 3, 5}, {1, 2, 3, 5}};
  m.labels = {1, 2, 2, 1, 1};
  for (Tet x : tets) {
    if (SignedVolume(m.points[x[0]], m.points[x[1]], m.points[x[2]], m.points[x[3]]) < 0)
      std::swap(x[2], x[3]);
    m.tets.push_back(x);
  }
  return m;
}

struct RidgeCase {
  RidgeCase(SegmentedMesh in, double angle_deg, double gap, double budget = 0.5)
      : mesh(std::move(in)) {
    auto nb = BuildTetNeighbors(mesh);
    EXPECT_TRUE(nb.ok());
    auto s = BuildInterfaceStructure(mesh, *nb, 45.0);
    EXPECT_TRUE(s.ok()) << s.status();
    iface = *s;
    auto b = MutableMesh::Build(mesh);
    EXPECT_TRUE(b.ok()) << b.status();
    mm = std::make_unique<MutableMesh>(std::move(*b));
    ctx.mesh = mm.get();
    ctx.iface = &iface;
    ctx.cos_coplanar = std::cos(3.0 * M_PI / 180);
    ctx.cos_thin_wedge = std::cos(angle_deg * M_PI / 180);
    ctx.thin_wedge_gap = gap;
    vb.Init(*mm, budget);
    ctx.budget = &vb;
  }
  bool Evaluate(Candidate* c) {
    EdgeRing ring;
    EXPECT_TRUE(WalkEdgeRing(*mm, 0, LocalIndex(mm->tet(0), 0), LocalIndex(mm->tet(0), 1), &ring));
    EXPECT_TRUE(ring.closed);
    EXPECT_EQ(ring.nt, 3);
    return EvalInterfaceEdgeRemoval(ctx, ring, c);
  }
  SegmentedMesh mesh;
  InterfaceStructure iface;
  std::unique_ptr<MutableMesh> mm;
  FlipContext ctx;
  VolumeBudget vb;
};

double SliverVolume(const SegmentedMesh& m) { return TetVolume(m, 0); }

TEST(ThinWedge, FlatTetOnAKinkedInterfaceGivenToTheOtherLabel) {
  const double t = std::tan(7.5 * M_PI / 180);  // a 15 degree kink at a-b
  RidgeCase s(Ridge(t), 30.0, 0.1);
  ASSERT_FALSE(s.iface.is_curve_edge(0, 1));
  Candidate c;
  ASSERT_TRUE(s.Evaluate(&c));
  EXPECT_EQ(c.op, Op::kInterfaceSliverRemoval);
  EXPECT_EQ(c.n_old, 3);
  EXPECT_EQ(c.n_new, 2);  // the two L2 tets become (a, c, d, e), (b, c, d, e)
  for (int i = 0; i < c.n_new; ++i) EXPECT_EQ(c.new_labels[i], 2);
  EXPECT_GT(c.min_q, s.mm->quality(0) + 0.2);
  // Applied, every invariant holds and exactly the sliver's volume went from label 1 to 2.
  const SegmentedMesh before = s.mesh;
  ASSERT_TRUE(s.mm->Replace(c.old_tets.data(), c.n_old, c.new_tets.data(), c.new_labels.data(),
                            c.n_new)
                  .ok());
  ASSERT_TRUE(s.mm->CheckConsistency().ok());
  SegmentedMesh after = before;
  s.mm->Compact(after);
  auto inv = CompareTopology(before, after, s.iface);
  ASSERT_TRUE(inv.ok()) << inv.status();
  EXPECT_EQ(inv->Violations(1.0), "");
  EXPECT_EQ(inv->not_positive, 0);
  EXPECT_TRUE(inv->same_label_pairs);
  const double v = SliverVolume(before);
  EXPECT_NEAR(inv->volume_after.at(1), inv->volume_before.at(1) - v, 1e-14);
  EXPECT_NEAR(inv->volume_after.at(2), inv->volume_before.at(2) + v, 1e-14);
  EXPECT_EQ(inv->interface_triangles_new, 2);  // (a, c, d) and (b, c, d), same label pair
  EXPECT_LT(inv->max_new_triangle_angle_deg, 15.0 + 1e-9);
}

TEST(ThinWedge, RefusedWhenOffTooThickTooBentOverBudgetOrOnACurve) {
  const double t = std::tan(7.5 * M_PI / 180);
  Candidate c;
  {
    RidgeCase s(Ridge(t), 30.0, 0.0);  // thin-wedge rule off: coplanar only
    EXPECT_FALSE(s.Evaluate(&c));
  }
  {
    // gap = t = 0.132, mean edge 1.62: 0.081 of it. Refused at 0.05, allowed at 0.1.
    RidgeCase s(Ridge(t), 30.0, 0.05);
    EXPECT_FALSE(s.Evaluate(&c));
  }
  {
    RidgeCase s(Ridge(t), 14.0, 0.1);  // the old triangles differ by 15 degrees
    EXPECT_FALSE(s.Evaluate(&c));
  }
  {
    // The sliver has volume 2t/3 = 0.088, an eighth of label 1's: refused with a budget of 0.05.
    RidgeCase s(Ridge(t), 30.0, 0.1, 0.05);
    EXPECT_FALSE(s.Evaluate(&c)) << "volume budget ignored";
  }
  {
    RidgeCase s(Ridge(t), 30.0, 0.1);
    s.iface.curve_edges.insert(EdgeKey(0, 1));
    EXPECT_FALSE(s.Evaluate(&c));
  }
  {
    // Two different label pairs on the two sides: a third label above d's triangle.
    SegmentedMesh m = Ridge(t);
    m.labels[2] = 3;
    RidgeCase s(m, 30.0, 0.1);
    EXPECT_FALSE(s.Evaluate(&c));
  }
}

TEST(ThinWedge, OutOfRangeOptionsRefusedWithAMessage) {
  SegmentedMesh m = Ridge(0.1);
  TopologyOptions o;
  o.thin_wedge_gap = 0.8;
  auto r = ImproveTopology(m, {}, o);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(r.status().message()).find("thin_wedge_gap"), std::string::npos);
  o = TopologyOptions{};
  o.thin_wedge_angle_deg = 60;
  r = ImproveTopology(m, {}, o);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(r.status().message()).find("thin_wedge_angle_deg"), std::string::npos);
  EXPECT_EQ(m.tets, Ridge(0.1).tets);
}

}  // namespace
}  // namespace tetflow::topology
