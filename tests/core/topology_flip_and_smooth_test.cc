// Composite operations (an operation, then one interior vertex moved to its max-min position):
// the vertex placement on hand-made stars, and whole sweeps where only interior vertices may
// move, labels and volumes are kept exactly and the worst tet gets better than with the
// single operations alone.
#include <cmath>
#include <cstdio>
#include <iterator>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "core/interfaces/interface_structure.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/orientation.h"
#include "core/quality/tet_quality.h"
#include "core/topology/flip_measure.h"
#include "core/topology/invariants.h"
#include "core/topology/legality.h"
#include "core/topology/topology.h"
#include "core/topology/vertex_placement.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using topology::FlipMeasure;

// The octahedron (+-1 on each axis) around vertex 6, as 8 positively oriented tets.
std::vector<Tet> OctahedronStar(const std::vector<Vec3>& p) {
  std::vector<Tet> tets;
  for (int sx : {0, 1})
    for (int sy : {2, 3})
      for (int sz : {4, 5}) {
        Tet t = {6, sx, sy, sz};
        if (Orient3d(p[t[0]], p[t[1]], p[t[2]], p[t[3]]) < 0) std::swap(t[2], t[3]);
        tets.push_back(t);
      }
  return tets;
}

std::vector<Vec3> Octahedron(const Vec3& centre) {
  return {Vec3(1, 0, 0), Vec3(-1, 0, 0), Vec3(0, 1, 0), Vec3(0, -1, 0),
          Vec3(0, 0, 1), Vec3(0, 0, -1), centre};
}

double StarMin(const std::vector<Vec3>& p, const std::vector<Tet>& tets, const Vec3& x) {
  double q = 2;
  for (const Tet& t : tets) {
    Vec3 v[4];
    for (int i = 0; i < 4; ++i) v[i] = t[i] == 6 ? x : p[t[i]];
    q = std::min(q, topology::TetFlipMeasure(FlipMeasure::kQDihedral, v[0], v[1], v[2], v[3]));
  }
  return q;
}

TEST(VertexPlacement, MovesAnOffCentreVertexToTheCentreOfItsOctahedron) {
  const std::vector<Vec3> p = Octahedron(Vec3(0.45, -0.3, 0.2));
  const std::vector<Tet> star = OctahedronStar(p);
  const double q_start = StarMin(p, star, p[6]);
  const double q_centre = StarMin(p, star, Vec3::Zero());  // the max-min position, by symmetry
  Vec3 pos;
  const double q = topology::MaxMinVertexPosition(p, 6, star.data(), static_cast<int>(star.size()),
                                                  FlipMeasure::kQDihedral, &pos);
  std::printf("octahedron: worst %.4f -> %.4f (centre %.4f), moved to (%.4f %.4f %.4f)\n",
              q_start, q, q_centre, pos.x(), pos.y(), pos.z());
  EXPECT_GT(q, q_start + 0.2);
  EXPECT_GT(q, 0.99 * q_centre);
  EXPECT_LT(pos.norm(), 0.02);
  EXPECT_DOUBLE_EQ(q, StarMin(p, star, pos));  // what it returns is the minimum where it goes
  for (const Tet& t : star) {
    Vec3 v[4];
    for (int i = 0; i < 4; ++i) v[i] = t[i] == 6 ? pos : p[t[i]];
    EXPECT_GT(CertainOrientation(v[0], v[1], v[2], v[3]), 0);
  }
}

TEST(VertexPlacement, RefusesAStarThatIsNotPositiveAtTheStart) {
  std::vector<Vec3> p = Octahedron(Vec3(0.2, 0.1, 0));
  const std::vector<Tet> star = OctahedronStar(p);
  p[6] = Vec3(1.5, 0, 0);  // outside the octahedron: the tets on the -x side invert
  Vec3 pos;
  EXPECT_EQ(topology::MaxMinVertexPosition(p, 6, star.data(), static_cast<int>(star.size()),
                                           FlipMeasure::kQDihedral, &pos),
            topology::kRefused);
  EXPECT_EQ(pos, p[6]);
}

int TwoLabels(int i, int, int) { return i < 3 ? 1 : 2; }

// 6^3 Kuhn grid, labels 1 | 2 split by the plane x = 3; interior vertices moved at random by up
// to `amplitude`, the interface and boundary vertices left in place (so that every
// interface and boundary triangle is the input's and only interior vertices are free).
SegmentedMesh ShakenInterior(double amplitude, uint32_t seed) {
  SegmentedMesh m = testing::CubeGrid(6, TwoLabels);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-amplitude, amplitude);
  for (Vec3& p : m.points) {
    const double dx = u(rng), dy = u(rng), dz = u(rng);
    const bool surface = p.x() == 0 || p.x() == 6 || p.x() == 3 || p.y() == 0 || p.y() == 6 ||
                         p.z() == 0 || p.z() == 6;
    if (!surface) p += Vec3(dx, dy, dz);
  }
  return m;
}

InterfaceStructure Iface(const SegmentedMesh& m) {
  auto nb = BuildTetNeighbors(m);
  EXPECT_TRUE(nb.ok()) << nb.status();
  auto s = BuildInterfaceStructure(m, *nb, 45.0);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *s : InterfaceStructure{};
}

