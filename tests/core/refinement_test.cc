// Aggressive mode's vertex operations (core/refinement): insertion on a patch keeps the surface
// and every label's volume exactly; contraction never inverts a tet, never moves or removes a
// corner and refuses to leave a vertex's class; labels and patches are kept; numbering keeps the
// surviving vertices first, in order; and the pipeline in aggressive mode beats default mode.
#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <set>

#include "gtest/gtest.h"
#include "core/interfaces/interface_structure.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/example_meshes.h"
#include "core/mesh/orientation.h"
#include "core/pipeline/pipeline.h"
#include "core/quality/tet_quality.h"
#include "core/refinement/refinement.h"
#include "core/refinement/vertex_operation.h"
#include "core/topology/edge_ring.h"
#include "core/topology/sweep.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using refinement::VertexCandidate;
using topology::MutableMesh;

// Independent of the engine: per-label volume (signed) and the set of label pairs with a
// common face, with the area of each pair's faces.
std::map<int32_t, double> Volumes(const SegmentedMesh& m) {
  std::map<int32_t, double> v;
  for (size_t t = 0; t < m.tets.size(); ++t) {
    const Tet& x = m.tets[t];
    v[m.labels[t]] += Orient3d(m.points[x[0]], m.points[x[1]], m.points[x[2]], m.points[x[3]]) / 6;
  }
  return v;
}

std::map<std::pair<int32_t, int32_t>, double> PairAreas(const SegmentedMesh& m) {
  auto nb = BuildTetNeighbors(m);
  EXPECT_TRUE(nb.ok()) << nb.status();
  std::map<std::pair<int32_t, int32_t>, double> a;
  for (size_t t = 0; t < m.tets.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      const int32_t n = (*nb)[t][f];
      const int32_t l = m.labels[t], o = n == kNoTet ? 0 : m.labels[n];
      if (l == o || (n != kNoTet && size_t(n) < t)) continue;
      const Tet& x = m.tets[t];
      const Vec3 &p = m.points[x[kTetFaces[f][0]]], &q = m.points[x[kTetFaces[f][1]]],
                 &r = m.points[x[kTetFaces[f][2]]];
      a[{std::min(l, o), std::max(l, o)}] += 0.5 * (q - p).cross(r - p).norm();
    }
  return a;
}

int64_t NotPositive(const SegmentedMesh& m) {
  int64_t n = 0;
  for (const Tet& t : m.tets)
    n += CertainOrientation(m.points[t[0]], m.points[t[1]], m.points[t[2]], m.points[t[3]]) <= 0;
  return n;
}

int Halves(int i, int, int) { return i < 1 ? 1 : 2; }

// A mesh with its operation context: mutable mesh, interface, flips, vertex operations.
struct Setup {
  SegmentedMesh mesh;
  InterfaceStructure iface;
  MutableMesh m;
  topology::FlipContext flips;
  topology::VolumeBudget budget;
  refinement::VertexOpContext ctx;
};

std::unique_ptr<Setup> MakeSetup(SegmentedMesh mesh) {
  auto s = std::make_unique<Setup>();
  s->mesh = std::move(mesh);
  auto nb = BuildTetNeighbors(s->mesh);
  EXPECT_TRUE(nb.ok());
  auto is = BuildInterfaceStructure(s->mesh, *nb, 45.0);
  EXPECT_TRUE(is.ok());
  s->iface = std::move(*is);
  auto mm = MutableMesh::Build(s->mesh, topology::FlipMeasure::kTargets);
  EXPECT_TRUE(mm.ok());
  s->m = std::move(*mm);
  s->m.EnableVertexMoves(&s->mesh.points);
  s->flips = topology::MakeFlipContext(s->m, s->iface, TopologyOptions{});
  s->budget.Init(s->m, 1e-3);
  s->flips.budget = &s->budget;
  s->ctx.flips = &s->flips;
  s->ctx.classes = &s->iface.vertex_class;
  s->ctx.near_input = [](int32_t, const Vec3&) { return true; };
  return s;
}

void Apply(Setup& s, const VertexCandidate& c) {
  if (c.op != refinement::VertexOp::kContraction) {
    ASSERT_EQ(s.m.AddVertex(c.point), c.vertex);
  }
  ASSERT_TRUE(s.m.Replace(c.old_tets.data(), int(c.old_tets.size()), c.new_tets.data(),
                          c.new_labels.data(), int(c.new_tets.size()))
                  .ok());
  ASSERT_TRUE(s.m.CheckConsistency().ok());
}

// A tet with a face on the x = 1 interface of the two halves, and that face.
std::pair<int32_t, int> InterfaceFace(const Setup& s) {
  for (int32_t t = 0; t < s.m.num_slots(); ++t)
    for (int f = 0; f < 4; ++f) {
      const int32_t n = s.m.neighbor(t, f);
      if (n != kNoTet && s.m.label(n) != s.m.label(t)) return {t, f};
    }
  return {-1, -1};
}

