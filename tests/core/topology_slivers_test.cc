// Flat slivers between two coplanar surface triangles: given to the other label on an interface
// (interface edge removal with a half of one tet) or deleted on the exterior boundary, only when
// the label pairs around stay the same and the volume budget allows the sliver's volume.
#include <cmath>
#include <memory>

#include "gtest/gtest.h"
#include "core/quality/tet_quality.h"
#include "core/topology/edge_ring.h"
#include "core/topology/invariants.h"
#include "core/topology/operations.h"
#include "core/topology/topology.h"

namespace tetflow::topology {
namespace {

// a = 0, b = 1 on the z axis; v0 = 2 = (1, 0, 0) and v1 = 3 = (-1, tan eps, 0): the sliver
// (a, b, v0, v1) is the flat quad a v0 b v1 thickened by eps, its faces (a, b, v0), (a, b, v1)
// on the -y side make an angle eps. v2 = 4, v3 = 5 close the ring on the -y side; x = 6 =
// (0, 1, 0) is behind the sliver's other faces, with the tets (a, v0, v1, x), (b, v0, v1, x).
SegmentedMesh SliverMesh(double eps_deg, bool with_ring, int32_t sliver_label,
                         int32_t ring_label, int32_t outer_label) {
  const double e = eps_deg * M_PI / 180;
  SegmentedMesh m;
  m.points = {Vec3(0, 0, -1), Vec3(0, 0, 1), Vec3(1, 0, 0), Vec3(-1, std::tan(e), 0),
              Vec3(std::cos(4 * M_PI / 3), std::sin(4 * M_PI / 3), 0),
              Vec3(std::cos(5 * M_PI / 3), std::sin(5 * M_PI / 3), 0), Vec3(0, 1, 0)};
  std::vector<Tet> tets = {{0, 1, 2, 3}, {0, 2, 3, 6}, {1, 2, 3, 6}};
  std::vector<int32_t> labels = {sliver_label, outer_label, outer_label};
  if (with_ring) {
    tets.push_back({0, 1, 3, 4});
    tets.push_back({0, 1, 4, 5});
    tets.push_back({0, 1, 5, 2});
    for (int i = 0; i < 3; ++i) labels.push_back(ring_label);
  }
  for (Tet t : tets) {
    if (SignedVolume(m.points[t[0]], m.points[t[1]], m.points[t[2]], m.points[t[3]]) < 0)
      std::swap(t[2], t[3]);
    m.tets.push_back(t);
  }
  m.labels = labels;
  return m;
}

struct Ctx {
  Ctx(SegmentedMesh m, double budget) : mesh(std::move(m)) {
    auto b = MutableMesh::Build(mesh);
    EXPECT_TRUE(b.ok()) << b.status();
    mm = std::make_unique<MutableMesh>(std::move(*b));
    ctx.mesh = mm.get();
    ctx.iface = &iface;
    ctx.cos_coplanar = std::cos(3.0 * M_PI / 180);
    vb.Init(*mm, budget);
    ctx.budget = &vb;
  }
  EdgeRing RingAB() {
    EdgeRing r;
    EXPECT_TRUE(WalkEdgeRing(*mm, 0, LocalIndex(mm->tet(0), 0), LocalIndex(mm->tet(0), 1), &r));
    return r;
  }
  SegmentedMesh mesh;
  InterfaceStructure iface;
  std::unique_ptr<MutableMesh> mm;
  FlipContext ctx;
  VolumeBudget vb;
};

// The whole topology step on m (volume budget 0.1): one boundary sliver removed, two tets left,
// and every invariant (labels, volumes, interfaces) holds.
void ExpectOneBoundarySliverRemoval(SegmentedMesh m) {
  const SegmentedMesh before = m;
  TopologyOptions o;
  o.max_volume_change = 0.1;
  auto r = ImproveTopology(m, {}, o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->counters.at("boundary_sliver_removal"), 1);
  ASSERT_EQ(m.tets.size(), 2u);
  auto inv = CompareTopology(before, m, InterfaceStructure{});
  ASSERT_TRUE(inv.ok()) << inv.status();
  EXPECT_EQ(inv->Violations(0.1), "");
}

TEST(InterfaceSliver, GivenToTheOtherLabelWhenThePairsStay) {
  SegmentedMesh m = SliverMesh(1.0, true, 1, 2, 1);
  ASSERT_LT(TetQ(m, 0), 0.05);
  {
    Ctx c(m, 0.2);
    Candidate cand;
    ASSERT_TRUE(EvalInterfaceEdgeRemoval(c.ctx, c.RingAB(), &cand));
    EXPECT_EQ(cand.op, Op::kInterfaceSliverRemoval);
    EXPECT_EQ(cand.n_old, 4);
    EXPECT_EQ(cand.n_new, 4);  // the label-2 quad (v1, v2, v3, v0): 2 triangles x 2 tets
    for (int i = 0; i < cand.n_new; ++i) EXPECT_EQ(cand.new_labels[i], 2);
    ASSERT_EQ(cand.n_vol, 2);
    EXPECT_NEAR(cand.vol_delta[0], -TetVolume(m, 0), 1e-15);  // label 1 loses the sliver
    EXPECT_NEAR(cand.vol_delta[1], TetVolume(m, 0), 1e-15);
    Ctx tight(m, 1e-3);  // the sliver is ~0.9% of label 1 here
    EXPECT_FALSE(EvalInterfaceEdgeRemoval(tight.ctx, tight.RingAB(), &cand));
    Ctx folded(SliverMesh(5.0, true, 1, 2, 1), 0.2);  // interface folded 5 degrees
    EXPECT_FALSE(EvalInterfaceEdgeRemoval(folded.ctx, folded.RingAB(), &cand));
  }
  {
    // Behind the sliver is label 3: giving it to 2 would make a 2|3 interface there.
    Ctx c(SliverMesh(1.0, true, 1, 2, 3), 0.2);
    Candidate cand;
    EXPECT_FALSE(EvalInterfaceEdgeRemoval(c.ctx, c.RingAB(), &cand));
  }
  // Whole run with a budget that allows it: every invariant holds.
  const SegmentedMesh before = m;
  TopologyOptions o;
  o.max_volume_change = 0.1;
  auto r = ImproveTopology(m, {}, o);
  ASSERT_TRUE(r.ok()) << r.status();
  auto inv = CompareTopology(before, m, InterfaceStructure{});
  ASSERT_TRUE(inv.ok()) << inv.status();
  EXPECT_EQ(inv->Violations(0.1), "");
  EXPECT_GT(inv->max_relative_volume_change, 0);  // the sliver moved
  double q = 2;
  for (size_t t = 0; t < m.tets.size(); ++t) q = std::min(q, TetQ(m, t));
  EXPECT_GT(q, TetQ(before, 0));
}

TEST(BoundarySliver, DeletedWhenItsOtherFacesHaveItsLabel) {
  SegmentedMesh m = SliverMesh(1.0, false, 1, 0, 1);
  {
    Ctx c(m, 0.2);
    const EdgeRing ring = c.RingAB();
    ASSERT_FALSE(ring.closed);
    ASSERT_EQ(ring.nt, 1);
    Candidate cand;
    ASSERT_TRUE(EvalBoundarySliverRemoval(c.ctx, ring, &cand));
    EXPECT_EQ(cand.n_new, 0);
    Ctx tight(m, 1e-3);
    EXPECT_FALSE(EvalBoundarySliverRemoval(tight.ctx, tight.RingAB(), &cand));
    Ctx other(SliverMesh(1.0, false, 1, 0, 2), 0.2);  // would turn a 1|2 face into 0|2
    EXPECT_FALSE(EvalBoundarySliverRemoval(other.ctx, other.RingAB(), &cand));
    Ctx curve(m, 0.2);
    curve.iface.curve_edges.insert(EdgeKey(0, 1));
    EXPECT_FALSE(EvalBoundarySliverRemoval(curve.ctx, curve.RingAB(), &cand));
  }
  ExpectOneBoundarySliverRemoval(m);
}


// A folded blade on the exterior boundary: the tet (a, b, v0, v1) = (0, 1, 2, 3) is a cap, v1
// at height h over its face (a, b, v0) in the plane z = 0, so its exterior faces (a, b, v0) and
// (a, b, v1) fold over each other at ab; the tets (a, v0, v1, x), (b, v0, v1, x) (x = 4, high
// above) are behind its other faces. Deleting it leaves (a, v0, v1), (b, v0, v1) as the
// surface: unfolded.
SegmentedMesh FoldMesh(double h) {
  SegmentedMesh m;
  m.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0.5, 1, 0), Vec3(0.5, 0.3, h),
              Vec3(0.5, 0.4, 4)};
  for (Tet t : std::vector<Tet>{{0, 1, 2, 3}, {0, 2, 3, 4}, {1, 2, 3, 4}}) {
    if (SignedVolume(m.points[t[0]], m.points[t[1]], m.points[t[2]], m.points[t[3]]) < 0)
      std::swap(t[2], t[3]);
    m.tets.push_back(t);
  }
  m.labels = {1, 1, 1};
  return m;
}

