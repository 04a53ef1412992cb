// 2-3, 3-2, 4-4 and 2-2 flips on hand-made cavities: the improving flip is found and done,
// volumes and label regions are kept exactly, and the illegal variants (across an interface,
// on a curve edge, non-coplanar boundary, inverting) are refused.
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

SegmentedMesh MakeMesh(std::vector<Vec3> pts, std::vector<Tet> tets, std::vector<int32_t> labels) {
  SegmentedMesh m;
  m.points = std::move(pts);
  for (Tet t : tets) {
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

// Evaluator-level access: the mutable mesh and a context over it.
struct Cavity {
  explicit Cavity(SegmentedMesh m, double coplanar_deg = 3.0, double budget = 1e-3)
      : mesh(std::move(m)) {
    auto b = MutableMesh::Build(mesh);
    EXPECT_TRUE(b.ok()) << b.status();
    mm = std::make_unique<MutableMesh>(std::move(*b));
    ctx.mesh = mm.get();
    ctx.iface = &iface;
    ctx.cos_coplanar = std::cos(coplanar_deg * M_PI / 180);
    vb.Init(*mm, budget);
    ctx.budget = &vb;
  }
  // The ring of edge (a, b), from the first tet containing it.
  EdgeRing Ring(int32_t a, int32_t b) {
    for (int32_t t = 0; t < mm->num_slots(); ++t) {
      const int i = LocalIndex(mm->tet(t), a), j = LocalIndex(mm->tet(t), b);
      if (i >= 0 && j >= 0) {
        EdgeRing r;
        EXPECT_TRUE(WalkEdgeRing(*mm, t, i, j, &r));
        return r;
      }
    }
    ADD_FAILURE() << "no tet has edge " << a << "-" << b;
    return {};
  }
  SegmentedMesh mesh;
  InterfaceStructure iface;
  std::unique_ptr<MutableMesh> mm;
  FlipContext ctx;
  VolumeBudget vb;
};

// Runs ImproveTopology and checks every invariant against the input.
TopologyReport RunChecked(SegmentedMesh& m, const InterfaceStructure& iface, TopologyOptions o,
                          InvariantReport* inv_out = nullptr) {
  const SegmentedMesh before = m;
  auto r = ImproveTopology(m, iface, o);
  EXPECT_TRUE(r.ok()) << r.status();
  auto inv = CompareTopology(before, m, iface);
  EXPECT_TRUE(inv.ok()) << inv.status();
  if (inv.ok()) {
    EXPECT_EQ(inv->Violations(o.max_volume_change * (1 + 1e-9) + 1e-12), "");
    if (inv_out) *inv_out = *inv;
  }
  EXPECT_GE(MinQ(m), MinQ(before) - 1e-15) << "the worst tet got worse";
  return r.ok() ? *r : TopologyReport{};
}

// Two flat tets on a big triangle: apexes at +-h over the circumcentre.
SegmentedMesh TwoTets(double h, int32_t l1 = 1, int32_t l2 = 1) {
  std::vector<Vec3> p;
  for (int k = 0; k < 3; ++k) p.emplace_back(std::cos(2 * M_PI * k / 3), std::sin(2 * M_PI * k / 3), 0);
  p.emplace_back(0, 0, h);
  p.emplace_back(0, 0, -h);
  return MakeMesh(p, {{0, 1, 2, 3}, {0, 1, 2, 4}}, {l1, l2});
}

// The three tets around the edge (3, 4) of the same geometry.
SegmentedMesh ThreeTets(double h, std::vector<int32_t> labels = {1, 1, 1}) {
  SegmentedMesh m = TwoTets(h);
  return MakeMesh(m.points, {{0, 1, 3, 4}, {1, 2, 3, 4}, {2, 0, 3, 4}}, labels);
}

TEST(Flip23, FlatPairBecomesThreeBetterTets) {
  SegmentedMesh m = TwoTets(0.2);
  const double q0 = MinQ(m);
  TopologyOptions o;
  o.quality_threshold = 1.0;
  const TopologyReport r = RunChecked(m, {}, o);
  EXPECT_EQ(r.counters.at("flip23"), 1);
  ASSERT_EQ(m.tets.size(), 3u);
  EXPECT_GT(MinQ(m), q0 + 0.1);  // 0.256 -> 0.364
  double v = 0;
  for (size_t t = 0; t < m.tets.size(); ++t) v += TetVolume(m, t);
  SegmentedMesh in = TwoTets(0.2);
  EXPECT_NEAR(v, TetVolume(in, 0) + TetVolume(in, 1), 1e-15);
  for (size_t t = 0; t < m.tets.size(); ++t) EXPECT_EQ(m.labels[t], 1);
}

TEST(Flip23, RefusedAcrossAnInterface) {
  Cavity c(TwoTets(0.2, 1, 2));
  Candidate cand;
  for (int f = 0; f < 4; ++f) EXPECT_FALSE(EvalFlip23(c.ctx, 0, f, &cand)) << "face " << f;
  SegmentedMesh m = TwoTets(0.2, 1, 2);
  TopologyOptions o;
  o.quality_threshold = 1.0;
  RunChecked(m, {}, o);
  EXPECT_EQ(m.tets.size(), 2u);
}

TEST(Flip23, RefusedWhenANewTetWouldInvert) {
  // Apex e moved sideways so the segment d-e misses the shared triangle: a new tet inverts.
  SegmentedMesh m = TwoTets(0.2);
  m.points[4] = Vec3(3.0, 0, -0.2);  // d-e crosses z = 0 at x = 1.5, outside
  ASSERT_GT(TetVolume(m, 1), 0);
  Cavity c(m);
  Candidate cand;
  const int shared = LocalIndex(m.tets[0], 3);  // face of tet 0 opposite its apex
  EXPECT_FALSE(EvalFlip23(c.ctx, 0, shared, &cand));
}

TEST(Flip32, LongEdgeOfValenceThreeRemoved) {
  SegmentedMesh m = ThreeTets(2.0);
  const double q0 = MinQ(m);
  TopologyOptions o;
  o.quality_threshold = 1.0;
  const TopologyReport r = RunChecked(m, {}, o);
  EXPECT_EQ(r.counters.at("flip32"), 1);
  ASSERT_EQ(m.tets.size(), 2u);
  EXPECT_GT(MinQ(m), q0 + 0.5);  // 0.296 -> 0.919
}

TEST(Flip32, RefusedOnACurveEdgeAndAcrossLabels) {
  {
    Cavity c(ThreeTets(2.0));
    c.iface.curve_edges.insert(EdgeKey(3, 4));
    Candidate cand;
    EXPECT_FALSE(EvalFlip32(c.ctx, c.Ring(3, 4), &cand));
    c.iface.curve_edges.clear();
    EXPECT_TRUE(EvalFlip32(c.ctx, c.Ring(3, 4), &cand));
    EXPECT_NEAR(cand.min_q, 0.9186, 1e-3);
  }
  {
    // Two labels around the edge: a 3-2 flip would merge regions; the interface edge removal
    // needs halves of two tets each, so nothing applies.
    SegmentedMesh m = ThreeTets(2.0, {1, 1, 2});
    TopologyOptions o;
    o.quality_threshold = 1.0;
    RunChecked(m, {}, o);
    EXPECT_EQ(m.tets.size(), 3u);
  }
}

// Four tets around the edge (4, 5) through a rhombus (4-4 configuration).
SegmentedMesh FourTets(double h, std::vector<int32_t> labels = {1, 1, 1, 1}, double lift = 0) {
  std::vector<Vec3> p = {Vec3(1.4, 0, 0), Vec3(0, 1, 0), Vec3(-1.4, 0, 0), Vec3(0, -1, 0),
                         Vec3(0, 0, -h), Vec3(0, 0, h)};
  p[2].y() += lift;
  return MakeMesh(p, {{4, 5, 0, 1}, {4, 5, 1, 2}, {4, 5, 2, 3}, {4, 5, 3, 0}}, labels);
}

TEST(Flip44, PicksTheBetterDiagonal) {
  Cavity c(FourTets(2.0));
  Candidate cand;
  ASSERT_TRUE(EvalFlip44(c.ctx, c.Ring(4, 5), &cand));
  EXPECT_EQ(cand.n_new, 4);
  // Diagonal (1, 3) gives 0.884, diagonal (0, 2) 0.685: every new tet uses edge 1-3.
  EXPECT_NEAR(cand.min_q, 0.8841, 1e-3);
  for (int s = 0; s < 4; ++s) {
    EXPECT_GE(LocalIndex(cand.new_tets[s], 1), 0);
    EXPECT_GE(LocalIndex(cand.new_tets[s], 3), 0);
  }
  SegmentedMesh m = FourTets(2.0);
  TopologyOptions o;
  o.quality_threshold = 0.6;
  RunChecked(m, {}, o);
  EXPECT_GT(MinQ(m), 0.88);
}

TEST(Flip22, CoplanarExteriorPairFlipped) {
  // Quad (a, v0, b, v2) in z = 0 on the exterior, long diagonal a-b; v1 above.
  const double L = 2;
  auto make = [&](double lift) {
    return MakeMesh({Vec3(-L, 0, 0), Vec3(L, 0, 0), Vec3(0, -1, 0), Vec3(0, 0, 1), Vec3(0, 1, lift)},
                    {{0, 1, 2, 3}, {0, 1, 3, 4}}, {1, 1});
  };
  SegmentedMesh m = make(0);
  TopologyOptions o;
  o.quality_threshold = 1.0;
  o.surface_threshold = 1.0;  // the bad tet has Q 0.355: try the boundary operations on it
  InvariantReport inv;
  const TopologyReport r = RunChecked(m, {}, o, &inv);
  EXPECT_EQ(r.counters.at("flip22"), 1);
  EXPECT_GT(MinQ(m), 0.75);  // 0.355 -> 0.754
  EXPECT_EQ(inv.interface_triangles_new, 2);
  EXPECT_LT(inv.max_new_triangle_angle_deg, 1e-6);
  EXPECT_NEAR(inv.max_relative_area_change, 0, 1e-12);
  // Out of plane by ~5.7 degrees (tan = 0.1): refused at 3 degrees, done at 10 (the volume
  // budget then has to allow the wedge, 1/6 of the tets here).
  {
    Cavity c(make(0.1));
    Candidate cand;
    EXPECT_FALSE(EvalFlip22(c.ctx, c.Ring(0, 1), &cand));
  }
  {
    Cavity c(make(0.1), 10.0, 0.5);
    Candidate cand;
    EXPECT_TRUE(EvalFlip22(c.ctx, c.Ring(0, 1), &cand));
    Cavity tight(make(0.1), 10.0, 1e-3);
    EXPECT_FALSE(EvalFlip22(tight.ctx, tight.Ring(0, 1), &cand)) << "volume budget ignored";
  }
  {
    Cavity c(make(0));
    c.iface.curve_edges.insert(EdgeKey(0, 1));
    Candidate cand;
    EXPECT_FALSE(EvalFlip22(c.ctx, c.Ring(0, 1), &cand));
  }
  {
    // Two labels: the edge is where an interface meets the exterior.
    SegmentedMesh two = make(0);
    two.labels = {1, 2};
    TopologyOptions oo;
    oo.quality_threshold = 1.0;
    RunChecked(two, {}, oo);
    EXPECT_EQ(two.tets[0], make(0).tets[0]);
  }
}

TEST(InterfaceFlip44, CoplanarInterfaceRetriangulatedOnTheSamePatch) {
  // Labels 1 | 2 separated by the plane y = 0 (triangles (4,5,0) and (4,5,2)).
  auto labels = std::vector<int32_t>{1, 1, 2, 2};
  SegmentedMesh m = FourTets(2.0, labels);
  TopologyOptions o;
  o.quality_threshold = 0.6;
  o.surface_threshold = 0.6;
  InvariantReport inv;
  const TopologyReport r = RunChecked(m, {}, o, &inv);
  EXPECT_EQ(r.counters.at("interface_edge_removal"), 1);
  EXPECT_EQ(m.tets.size(), 4u);
  EXPECT_GT(MinQ(m), 0.6);
  EXPECT_EQ(inv.interface_triangles_new, 2);  // (4,0,2) and (5,0,2); exterior faces kept
  EXPECT_LT(inv.max_new_triangle_angle_deg, 1e-6);
  for (const auto& [l, v] : inv.volume_before) EXPECT_NEAR(inv.volume_after[l], v, 1e-14);
  // Each label keeps its side: label 1 tets have y >= 0.
  for (size_t t = 0; t < m.tets.size(); ++t) {
    Vec3 c = Vec3::Zero();
    for (int32_t v : m.tets[t]) c += m.points[v] / 4;
    EXPECT_EQ(m.labels[t], c.y() > 0 ? 1 : 2);
  }
}

TEST(InterfaceFlip44, IllegalVariantsRefused) {
  Candidate cand;
  {  // Interface folded by ~11 degrees at the edge.
    Cavity c(FourTets(2.0, {1, 1, 2, 2}, 0.27));
    EXPECT_FALSE(EvalInterfaceEdgeRemoval(c.ctx, c.Ring(4, 5), &cand));
  }
  {  // Folded by 0.02 deg: legal, and the wedge (4.7e-4 of 1.87) is charged to the budget.
    Cavity c(FourTets(2.0, {1, 1, 2, 2}, 0.0005));
    ASSERT_TRUE(EvalInterfaceEdgeRemoval(c.ctx, c.Ring(4, 5), &cand));
    ASSERT_EQ(cand.n_vol, 2);
    EXPECT_GT(std::abs(cand.vol_delta[0]), 1e-4);
    EXPECT_NEAR(cand.vol_delta[0], -cand.vol_delta[1], 1e-14);
    Cavity none(FourTets(2.0, {1, 1, 2, 2}, 0.0005), 3.0, 0.0);
    EXPECT_FALSE(EvalInterfaceEdgeRemoval(none.ctx, none.Ring(4, 5), &cand));
  }
  {  // Curve edge.
    Cavity c(FourTets(2.0, {1, 1, 2, 2}));
    c.iface.curve_edges.insert(EdgeKey(4, 5));
    EXPECT_FALSE(EvalInterfaceEdgeRemoval(c.ctx, c.Ring(4, 5), &cand));
  }
  {  // Three labels (two label pairs meet at the edge).
    Cavity c(FourTets(2.0, {1, 1, 2, 3}));
    EXPECT_FALSE(EvalInterfaceEdgeRemoval(c.ctx, c.Ring(4, 5), &cand));
  }
  {  // Labels alternating 1 2 1 2: four interface triangles.
    Cavity c(FourTets(2.0, {1, 2, 1, 2}));
    EXPECT_FALSE(EvalInterfaceEdgeRemoval(c.ctx, c.Ring(4, 5), &cand));
  }
  {  // interface_flips off.
    Cavity c(FourTets(2.0, {1, 1, 2, 2}));
    c.ctx.interface_flips = false;
    EXPECT_FALSE(EvalInterfaceEdgeRemoval(c.ctx, c.Ring(4, 5), &cand));
  }
}

}  // namespace
}  // namespace tetflow::topology