TEST(Refinement, FaceSplitOnAPatchKeepsTheSurfaceAndTheVolumesExactly) {
  auto s = MakeSetup(testing::CubeGrid(3, Halves));
  const auto vol0 = Volumes(s->mesh);
  const auto area0 = PairAreas(s->mesh);
  const auto [t, f] = InterfaceFace(*s);
  ASSERT_GE(t, 0);
  VertexCandidate c;
  ASSERT_TRUE(refinement::EvalFaceSplit(s->ctx, s->m, t, f, &c));
  EXPECT_EQ(c.cls, VertexClass::kSurface);
  EXPECT_EQ(c.point.x(), 1.0);  // on the interface plane, exactly
  const size_t n0 = s->mesh.points.size();
  Apply(*s, c);
  SegmentedMesh out = s->mesh;
  s->m.Compact(out);
  EXPECT_EQ(out.points.size(), n0 + 1);
  EXPECT_EQ(NotPositive(out), 0);
  const auto vol1 = Volumes(out);
  for (auto [l, v] : vol0) EXPECT_NEAR(vol1.at(l), v, 1e-12) << "label " << l;
  const auto area1 = PairAreas(out);
  ASSERT_EQ(area1.size(), area0.size());
  for (auto [p, a] : area0) EXPECT_NEAR(area1.at(p), a, 1e-12);
}

TEST(Refinement, EdgeSplitOnAPatchAndCavityInsertionKeepVolumesExactly) {
  auto s = MakeSetup(testing::CubeGrid(3, Halves));
  const auto vol0 = Volumes(s->mesh);
  const auto [t, f] = InterfaceFace(*s);
  ASSERT_GE(t, 0);
  // An edge of the interface face whose ring crosses the interface: split on the segment.
  topology::EdgeRing ring;
  VertexCandidate c;
  bool split = false;
  for (const auto& e : kTetEdges) {
    if (e[0] == f || e[1] == f) continue;  // both ends on the face
    ASSERT_TRUE(topology::WalkEdgeRing(s->m, t, e[0], e[1], &ring));
    if (refinement::EvalEdgeSplit(s->ctx, s->m, ring, &c) && c.cls == VertexClass::kSurface) {
      split = true;
      break;
    }
  }
  ASSERT_TRUE(split);
  EXPECT_EQ(c.point.x(), 1.0);
  Apply(*s, c);
  // A cavity insertion from the same face.
  const auto [t2, f2] = InterfaceFace(*s);
  VertexCandidate c2;
  ASSERT_TRUE(refinement::EvalCavityInsertion(s->ctx, s->m, t2, f2, &c2));
  EXPECT_EQ(c2.cls, VertexClass::kSurface);
  Apply(*s, c2);
  SegmentedMesh out = s->mesh;
  s->m.Compact(out);
  EXPECT_EQ(NotPositive(out), 0);
  const auto vol1 = Volumes(out);
  for (auto [l, v] : vol0) EXPECT_NEAR(vol1.at(l), v, 1e-12) << "label " << l;
  EXPECT_EQ(PairAreas(out).size(), PairAreas(testing::CubeGrid(3, Halves)).size());
}

TEST(Refinement, ContractionRefusesToLeaveTheClassAndNeverTakesACorner) {
  auto s = MakeSetup(testing::CubeGrid(3, Halves));
  const auto& p = s->mesh.points;
  auto id = [&](double x, double y, double z) {
    for (size_t v = 0; v < p.size(); ++v)
      if (p[v] == Vec3(x, y, z)) return int32_t(v);
    return int32_t(-1);
  };
  const int32_t surface = id(1, 1, 1), interior = id(2, 1, 1);
  int32_t corner = -1;
  for (size_t v = 0; v < p.size() && corner < 0; ++v)
    if (s->iface.vertex_class[v] == VertexClass::kFixed) corner = int32_t(v);
  ASSERT_GE(corner, 0);
  ASSERT_EQ(s->iface.vertex_class[surface], VertexClass::kSurface);
  ASSERT_EQ(s->iface.vertex_class[interior], VertexClass::kInterior);
  ASSERT_EQ(s->iface.vertex_class[corner], VertexClass::kFixed);
  auto seed = [&](int32_t a, int32_t b) {
    for (int32_t t = 0; t < s->m.num_slots(); ++t)
      if (LocalIndex(s->m.tet(t), a) >= 0 && LocalIndex(s->m.tet(t), b) >= 0) return t;
    return int32_t(-1);
  };
  VertexCandidate c;
  // A surface vertex may not go onto an interior vertex (the interface would move off the
  // patch); a corner never goes.
  ASSERT_GE(seed(surface, interior), 0);
  EXPECT_FALSE(refinement::EvalContraction(s->ctx, s->m, seed(surface, interior), surface, interior, &c));
  for (int32_t t = 0; t < s->m.num_slots(); ++t)
    if (LocalIndex(s->m.tet(t), corner) >= 0)
      for (int32_t x : s->m.tet(t))
        if (x != corner) {
          EXPECT_FALSE(refinement::EvalContraction(s->ctx, s->m, t, corner, x, &c));
        }
  // A surface vertex onto a neighbour on its patch: the plane is kept, so no volume changes.
  const int32_t on_patch = id(1, 2, 1);
  ASSERT_GE(seed(surface, on_patch), 0);
  ASSERT_TRUE(refinement::EvalContraction(s->ctx, s->m, seed(surface, on_patch), surface, on_patch, &c));
  for (auto [l, dv] : c.volume_delta) EXPECT_NEAR(dv, 0, 1e-12);
  // With the interface far from the input (near_input refusing), it is refused.
  s->ctx.near_input = [](int32_t, const Vec3&) { return false; };
  EXPECT_FALSE(refinement::EvalContraction(s->ctx, s->m, seed(surface, on_patch), surface, on_patch, &c));
}

