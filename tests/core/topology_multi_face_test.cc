// Multi-face removal (multi_face_removal.cc) on a hand-made sandwich: a pentagon fanned from
// one corner, with an apex above (a) and below (b). Removing the three fan triangles turns the
// 6 tets into the 5 around the new edge a-b; volume and labels are kept exactly, the worst
// quality rises, and the variants that must not be done (a tet of another label in the
// sandwich, apexes placed so that a new tet would invert) are refused or cut short.
#include <cmath>
#include <memory>

#include "gtest/gtest.h"
#include "core/quality/tet_quality.h"
#include "core/topology/invariants.h"
#include "core/topology/operations.h"
#include "core/topology/topology.h"

namespace tetflow::topology {
namespace {

// Vertices: pentagon 0..4 in z = 0, a = 5 above, b = 6 below. Tets: fan (0, i, i+1) x {a, b}.
SegmentedMesh Sandwich(Vec3 a, Vec3 b, std::vector<int32_t> labels = {1, 1, 1, 1, 1, 1}) {
  SegmentedMesh m;
  for (int i = 0; i < 5; ++i)
    m.points.emplace_back(std::cos(2 * M_PI * i / 5), std::sin(2 * M_PI * i / 5), 0);
  m.points.push_back(a);
  m.points.push_back(b);
  for (int i = 1; i <= 3; ++i)
    for (int32_t apex : {5, 6}) {
      Tet t = {0, i, i + 1, apex};
      if (SignedVolume(m.points[t[0]], m.points[t[1]], m.points[t[2]], m.points[t[3]]) < 0)
        std::swap(t[2], t[3]);
      m.tets.push_back(t);
    }
  m.labels = std::move(labels);
  return m;
}

double MinQ(const SegmentedMesh& m) {
  double q = 2;
  for (size_t t = 0; t < m.tets.size(); ++t) q = std::min(q, TetQ(m, t));
  return q;
}

struct Eval {
  explicit Eval(const SegmentedMesh& in) : mesh(in) {
    auto b = MutableMesh::Build(mesh);
    EXPECT_TRUE(b.ok()) << b.status();
    mm = std::make_unique<MutableMesh>(std::move(*b));
    ctx.mesh = mm.get();
    ctx.iface = &iface;
    vb.Init(*mm, 1e-3);
    ctx.budget = &vb;
  }
  // Multi-face removal from tet t (a tet with apex a) across its face opposite a.
  bool Run(int32_t t, Candidate* c) {
    const int fa = LocalIndex(mm->tet(t), 5);
    EXPECT_GE(fa, 0);
    return EvalMultiFaceRemoval(ctx, t, fa, c);
  }
  SegmentedMesh mesh;
  InterfaceStructure iface;
  std::unique_ptr<MutableMesh> mm;
  FlipContext ctx;
  VolumeBudget vb;
};

TEST(MultiFaceRemoval, FanSandwichBecomesTheRingAroundTheApexEdge) {
  const SegmentedMesh m = Sandwich(Vec3(0, 0, 0.8), Vec3(0, 0, -0.8));
  Eval e(m);
  Candidate c;
  ASSERT_TRUE(e.Run(2, &c));  // tet 2 = fan triangle (0, 2, 3) with a: the middle one
  EXPECT_EQ(c.op, Op::kMultiFaceRemoval);
  EXPECT_EQ(c.n_old, 6);
  EXPECT_EQ(c.n_new, 5);
  double q_new = 2;
  for (int i = 0; i < c.n_new; ++i) {
    EXPECT_GE(LocalIndex(c.new_tets[i], 5), 0);
    EXPECT_GE(LocalIndex(c.new_tets[i], 6), 0);
    q_new = std::min(q_new, LiuJoeQ(m.points[c.new_tets[i][0]], m.points[c.new_tets[i][1]],
                                    m.points[c.new_tets[i][2]], m.points[c.new_tets[i][3]]));
  }
  EXPECT_GT(q_new, MinQ(m) + 0.1);
  // Applied, the volume and label region are kept exactly and the mesh is valid.
  ASSERT_TRUE(
      e.mm->Replace(c.old_tets.data(), c.n_old, c.new_tets.data(), c.new_labels.data(), c.n_new)
          .ok());
  ASSERT_TRUE(e.mm->CheckConsistency().ok());
  SegmentedMesh after = m;
  e.mm->Compact(after);
  auto inv = CompareTopology(m, after, e.iface);
  ASSERT_TRUE(inv.ok()) << inv.status();
  EXPECT_EQ(inv->Violations(1e-12), "");
  EXPECT_NEAR(inv->volume_after.at(1), inv->volume_before.at(1), 1e-14);
  EXPECT_EQ(inv->interface_triangles_new, 0);  // the exterior faces are the same
  EXPECT_EQ(inv->interface_triangles_before, inv->interface_triangles_after);
}

TEST(MultiFaceRemoval, ChosenByTheSweep) {
  SegmentedMesh m = Sandwich(Vec3(0, 0, 0.8), Vec3(0, 0, -0.8));
  const SegmentedMesh before = m;
  TopologyOptions o;
  o.quality_threshold = 0.9;
  auto r = ImproveTopology(m, {}, o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->counters.at("multi_face_removal"), 1);
  EXPECT_EQ(m.tets.size(), 5u);
  EXPECT_GT(MinQ(m), MinQ(before) + 0.1);
  auto inv = CompareTopology(before, m, InterfaceStructure{});
  ASSERT_TRUE(inv.ok()) << inv.status();
  EXPECT_EQ(inv->Violations(1e-12), "");
  // Off: the same sweep cannot reach that mesh.
  SegmentedMesh m2 = before;
  o.multi_face_removal = false;
  auto r2 = ImproveTopology(m2, {}, o);
  ASSERT_TRUE(r2.ok());
  EXPECT_EQ(r2->counters.at("multi_face_removal"), 0);
}

TEST(MultiFaceRemoval, RefusedAcrossALabelOrWhereANewTetWouldInvert) {
  Candidate c;
  {
    // The b-side tet of the first fan triangle has label 2: its face (0, 1, 2) is an interface
    // and cannot be removed; the sandwich is only the two other faces.
    Eval e(Sandwich(Vec3(0, 0, 0.8), Vec3(0, 0, -0.8), {1, 2, 1, 1, 1, 1}));
    int found = 0;
    for (int32_t t = 0; t < 6; ++t)
      for (int f = 0; f < 4; ++f) {
        if (e.mm->label(t) != 1 || !EvalMultiFaceRemoval(e.ctx, t, f, &c)) continue;
        ++found;
        EXPECT_LE(c.n_old, 4);
        for (int i = 0; i < c.n_old; ++i) EXPECT_EQ(e.mm->label(c.old_tets[i]), 1);
        for (int i = 0; i < c.n_new; ++i) EXPECT_EQ(c.new_labels[i], 1);
      }
    EXPECT_GT(found, 0) << "the two faces of label 1 alone can still go";
    // From the label-2 tet itself nothing can be removed: its neighbour across the fan face
    // has label 1.
    const int fa = LocalIndex(e.mm->tet(1), 6);
    EXPECT_FALSE(EvalMultiFaceRemoval(e.ctx, 1, fa, &c));
  }
  {
    // Apexes far to one side: the segment a-b misses the pentagon, every new tet around it
    // would be inverted or flat somewhere: no removal with an inverted tet is ever proposed.
    const SegmentedMesh m = Sandwich(Vec3(3, 0, 0.3), Vec3(3, 0.2, -0.3));
    Eval e(m);
    for (int32_t t = 0; t < 6; ++t) {
      if (LocalIndex(e.mm->tet(t), 5) < 0) continue;
      if (!e.Run(t, &c)) continue;
      for (int i = 0; i < c.n_new; ++i) {
        const Tet& n = c.new_tets[i];
        EXPECT_GT(SignedVolume(m.points[n[0]], m.points[n[1]], m.points[n[2]], m.points[n[3]]), 0);
      }
    }
  }
  {
    Eval e(Sandwich(Vec3(0, 0, 0.8), Vec3(0, 0, -0.8)));
    e.ctx.multi_face_removal = false;
    EXPECT_FALSE(e.Run(2, &c));
  }
}

}  // namespace
}  // namespace tetflow::topology
