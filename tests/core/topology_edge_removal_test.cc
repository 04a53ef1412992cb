// Edge removal (Shewchuk): the dynamic programme finds the max-min triangulation (checked
// against brute force on random rings), and the interior, interface (Fig. 6) and exterior
// variants keep volumes, label regions and the surfaces' shape.
#include <cmath>
#include <functional>
#include <memory>
#include <random>

#include "gtest/gtest.h"
#include "core/quality/tet_quality.h"
#include "core/topology/edge_ring.h"
#include "core/topology/invariants.h"
#include "core/topology/operations.h"
#include "core/topology/topology.h"

namespace tetflow::topology {
namespace {

// Ring of n tets around the edge (n, n+1) = (a, b); a below, b above; ring vertices 0..n-1
// counter-clockwise seen from b. `open` leaves out the tet (a, b, v_{n-1}, v_0).
SegmentedMesh Ring(const std::vector<Vec3>& ring, double h, bool open,
                   std::function<int32_t(int)> label = nullptr) {
  SegmentedMesh m;
  m.points = ring;
  const int n = static_cast<int>(ring.size());
  m.points.emplace_back(0, 0, -h);
  m.points.emplace_back(0, 0, h);
  for (int s = 0; s < (open ? n - 1 : n); ++s) {
    Tet t = {n, n + 1, s, (s + 1) % n};
    m.tets.push_back(t);
    m.labels.push_back(label ? label(s) : 1);
  }
  return m;
}

std::vector<Vec3> Circle(int n, double phase = 0, double span = 2 * M_PI, bool closed = true) {
  std::vector<Vec3> v;
  for (int i = 0; i < n; ++i) {
    const double t = phase + span * i / (closed ? n : n - 1);
    v.emplace_back(std::cos(t), std::sin(t), 0);
  }
  return v;
}

double MinQ(const SegmentedMesh& m) {
  double q = 2;
  for (size_t t = 0; t < m.tets.size(); ++t) q = std::min(q, TetQ(m, t));
  return q;
}

bool AllPositive(const SegmentedMesh& m) {
  for (size_t t = 0; t < m.tets.size(); ++t)
    if (!(TetVolume(m, t) > 0)) return false;
  return true;
}

// Brute force over every triangulation of poly[i..j] (with the tets DP uses).
double Brute(const std::vector<Vec3>& p, int32_t a, int32_t b, const std::vector<int32_t>& poly,
             int i, int j) {
  if (j - i < 2) return INFINITY;
  double best = kRefused;
  for (int k = i + 1; k < j; ++k) {
    const double q = std::min({NewTetQuality(p, {poly[i], poly[k], poly[j], b}),
                               NewTetQuality(p, {poly[i], poly[j], poly[k], a}),
                               Brute(p, a, b, poly, i, k), Brute(p, a, b, poly, k, j)});
    best = std::max(best, q);
  }
  return best;
}

TEST(BestTriangulation, MatchesBruteForceOnRandomRings) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  int checked = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 3 + trial % 8;  // 3..10
    std::vector<Vec3> ring = Circle(n, u(rng));
    for (auto& v : ring) {
      v.head<2>() *= 1 + 0.3 * u(rng);
      v.z() = 0.3 * u(rng);
    }
    const double h = 0.3 + 1.5 * (u(rng) + 1);
    SegmentedMesh m = Ring(ring, h, false);
    if (!AllPositive(m)) continue;
    std::vector<int32_t> poly(n);
    for (int i = 0; i < n; ++i) poly[i] = i;
    PolygonTriangulation tr;
    const double q = BestTriangulation(m.points, n, n + 1, poly.data(), n, &tr);
    const double want = Brute(m.points, n, n + 1, poly, 0, n - 1);
    ASSERT_EQ(q, want) << "trial " << trial << " n " << n;
    if (q != kRefused) {
      ASSERT_EQ(tr.n_tri, n - 2);
      double got = INFINITY;  // the emitted triangles really reach q
      for (int i = 0; i < tr.n_tri; ++i) {
        const auto& t = tr.tri[i];
        got = std::min({got, NewTetQuality(m.points, {poly[t[0]], poly[t[1]], poly[t[2]], n + 1}),
                        NewTetQuality(m.points, {poly[t[0]], poly[t[2]], poly[t[1]], n})});
      }
      EXPECT_EQ(got, q);
    }
    ++checked;
  }
  EXPECT_GT(checked, 200);
}

struct Ctx {
  explicit Ctx(SegmentedMesh m, double budget = 1e-3) : mesh(std::move(m)) {
    auto b = MutableMesh::Build(mesh);
    EXPECT_TRUE(b.ok()) << b.status();
    mm = std::make_unique<MutableMesh>(std::move(*b));
    ctx.mesh = mm.get();
    ctx.iface = &iface;
    ctx.cos_coplanar = std::cos(3.0 * M_PI / 180);
    vb.Init(*mm, budget);
    ctx.budget = &vb;
  }
  EdgeRing RingOf(int32_t a, int32_t b) {
    EdgeRing r;
    EXPECT_TRUE(WalkEdgeRing(*mm, 0, LocalIndex(mm->tet(0), a), LocalIndex(mm->tet(0), b), &r));
    return r;
  }
  SegmentedMesh mesh;
  InterfaceStructure iface;
  std::unique_ptr<MutableMesh> mm;
  FlipContext ctx;
  VolumeBudget vb;
};