double QMin(const SegmentedMesh& m) {
  double q = 2;
  for (size_t t = 0; t < m.tets.size(); ++t) q = std::min(q, TetQ(m, t));
  return q;
}

int64_t Composites(const TopologyReport& r) {
  int64_t n = 0;
  for (const auto& [k, v] : r.counters)
    if (k.size() > 7 && k.compare(k.size() - 7, 7, "+smooth") == 0) n += v;
  return n;
}

TEST(FlipAndSmooth, SweepMovesOnlyInteriorVerticesAndBeatsTheSingleOperations) {
  SegmentedMesh m = ShakenInterior(0.35, 3);
  ASSERT_GT(QMin(m), 0) << "the shaking inverted a tet; pick another seed";
  const SegmentedMesh input = m;
  const InterfaceStructure iface = Iface(m);
  TopologyOptions o;
  o.interface_flips = false;  // every interface and boundary triangle stays the input's
  o.passes = 8;
  o.flip_and_smooth_threshold = 0;
  SegmentedMesh single = m;
  auto r0 = ImproveTopology(single, iface, o);
  ASSERT_TRUE(r0.ok()) << r0.status();
  EXPECT_EQ(single.points, input.points) << "threshold 0: no vertex may move";
  EXPECT_EQ(Composites(*r0), 0);
  o.flip_and_smooth_threshold = 0.3;
  auto r = ImproveTopology(m, iface, o);
  ASSERT_TRUE(r.ok()) << r.status();
  std::printf("shaken grid: Q min %.4f, single operations %.4f, with composites %.4f (%lld)\n",
              QMin(input), QMin(single), QMin(m), (long long)Composites(*r));
  EXPECT_GT(Composites(*r), 0);
  EXPECT_GT(QMin(m), QMin(single) + 0.01);
  auto inv = topology::CompareTopology(input, m, iface);
  ASSERT_TRUE(inv.ok()) << inv.status();
  EXPECT_EQ(inv->Violations(1e-12), "");  // no interface vertex moved; volumes to rounding
  EXPECT_GT(inv->interior_vertices_moved, 0);
  EXPECT_LT(inv->max_relative_volume_change, 1e-12);
  EXPECT_EQ(inv->interface_triangles_new, 0);
  EXPECT_EQ(inv->interface_triangles_before, inv->interface_triangles_after);
  for (size_t v = 0; v < m.points.size(); ++v)
    if (iface.vertex_class[v] != VertexClass::kInterior)
      ASSERT_EQ(m.points[v], input.points[v]) << "vertex " << v << " is not interior";
}

// Composites are looked for in the parallel evaluation and used at commit only when nothing they
// read has changed (the stars of the vertices they tried to move, too): with 1, 2 and 3 threads
// the same operations are applied and the same vertices moved as when every bad tet is
// evaluated at its turn (reuse_evaluations off), and composites found in parallel are used
// (else the test would not exercise the check).
TEST(FlipAndSmooth, ParallelCompositesGiveTheSequentialResult) {
  const SegmentedMesh input = ShakenInterior(0.35, 3);
  const InterfaceStructure iface = Iface(input);
  SegmentedMesh reference = input;
  {
    TopologyOptions o;
    o.passes = 8;
    o.flip_and_smooth_threshold = 0.3;
    o.reuse_evaluations = false;
    auto r = ImproveTopology(reference, iface, o);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->counters.at("composites_reused"), 0);
    EXPECT_EQ(r->counters.at("evaluations_reused"), 0);
  }
  std::vector<SegmentedMesh> out;
  std::vector<std::map<std::string, int64_t>> counters;
  for (int threads : {1, 2, 3}) {
    SegmentedMesh m = input;
    TopologyOptions o;
    o.passes = 8;
    o.flip_and_smooth_threshold = 0.3;
    o.threads = threads;
    auto r = ImproveTopology(m, iface, o);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_GT(Composites(*r), 0);
    out.push_back(m);
    for (auto it = r->counters.begin(); it != r->counters.end();)  // ms_*: times
      it = it->first.rfind("ms_", 0) == 0 ? r->counters.erase(it) : std::next(it);
    counters.push_back(r->counters);
  }
  for (size_t k = 0; k < out.size(); ++k) {
    EXPECT_EQ(out[k].tets, reference.tets) << k + 1 << " threads";
    EXPECT_EQ(out[k].labels, reference.labels) << k + 1 << " threads";
    EXPECT_EQ(out[k].points, reference.points) << k + 1 << " threads";
    EXPECT_EQ(counters[k], counters[0]) << k + 1 << " threads";
  }
  EXPECT_GT(counters[0].at("composites_reused"), 0);
  EXPECT_NE(reference.points, input.points) << "no composite was applied: the test shows nothing";
}

TEST(FlipAndSmooth, ThresholdOutOfRangeRefused) {
  SegmentedMesh m = ShakenInterior(0.3, 3);
  TopologyOptions o;
  o.flip_and_smooth_threshold = 1.5;
  auto r = ImproveTopology(m, {}, o);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(r.status().message()).find("flip_and_smooth_threshold 1.5"),
            std::string::npos)
      << r.status();
}

}  // namespace
}  // namespace tetflow