// A flat tet (a, b, c, d) of label 1 that is the only tet of its label at edge (a, b): its faces
// there border two tets of label 2, so label 1's wedge at (a, b) is the tet's own angle,
// 2 atan(1 / h) (over 140 deg for h < 0.36). Beyond its other faces label 1 goes on (two tets
// with apex e), so (c, d) runs through label 1. Tets oriented positive.
SegmentedMesh WedgeMesh(double h, const Vec3& e) {
  SegmentedMesh m;
  m.points = {{-1, 0, 0}, {1, 0, 0}, {0, 1, h}, {0, -1, h}, e, {0, 0, -1}};
  enum { a, b, c, d, ee, q };
  m.tets = {{a, b, c, d}, {a, c, d, ee}, {b, c, d, ee}, {a, b, d, q}, {a, b, q, c}};
  m.labels = {1, 1, 1, 2, 2};
  for (Tet& t : m.tets)
    if (Orient3d(m.points[t[0]], m.points[t[1]], m.points[t[2]], m.points[t[3]]) < 0)
      std::swap(t[2], t[3]);
  return m;
}

// Label l's tets at edge (a, b) and the largest of their dihedral angles there (degrees).
std::pair<int, double> WedgeAt(const SegmentedMesh& m, int32_t a, int32_t b, int32_t l) {
  int n = 0;
  double largest = 0;
  for (size_t t = 0; t < m.tets.size(); ++t) {
    const Tet& x = m.tets[t];
    if (m.labels[t] != l) continue;
    for (int k = 0; k < 6; ++k) {
      const int32_t u = x[kTetEdges[k][0]], v = x[kTetEdges[k][1]];
      if (!((u == a && v == b) || (u == b && v == a))) continue;
      const auto angle = DihedralAngles(m.points[x[0]], m.points[x[1]], m.points[x[2]], m.points[x[3]]);
      ++n;
      largest = std::max(largest, angle[k] * 180 / M_PI);
    }
  }
  return {n, largest};
}

TEST(Refinement, WedgeDivisionDividesTheWedgeKeepingLabelsAndVolumes) {
  // Several shapes of the wedge and of the material beyond it.
  for (double h : {0.2, 0.3}) {
    for (const Vec3& e : {Vec3(0, 0, 1), Vec3(0.2, 0.1, 1.4)}) {
      SCOPED_TRACE(::testing::Message() << "h " << h << " e " << e.transpose());
      const SegmentedMesh input = WedgeMesh(h, e);
      auto s = MakeSetup(input);
      const auto [n0, angle0] = WedgeAt(input, 0, 1, 1);
      ASSERT_EQ(n0, 1);
      ASSERT_GT(angle0, 140.0);
      int32_t t = -1;
      for (int32_t x = 0; x < s->m.num_slots(); ++x)
        if (s->m.label(x) == 1 && LocalIndex(s->m.tet(x), 0) >= 0 && LocalIndex(s->m.tet(x), 1) >= 0) t = x;
      ASSERT_GE(t, 0);
      const double q0 = s->m.quality(t);
      // Sliding (a, b) or splitting it on the interface would leave the wedge: only a vertex
      // inside label 1 joined to (a, b) divides it.
      VertexCandidate c;
      s->ctx.bound = q0 + 1e-4;
      ASSERT_TRUE(refinement::EvalWedgeDivision(s->ctx, s->m, t, 1e-4, &c));
      EXPECT_GT(c.min_q, q0);
      EXPECT_EQ(c.cls, VertexClass::kInterior);
      for (int32_t l : c.new_labels) EXPECT_EQ(l, 1);
      Apply(*s, c);
      SegmentedMesh out = s->mesh;
      s->m.Compact(out);
      EXPECT_EQ(out.points.size(), input.points.size() + 1);
      EXPECT_EQ(NotPositive(out), 0);
      const auto [n1, angle1] = WedgeAt(out, 0, 1, 1);
      EXPECT_GE(n1, 2);             // the wedge is divided ...
      EXPECT_LT(angle1, angle0 - 1.0);  // ... and its largest part is smaller
      EXPECT_EQ(WedgeAt(out, 0, 1, 2).first, 2);  // label 2 keeps its tets there
      const auto vol0 = Volumes(input), vol1 = Volumes(out);
      for (auto [l, v] : vol0) EXPECT_NEAR(vol1.at(l), v, 1e-12) << "label " << l;
      const auto area0 = PairAreas(input), area1 = PairAreas(out);
      ASSERT_EQ(area1.size(), area0.size());
      for (auto [pair, area] : area0) EXPECT_NEAR(area1.at(pair), area, 1e-12);
    }
  }
}