void ExpectInvariants(const SegmentedMesh& before, const SegmentedMesh& after,
                      InvariantReport* out = nullptr) {
  auto inv = CompareTopology(before, after, InterfaceStructure{});
  ASSERT_TRUE(inv.ok()) << inv.status();
  EXPECT_EQ(inv->Violations(1e-3), "");
  EXPECT_LT(inv->max_new_triangle_angle_deg, 3.0);
  if (out) *out = *inv;
}

TEST(EdgeRemoval, InteriorHexagonRingAroundALongEdge) {
  const int n = 6;
  SegmentedMesh m = Ring(Circle(n), 2.5, false);
  const SegmentedMesh before = m;
  Ctx c(m);
  const EdgeRing ring = c.RingOf(n, n + 1);
  ASSERT_TRUE(ring.closed);
  ASSERT_EQ(ring.nt, 6);
  Candidate cand;
  ASSERT_TRUE(EvalEdgeRemoval(c.ctx, ring, &cand));
  EXPECT_EQ(cand.n_new, 8);
  EXPECT_GT(cand.min_q, MinQ(m) + 0.08);  // 0.325 -> 0.421
  // Through ImproveTopology (which may prefer other operations but never ends worse).
  TopologyOptions o;
  o.quality_threshold = 1.0;
  auto r = ImproveTopology(m, {}, o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_GE(MinQ(m), cand.min_q - 1e-12);
  ExpectInvariants(before, m);
  // Disabled: only 2-3 flips of the ring's internal faces remain possible.
  c.ctx.edge_removal = false;
  EXPECT_FALSE(EvalEdgeRemoval(c.ctx, ring, &cand));
}

TEST(EdgeRemoval, InterfaceHexagonSplitsIntoTwoQuads) {
  // v0 = (1, 0, 0) and v3 = (-1, 0, 0): labels 1 (y > 0) and 2 (y < 0) meet in y = 0.
  const int n = 6;
  SegmentedMesh m = Ring(Circle(n), 2.5, false, [](int s) { return s < 3 ? 1 : 2; });
  const SegmentedMesh before = m;
  Ctx c(m);
  Candidate cand;
  ASSERT_TRUE(EvalInterfaceEdgeRemoval(c.ctx, c.RingOf(n, n + 1), &cand));
  EXPECT_EQ(cand.n_new, 8);  // two quads, 2 triangles each, 2 tets per triangle
  EXPECT_GT(cand.min_q, MinQ(m) + 0.08);  // 0.325 -> 0.421
  TopologyOptions o;
  o.quality_threshold = 1.0;
  auto r = ImproveTopology(m, {}, o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->counters.at("interface_edge_removal"), 1);
  InvariantReport inv;
  ExpectInvariants(before, m, &inv);
  EXPECT_EQ(inv.interface_triangles_new, 2);
  for (const auto& [l, v] : inv.volume_before) EXPECT_NEAR(inv.volume_after[l], v, 1e-13);
  for (const auto& [k, a] : inv.area_before) EXPECT_NEAR(inv.area_after[k], a, 1e-13);
  for (size_t t = 0; t < m.tets.size(); ++t) {
    Vec3 ctr = Vec3::Zero();
    for (int32_t v : m.tets[t]) ctr += m.points[v] / 4;
    EXPECT_EQ(m.labels[t], ctr.y() > 0 ? 1 : 2) << "tet " << t << " left its region";
  }
  // The two halves must be separated by exactly two interface triangles: 1 1 2 1 2 2 is not.
  Ctx bad(Ring(Circle(n), 2.5, false, [](int s) { return s == 2 || s == 4 ? 2 : 1; }));
  EXPECT_FALSE(EvalInterfaceEdgeRemoval(bad.ctx, bad.RingOf(n, n + 1), &cand));
}

TEST(EdgeRemoval, ExteriorBoundaryEdgeOfValenceThree) {
  // Half a hexagon: vertices at angles 0, 60, 120, 180 degrees; the exterior is y < 0, and
  // the boundary triangles (a, b, v0), (a, b, v3) lie in y = 0.
  std::vector<Vec3> ring = Circle(4, 0, M_PI, false);
  ring[3].y() = 0;
  SegmentedMesh m = Ring(ring, 2.5, true);
  const SegmentedMesh before = m;
  Ctx c(m);
  EdgeRing er = c.RingOf(4, 5);
  ASSERT_FALSE(er.closed);
  ASSERT_EQ(er.nt, 3);
  Candidate cand;
  ASSERT_TRUE(EvalBoundaryEdgeRemoval(c.ctx, er, &cand));
  EXPECT_EQ(cand.n_new, 4);
  TopologyOptions o;
  o.quality_threshold = 1.0;
  auto r = ImproveTopology(m, {}, o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_GT(MinQ(m), MinQ(before) + 0.08);
  InvariantReport inv;
  ExpectInvariants(before, m, &inv);
  EXPECT_NEAR(inv.max_relative_area_change, 0, 1e-12);
  // Folded boundary (v3 lifted 10 degrees out of y = 0): refused.
  std::vector<Vec3> folded = ring;
  folded[3] = Vec3(-std::cos(10 * M_PI / 180), -std::sin(10 * M_PI / 180), 0);
  Ctx f(Ring(folded, 2.5, true));
  EXPECT_FALSE(EvalBoundaryEdgeRemoval(f.ctx, f.RingOf(4, 5), &cand));
}

}  // namespace
}  // namespace tetflow::topology