TEST(BoundarySliver, FoldedBladeDeletedWhenThin) {
  auto eval = [](double h, double gap) {
    Ctx c(FoldMesh(h), 0.5);
    c.ctx.cos_thin_wedge = std::cos(40.0 * M_PI / 180);
    c.ctx.thin_wedge_gap = gap;
    const EdgeRing ring = c.RingAB();
    EXPECT_FALSE(ring.closed);
    EXPECT_EQ(ring.nt, 1);
    Candidate cand;
    return EvalBoundarySliverRemoval(c.ctx, ring, &cand);
  };
  EXPECT_TRUE(eval(0.02, 0.12));   // thin: the lines ab, v0v1 0.03 apart (mean edge 0.85)
  EXPECT_FALSE(eval(0.02, 0.0));   // thin wedges off: folds too
  EXPECT_FALSE(eval(0.25, 0.12));  // thick: 0.36 apart, new pair 67 deg apart
  // The coplanar / thin-wedge rule alone refuses it (the old pair is 170 deg apart).
  {
    Ctx c(FoldMesh(0.02), 0.5);
    c.ctx.cos_thin_wedge = std::cos(40.0 * M_PI / 180);
    c.ctx.thin_wedge_gap = 0.12;
    const SideTriangle tris[4] = {{0, 1, 2, 3}, {0, 1, 3, 2}, {0, 2, 3, 1, true}, {1, 2, 3, 0, true}};
    EXPECT_FALSE(SurfaceChangeAllowed(c.ctx, tris));
    EXPECT_TRUE(SliverUnbendAllowed(c.ctx, tris));
  }
  ExpectOneBoundarySliverRemoval(FoldMesh(0.02));  // the blade is 0.7 % of the label
}