TEST(Refinement, SplitBetweenTwoCornersMakesACurveVertexOnTheCurveTheyBound) {
  // One tet of label 2 inside a grid of label 1, its four neighbours labels 3..6: each of its
  // faces lies on another interface, each edge on a curve, each vertex is a corner, so no curve
  // vertex lies on its edges (poly52_medium's worst tet).
  SegmentedMesh input = MakeLabeledGrid(3, 1.0, {});
  int32_t lone = -1;
  for (size_t t = 0; t < input.tets.size() && lone < 0; ++t) {
    bool inside = true;
    for (int32_t v : input.tets[t])
      for (int k = 0; k < 3; ++k) inside = inside && input.points[v][k] > 0.5 && input.points[v][k] < 2.5;
    if (inside) lone = int32_t(t);
  }
  ASSERT_GE(lone, 0);
  input.labels[lone] = 2;
  auto nb = BuildTetNeighbors(input);
  ASSERT_TRUE(nb.ok());
  for (int f = 0; f < 4; ++f) {
    ASSERT_NE((*nb)[lone][f], kNoTet);
    input.labels[(*nb)[lone][f]] = 3 + f;
  }
  auto s = MakeSetup(input);
  const Tet tv = s->m.tet(lone);
  for (int32_t v : tv) ASSERT_EQ(s->iface.vertex_class[v], VertexClass::kFixed);
  int k = 0;
  while (k < 6 && !s->flips.is_curve_edge(tv[kTetEdges[k][0]], tv[kTetEdges[k][1]])) ++k;
  ASSERT_LT(k, 6);
  const int32_t a = tv[kTetEdges[k][0]], b = tv[kTetEdges[k][1]];
  topology::EdgeRing ring;
  ASSERT_TRUE(topology::WalkEdgeRing(s->m, lone, kTetEdges[k][0], kTetEdges[k][1], &ring));
  VertexCandidate c;
  s->ctx.bound = topology::kRefused;  // any legal split
  // Without a way to find the curve, there is no record for the new vertex: refused.
  EXPECT_FALSE(refinement::EvalEdgeSplit(s->ctx, s->m, ring, &c));
  const Vec3 pa = s->m.points()[a], pb = s->m.points()[b];
  s->ctx.curve_between = [&](const Vec3& x, const Vec3& y, int32_t* hint) -> int32_t {
    *hint = 0;
    return (x == pa && y == pb) || (x == pb && y == pa) ? 7 : -1;
  };
  ASSERT_TRUE(refinement::EvalEdgeSplit(s->ctx, s->m, ring, &c));
  EXPECT_EQ(c.cls, VertexClass::kCurve);
  EXPECT_EQ(c.parent, -1);
  EXPECT_EQ(c.curve, 7);
  EXPECT_EQ(c.curve_hint, 0);
  // On the segment between the corners (the curve they bound).
  const Vec3 d = (pb - pa).normalized();
  EXPECT_LT((c.point - pa - d.dot(c.point - pa) * d).norm(), 1e-12);
  EXPECT_GT(d.dot(c.point - pa), 0.0);
  EXPECT_LT(d.dot(c.point - pa), (pb - pa).norm());
  for (size_t i = 0; i < c.new_tets.size(); ++i)
    EXPECT_EQ(c.new_labels[i], s->m.label(c.old_tets[i / 2]));  // two new tets per old one
  Apply(*s, c);
  SegmentedMesh out = s->mesh;
  s->m.Compact(out);
  EXPECT_EQ(out.points.size(), input.points.size() + 1);
  EXPECT_EQ(NotPositive(out), 0);
  EXPECT_EQ(std::count(out.labels.begin(), out.labels.end(), 2), 2);  // the lone tet, halved
  const auto vol0 = Volumes(input), vol1 = Volumes(out);
  for (auto [l, v] : vol0) EXPECT_NEAR(vol1.at(l), v, 1e-12) << "label " << l;
  const auto area0 = PairAreas(input), area1 = PairAreas(out);
  ASSERT_EQ(area1.size(), area0.size());
  for (auto [pair, area] : area0) EXPECT_NEAR(area1.at(pair), area, 1e-12);
}

// A sheet of label 1 one tet thick (poly52_small's worst tet, scaled): the tet (2, 3, 1, 0) has
// two faces on the exterior, folding at edge (1, 3), and two on label 2 at edge (0, 2), where its
// 141.5 deg is label 1's own wedge; its 19.4 deg at (2, 3) is a wedge too. The input boundary
// there is a sphere through 1 and 3 bulging out of the chord.
TEST(Refinement, WedgeDivisionOnAFoldPlacesTheSurfaceVertexOnTheInputPatch) {
  SegmentedMesh input;
  input.points = {{-0.0695, -0.4105, -0.3233}, {0.286, -0.4149, 0.0339}, {0.2708, 0.3124, 0.1781},
                  {0.1028, 0.3827, -0.5408},   {-0.0567, -0.1111, 0.6148}, {-0.5334, 0.2414, 0.0372}};
  input.tets = {{2, 3, 1, 0}, {0, 3, 5, 2}, {0, 2, 4, 1}, {0, 5, 4, 2}};
  input.labels = {1, 2, 2, 2};
  for (Tet& t : input.tets)
    ASSERT_GT(Orient3d(input.points[t[0]], input.points[t[1]], input.points[t[2]], input.points[t[3]]), 0);
  auto s = MakeSetup(input);
  for (int32_t v = 0; v < 4; ++v) ASSERT_NE(s->iface.vertex_class[v], VertexClass::kSurface);
  const int32_t t = 0;
  auto largest_of_label_1 = [](const SegmentedMesh& m) {
    double largest = 0;
    for (size_t k = 0; k < m.tets.size(); ++k) {
      if (m.labels[k] != 1) continue;
      const Tet& x = m.tets[k];
      const auto a = DihedralAngles(m.points[x[0]], m.points[x[1]], m.points[x[2]], m.points[x[3]]);
      largest = std::max(largest, *std::max_element(a.begin(), a.end()) * 180 / M_PI);
    }
    return largest;
  };
  ASSERT_GT(largest_of_label_1(input), 141.0);
  const Vec3 mid = 0.5 * (input.points[1] + input.points[3]);
  const Vec3 chord = (input.points[3] - input.points[1]).normalized();
  Vec3 out = mid - 0.5 * (input.points[0] + input.points[2]);
  out = (out - out.dot(chord) * chord).normalized();
  const Vec3 center = mid - 2.0 * out;
  const double radius = (input.points[1] - center).norm();
  ASSERT_NEAR((input.points[3] - center).norm(), radius, 1e-12);
  const double q0 = s->m.quality(t);
  s->ctx.bound = q0 + 1e-4;
  VertexCandidate c;
  // No vertex of the fold's faces is a surface vertex: without the input patches there is no
  // record for the new vertex, and nothing divides the tet's wedges.
  EXPECT_FALSE(refinement::EvalWedgeDivision(s->ctx, s->m, t, 1e-4, &c));
  int pair_lo = -1, pair_hi = -1;
  s->ctx.patches.find = [&](int32_t lo, int32_t hi, const Vec3&, int32_t* hint) {
    pair_lo = lo, pair_hi = hi, *hint = 3;
    return lo == 0 && hi == 1 ? 5 : -1;
  };
  // The patch found from the fold's label pair (label 1 | exterior), the split on its edge: it
  // divides the 141.5 deg wedge but keeps the fold's 140.9 deg in both halves.
  ASSERT_TRUE(refinement::EvalWedgeDivision(s->ctx, s->m, t, 1e-4, &c));
  EXPECT_EQ(pair_lo, 0);
  EXPECT_EQ(pair_hi, 1);
  EXPECT_EQ(c.parent, -1);
  EXPECT_EQ(c.patch, 5);
  EXPECT_EQ(c.patch_hint, 3);
  EXPECT_EQ(c.cls, VertexClass::kSurface);
  EXPECT_TRUE(c.volume_delta.empty());
  {
    auto on_edge = MakeSetup(input);
    Apply(*on_edge, c);
    SegmentedMesh after = on_edge->mesh;
    on_edge->m.Compact(after);
    EXPECT_GT(largest_of_label_1(after), 140.9);
  }
  s->ctx.patches.closest = [&](int32_t patch, const Vec3& p, int32_t* hint) {
    EXPECT_EQ(patch, 5);
    EXPECT_GE(*hint, 0);
    return Vec3(center + radius * (p - center).normalized());
  };
  s->ctx.patches.near = [&](int32_t, const Vec3& p, int32_t*) {
    return std::abs((p - center).norm() - radius) < 0.25;  // (vertex 2 is 0.36 inside)
  };
  // Where the budget (1e-3 of label 1's volume) does not allow leaving the edge, on the edge.
  ASSERT_TRUE(refinement::EvalWedgeDivision(s->ctx, s->m, t, 1e-4, &c));
  EXPECT_TRUE(c.volume_delta.empty());
  // With room in the budget: off it, on the sphere.
  s->budget.Init(s->m, 0.5);
  ASSERT_TRUE(refinement::EvalWedgeDivision(s->ctx, s->m, t, 1e-4, &c));
  EXPECT_EQ(c.cls, VertexClass::kSurface);
  EXPECT_EQ(c.parent, -1);
  EXPECT_EQ(c.patch, 5);
  EXPECT_GT(c.min_q, q0);
  EXPECT_NEAR((c.point - center).norm(), radius, 1e-12);
  const Vec3 off = c.point - input.points[1];
  EXPECT_GT((off - chord.dot(off) * chord).norm(), 1e-3);
  for (int32_t l : c.new_labels) EXPECT_EQ(l, 1);
  {
    // Where a vertex of the fold's faces is a surface vertex, its record gives the patch.
    auto with_record = MakeSetup(input);
    with_record->iface.vertex_class[0] = VertexClass::kSurface;
    with_record->ctx.bound = q0 + 1e-4;
    with_record->ctx.patches = s->ctx.patches;
    with_record->ctx.patches.find = nullptr;
    with_record->ctx.patches.of_vertex = [&](int32_t v, int32_t* hint) {
      EXPECT_EQ(v, 0);
      *hint = 3;
      return 5;
    };
    with_record->budget.Init(with_record->m, 0.5);
    VertexCandidate r;
    ASSERT_TRUE(refinement::EvalWedgeDivision(with_record->ctx, with_record->m, t, 1e-4, &r));
    EXPECT_EQ(r.parent, 0);
    EXPECT_NEAR((r.point - center).norm(), radius, 1e-12);
  }
  Apply(*s, c);
  SegmentedMesh after = s->mesh;
  s->m.Compact(after);
  EXPECT_EQ(after.points.size(), input.points.size() + 1);
  EXPECT_EQ(NotPositive(after), 0);
  EXPECT_LT(largest_of_label_1(after), 139.0);  // the fold opens
  // Label 2 is as it was; label 1's volume changed by what the candidate says (the budget's).
  const auto vol0 = Volumes(input), vol1 = Volumes(after);
  EXPECT_NEAR(vol1.at(2), vol0.at(2), 1e-15);
  ASSERT_EQ(c.volume_delta.size(), 1u);
  EXPECT_EQ(c.volume_delta[0].first, 1);
  EXPECT_NEAR(vol1.at(1) - vol0.at(1), c.volume_delta[0].second, 1e-15);
  EXPECT_TRUE(s->budget.Allows(1, c.volume_delta[0].second));
}