// A thin wedge (a, b, c, d) whose surface pair (a, b, c), (a, b, d) meets at the long edge ab
// (a = (0, 0, -3), b = (0, 0, 3)) at an angle of theta degrees: it bends 180 - theta; the new
// pair (a, c, d), (b, c, d) bends 2 atan(dist(ab, cd) / 3).
struct Wedge {
  explicit Wedge(double theta_deg, double gap) {
    const double t = theta_deg * M_PI / 180;
    SegmentedMesh m;
    m.points = {Vec3(0, 0, -3), Vec3(0, 0, 3), Vec3(1, 0, 0), Vec3(std::cos(t), std::sin(t), 0)};
    Tet tet = {0, 1, 2, 3};
    if (SignedVolume(m.points[0], m.points[1], m.points[2], m.points[3]) < 0) std::swap(tet[2], tet[3]);
    m.tets = {tet};
    m.labels = {1};
    c = std::make_unique<Ctx>(std::move(m), 0.5);
    c->ctx.cos_thin_wedge = std::cos(40.0 * M_PI / 180);
    c->ctx.thin_wedge_gap = gap;
  }
  bool Unbend() const { return SliverUnbendAllowed(c->ctx, tris); }
  bool Thin() const { return SurfaceChangeAllowed(c->ctx, tris); }
  const SideTriangle tris[4] = {{0, 1, 2, 3}, {0, 1, 3, 2}, {0, 2, 3, 1, true}, {1, 2, 3, 0, true}};
  std::unique_ptr<Ctx> c;
};

TEST(SliverUnbend, BentPastTheThinWedgeAngleWhenTheNewPairIsFlatterAndTheWedgeThin) {
  // theta 138: bends 42 deg (> 40), lines ab, cd 0.358 apart = 0.105 of the mean edge 3.42.
  EXPECT_TRUE(Wedge(138, 0.12).Unbend());
  EXPECT_FALSE(Wedge(138, 0.12).Thin());   // the thin-wedge rule alone refuses it
  EXPECT_FALSE(Wedge(138, 0.10).Unbend()); // not thin enough
  EXPECT_FALSE(Wedge(138, 0.0).Unbend());  // thin wedges off
  // theta 145: bends 35 deg, the thin-wedge rule's case, not this one.
  EXPECT_FALSE(Wedge(145, 0.12).Unbend());
  EXPECT_TRUE(Wedge(145, 0.12).Thin());
  // theta 120: bends 60 deg, lines 0.5 apart = 0.147 of the mean edge.
  EXPECT_FALSE(Wedge(120, 0.12).Unbend());
}

}  // namespace
}  // namespace tetflow::topology