// The smallest material wedge against every edge's per-label angle sums, counted tet by tet.
TEST(Refinement, SmallestMaterialWedgeIsTheLeastPerLabelAngleSumAtAnEdge) {
  SegmentedMesh fold;
  fold.points = {{-0.0695, -0.4105, -0.3233}, {0.286, -0.4149, 0.0339}, {0.2708, 0.3124, 0.1781},
                 {0.1028, 0.3827, -0.5408},   {-0.0567, -0.1111, 0.6148}, {-0.5334, 0.2414, 0.0372}};
  fold.tets = {{2, 3, 1, 0}, {0, 3, 5, 2}, {0, 2, 4, 1}, {0, 5, 4, 2}};
  fold.labels = {1, 2, 2, 2};
  SegmentedMesh grid = MakeLabeledGrid(3, 1.0, {});
  for (size_t t = 0; t < grid.tets.size(); ++t)
    if (grid.points[grid.tets[t][0]][0] < 1.5) grid.labels[t] = 2;
  for (const SegmentedMesh* m : {&fold, &grid}) {
    std::map<std::pair<uint64_t, int32_t>, double> sums;
    for (size_t t = 0; t < m->tets.size(); ++t) {
      const Tet& x = m->tets[t];
      const auto a = DihedralAngles(m->points[x[0]], m->points[x[1]], m->points[x[2]], m->points[x[3]]);
      for (int k = 0; k < 6; ++k)
        sums[{EdgeKey(x[kTetEdges[k][0]], x[kTetEdges[k][1]]), m->labels[t]}] += a[k] * 180 / M_PI;
    }
    double least = 180;
    for (auto [key, sum] : sums)
      if (sum < 179.999) least = std::min(least, sum);
    auto nb = BuildTetNeighbors(*m);
    ASSERT_TRUE(nb.ok());
    EXPECT_NEAR(SmallestMaterialWedge(*m, *nb, 180.0), least, 1e-9);
    if (least < 25.5) EXPECT_NEAR(SmallestMaterialWedge(*m, *nb, 25.5), least, 1e-9);
  }
}

TEST(Refinement, WholeStepKeepsLabelsPatchesCornersAndNumbering) {
  PhantomOptions po;
  po.n = 6;
  po.jitter = 0.3;
  SegmentedMesh mesh = MakeVoxelPhantom(po);
  const SegmentedMesh input = mesh;
  auto nb = BuildTetNeighbors(mesh);
  ASSERT_TRUE(nb.ok());
  auto is = BuildInterfaceStructure(mesh, *nb, 45.0);
  ASSERT_TRUE(is.ok());
  InterfaceStructure iface = *is;
  const size_t n0 = mesh.points.size();
  VertexRecords rec{iface.vertex_class, std::vector<int32_t>(n0, 0), std::vector<int32_t>(n0, 0),
                    std::vector<int32_t>(n0, 0)};
  RefineOptions ro;
  ro.quality_threshold = 3.0;  // every tet
  ro.insertion_threshold = 3.0;
  ro.max_vertices = int64_t(1.3 * double(n0));
  auto r = RefineMesh(mesh, iface, rec, [](int32_t, const Vec3&) { return true; }, ro, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  int64_t contractions = 0, insertions = 0;
  for (const auto& [k, v] : r->counters) {
    if (k.rfind("contract_", 0) == 0) contractions += v;
    if (k.rfind("split_", 0) == 0 || k.rfind("insert_", 0) == 0) insertions += v;
  }
  EXPECT_GT(contractions, 0);
  EXPECT_GT(insertions, 0);
  EXPECT_LE(mesh.points.size(), size_t(1.3 * double(n0)) + 1);
  EXPECT_EQ(rec.cls.size(), mesh.points.size());
  EXPECT_EQ(iface.vertex_class.size(), mesh.points.size());
  EXPECT_EQ(NotPositive(mesh), 0);
  ASSERT_TRUE(BuildTetNeighbors(mesh).ok());  // conforming
  EXPECT_EQ(std::set<int32_t>(mesh.labels.begin(), mesh.labels.end()),
            std::set<int32_t>(input.labels.begin(), input.labels.end()));
  const auto a0 = PairAreas(input), a1 = PairAreas(mesh);
  ASSERT_EQ(a0.size(), a1.size());
  for (auto [pair, a] : a0) EXPECT_TRUE(a1.count(pair));
  const auto v0 = Volumes(input), v1 = Volumes(mesh);
  for (auto [l, v] : v0) EXPECT_NEAR(v1.at(l), v, 1e-3 * std::abs(v)) << "label " << l;
  // Corners stay, exactly where they were.
  std::set<std::array<double, 3>> out_points;
  for (const Vec3& q : mesh.points) out_points.insert({q.x(), q.y(), q.z()});
  for (size_t v = 0; v < n0; ++v)
    if (is->vertex_class[v] == VertexClass::kFixed) {
      EXPECT_TRUE(out_points.count({input.points[v].x(), input.points[v].y(), input.points[v].z()}))
          << "corner " << v << " moved or removed";
    }
  // Numbering: the surviving input vertices first, in input order, then the new ones.
  size_t k = 0, survivors = 0;
  for (size_t v = 0; v < n0 && k < mesh.points.size(); ++v)
    if (mesh.points[k] == input.points[v]) ++k, ++survivors;
  // (A contraction may also take back a vertex inserted before it.)
  EXPECT_GE(survivors, n0 - size_t(contractions));
  EXPECT_LT(survivors, n0);
  std::set<std::array<double, 3>> in_points;
  for (const Vec3& q : input.points) in_points.insert({q.x(), q.y(), q.z()});
  for (size_t v = k; v < mesh.points.size(); ++v)
    EXPECT_FALSE(in_points.count({mesh.points[v].x(), mesh.points[v].y(), mesh.points[v].z()}));
}

// The batches' evaluations run side by side; the operations are applied in the serial order,
// and an evaluation overtaken by the batch's own operations is redone: the step gives the same
// mesh, bit for bit, at one thread and at two.
TEST(Refinement, StepGivesTheSameMeshWhateverTheThreadCount) {
  PhantomOptions po;
  po.n = 6;
  po.jitter = 0.3;
  const SegmentedMesh input = MakeVoxelPhantom(po);
  auto nb = BuildTetNeighbors(input);
  ASSERT_TRUE(nb.ok());
  auto is = BuildInterfaceStructure(input, *nb, 45.0);
  ASSERT_TRUE(is.ok());
  const size_t n0 = input.points.size();
  SegmentedMesh out[2] = {input, input};
  std::map<std::string, int64_t> counters[2];
  for (int k = 0; k < 2; ++k) {
    InterfaceStructure iface = *is;
    VertexRecords rec{iface.vertex_class, std::vector<int32_t>(n0, 0),
                      std::vector<int32_t>(n0, 0), std::vector<int32_t>(n0, 0)};
    RefineOptions ro;
    ro.quality_threshold = 3.0;  // every tet
    ro.insertion_threshold = 3.0;
    ro.max_vertices = int64_t(1.3 * double(n0));
    ro.threads = k + 1;
    auto r = RefineMesh(out[k], iface, rec, [](int32_t, const Vec3&) { return true; }, ro, nullptr);
    ASSERT_TRUE(r.ok()) << r.status();
    for (const auto& [name, v] : r->counters)
      if (name.rfind("ms_", 0) != 0 && name.rfind("cpu_ms", 0) != 0) counters[k][name] = v;
    EXPECT_EQ(NotPositive(out[k]), 0);
  }
  EXPECT_NE(out[0].points.size(), n0);  // the vertex set did change
  EXPECT_GT(counters[0]["evaluated_again"], 0);  // some evaluations were overtaken
  EXPECT_EQ(out[0].points, out[1].points);
  EXPECT_EQ(out[0].tets, out[1].tets);
  EXPECT_EQ(out[0].labels, out[1].labels);
  EXPECT_EQ(counters[0], counters[1]);
}

TEST(Refinement, AggressiveModeBeatsDefaultModeWithinTheFidelityBounds) {
  PhantomOptions po;
  po.n = 8;
  po.jitter = 0.3;
  const SegmentedMesh input = MakeVoxelPhantom(po);
  SegmentedMesh def = input, agg = input;
  ImproveOptions o;
  o.threads = 2;
  auto rd = Improve(def, o);
  ASSERT_TRUE(rd.ok()) << rd.status();
  o.mode = "aggressive";
  auto ra = Improve(agg, o);
  ASSERT_TRUE(ra.ok()) << ra.status();
  EXPECT_EQ(def.points.size(), input.points.size());
  EXPECT_LE(double(agg.points.size()), 1.3 * double(input.points.size()) + 1);
  EXPECT_EQ(NotPositive(agg), 0);
  ASSERT_TRUE(BuildTetNeighbors(agg).ok());
  const auto v0 = Volumes(input), v1 = Volumes(agg);
  for (auto [l, v] : v0) EXPECT_NEAR(v1.at(l), v, 1e-3 * std::abs(v)) << "label " << l;
  EXPECT_EQ(PairAreas(agg).size(), PairAreas(input).size());
  // Aggressive mode works on the tets that miss the targets (Q 0.3, 25 deg, 140 deg): it beats
  // default mode's angles, or meets the targets where default mode already does (its measure
  // trades anything above them; with the interfaces bounded both ways, default mode's fairing
  // keeps this phantom's voxel angles, 26.2..127.7 deg).
  EXPECT_GT(ra->final.dihedral_min, std::min(rd->final.dihedral_min + 1.0, 25.0));
  EXPECT_LT(ra->final.dihedral_max, std::max(rd->final.dihedral_max, 140.0));
  // Q counts as met at 0.3 (the targets measure trades Q above it for angles).
  EXPECT_GE(ra->final.q_min, std::min(0.3, rd->final.q_min));
}

// Aggressive mode's last steps where Q is under 0.3 (a max-min on Q alone and the targets polish,
// in turn, five steps) end with the best mesh of the sequence: meeting no fewer of the three
// targets than where they started (the smallest-angle one min(25 deg, the input's smallest
// material wedge - 0.5 deg)) and, meeting as many, none of the worst terms (each capped at 1,
// sorted, lowest first) lower; and where a step is not the best so far and nothing follows it,
// the best positions are put back. The max-min on Q never lowers the worst Q.
TEST(Refinement, AggressiveModesQPolishEndsWithTheBestMeshItMade) {
  double min_target = 25;
  auto terms = [&](const QualityStats& s) {
    const double deg = M_PI / 180;
    std::array<double, 3> t = {s.q_min / 0.3, std::sin(s.dihedral_min * deg) / std::sin(min_target * deg),
                               s.dihedral_max <= 90 ? 2.0 : std::sin(s.dihedral_max * deg) / std::sin(140 * deg)};
    for (double& x : t) x = std::min(x, 1.0);
    std::sort(t.begin(), t.end());
    return t;
  };
  auto met = [](const std::array<double, 3>& t) { return int(t[0] >= 1) + int(t[1] >= 1) + int(t[2] >= 1); };
  int ran = 0;
  for (uint64_t seed : {1, 2, 3}) {
    PhantomOptions po;
    po.n = 6;
    po.jitter = 0.35;
    po.seed = seed;
    SegmentedMesh mesh = MakeVoxelPhantom(po);
    for (Vec3& p : mesh.points) p.z() *= 0.5;  // flattened: Q under 0.3 is left for the last steps
    auto nb = BuildTetNeighbors(mesh);
    ASSERT_TRUE(nb.ok());
    min_target = std::max(1.0, std::min(25.0, SmallestMaterialWedge(mesh, *nb, 25.5) - 0.5));
    ImproveOptions o;
    o.mode = "aggressive";
    o.threads = 2;
    o.outer_iterations = 1;
    o.aggressive_rounds = 1;
    std::vector<StepReport> reports;
    ASSERT_TRUE(Improve(mesh, o, [&](const StepReport& r) { reports.push_back(r); }).ok());
    size_t first = 0;  // the first polish_q
    while (first < reports.size() && reports[first].step != "polish_q") ++first;
    if (first == reports.size()) continue;
    ++ran;
    ASSERT_EQ(reports[first - 1].step, "polish");
    const QualityStats& start = reports[first - 1].stats;
    EXPECT_LT(start.q_min, 0.3);
    EXPECT_GE(reports[first].stats.q_min, start.q_min);
    size_t end = first;  // the last step of the sequence
    while (end + 1 < reports.size() && (reports[end + 1].step == "polish" || reports[end + 1].step == "polish_q")) ++end;
    EXPECT_LE(end - first, 4u);
    const QualityStats& last = reports[end].stats;
    const auto a = terms(last), b = terms(start);
    EXPECT_GE(met(a), met(b)) << "seed " << seed;
    for (int k = 0; k < 3 && met(a) == met(b); ++k)
      if (std::abs(a[k] - b[k]) > 1e-3) {
        EXPECT_GT(a[k], b[k]) << "seed " << seed << " term " << k;
        break;
      }
    // Put back to the start where no step was better: the same extremes.
    bool any_better = false;
    for (size_t i = first; i <= end; ++i) any_better |= reports[i].counters.at("best_so_far") != 0;
    if (!any_better) {
      EXPECT_EQ(last.q_min, start.q_min);
      EXPECT_EQ(last.dihedral_min, start.dihedral_min);
      EXPECT_EQ(last.dihedral_max, start.dihedral_max);
    }
  }
  EXPECT_GT(ran, 0);  // the steps did run on some of these meshes
}

TEST(Refinement, AggressiveModeGivesTheSameMeshWhateverTheThreadCount) {
  PhantomOptions po;
  po.n = 6;
  po.jitter = 0.3;
  const SegmentedMesh input = MakeVoxelPhantom(po);
  SegmentedMesh one = input, two = input;
  ImproveOptions o;
  o.mode = "aggressive";
  o.outer_iterations = 2;
  // With the input's 26 deg as the moves' floor the vertex count happens to come back to the
  // input's: this test is about the vertex operations' determinism, so without the floor.
  o.keep_min_dihedral = false;
  o.threads = 1;
  ASSERT_TRUE(Improve(one, o).ok());
  o.threads = 2;
  ASSERT_TRUE(Improve(two, o).ok());
  ASSERT_NE(one.points.size(), input.points.size());  // the vertex set did change
  EXPECT_EQ(one.points, two.points);  // bit for bit
  EXPECT_EQ(one.tets, two.tets);
  EXPECT_EQ(one.labels, two.labels);
}

}  // namespace
}  // namespace tetflow
