// Algorithm 1 on whole meshes: a perturbed three-label grid with flat interfaces and, when the
// shared corpus is present, a real TetGen mesh. Every invariant is checked independently
// (CompareTopology), the worst quality improves, the result is deterministic, cancellation
// leaves a valid mesh, bad input is refused with a message.
#include <algorithm>
#include <cmath>
#include <iterator>
#include <map>
#include <string>
#include <vector>
#include <cstdio>
#include <random>

#include "gtest/gtest.h"
#include "core/interfaces/interface_structure.h"
#include "core/io/mesh_io.h"
#include "core/mesh/adjacency.h"
#include "core/quality/tet_quality.h"
#include "core/topology/invariants.h"
#include "core/topology/mutable_mesh.h"
#include "core/topology/topology.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

int ThreeLabels(int i, int j, int) { return i < 3 ? 1 : (j < 3 ? 2 : 3); }

// 6^3 Kuhn grid, labels 1 | 2 | 3 split by the planes x = 3 and (for x > 3) y = 3. Vertices are
// moved at random but only within the planes they lie on, so every interface and the exterior
// boundary stay flat, and the curves (the lines where those planes meet) stay put.
SegmentedMesh PerturbedGrid(double amplitude, uint32_t seed) {
  SegmentedMesh m = testing::CubeGrid(6, ThreeLabels);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-amplitude, amplitude);
  for (Vec3& p : m.points) {
    const bool fx = p.x() == 0 || p.x() == 6 || p.x() == 3;
    const bool fy = p.y() == 0 || p.y() == 6 || (p.y() == 3 && p.x() >= 3);
    const bool fz = p.z() == 0 || p.z() == 6;
    const double dx = u(rng), dy = u(rng), dz = u(rng);
    if (int(fx) + int(fy) + int(fz) >= 2) continue;  // on a curve or a corner
    if (!fx) p.x() += dx;
    if (!fy) p.y() += dy;
    if (!fz) p.z() += dz;
  }
  return m;
}

struct Figures {
  double q_min = 2;
  int64_t below_02 = 0;
};
Figures Measure(const SegmentedMesh& m) {
  Figures f;
  for (size_t t = 0; t < m.tets.size(); ++t) {
    const double q = TetQ(m, t);
    f.q_min = std::min(f.q_min, q);
    f.below_02 += q < 0.2;
  }
  return f;
}

InterfaceStructure Iface(const SegmentedMesh& m) {
  auto nb = BuildTetNeighbors(m);
  EXPECT_TRUE(nb.ok()) << nb.status();
  auto s = BuildInterfaceStructure(m, *nb, 45.0);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *s : InterfaceStructure{};
}

std::string Counters(const TopologyReport& r) {
  std::string s;
  for (const auto& [k, v] : r.counters) s += k + "=" + std::to_string(v) + " ";
  return s;
}

TEST(TopologySweep, PerturbedGridImprovesAndKeepsEveryInvariant) {
  SegmentedMesh m = PerturbedGrid(0.3, 11);
  const Figures f0 = Measure(m);
  ASSERT_GT(f0.q_min, 0) << "perturbation inverted a tet; pick another seed";
  const SegmentedMesh before = m;
  const InterfaceStructure iface = Iface(m);
  ASSERT_FALSE(iface.curve_edges.empty());
  TopologyOptions o;
  o.passes = 8;
  auto r = ImproveTopology(m, iface, o);
  ASSERT_TRUE(r.ok()) << r.status();
  const Figures f1 = Measure(m);
  std::printf("grid: Q min %.4f -> %.4f, Q<0.2 %lld -> %lld, tets %zu -> %zu; %s\n", f0.q_min,
              f1.q_min, (long long)f0.below_02, (long long)f1.below_02, before.tets.size(),
              m.tets.size(), Counters(*r).c_str());
  EXPECT_GT(f1.q_min, f0.q_min + 0.05);
  EXPECT_LT(f1.below_02, f0.below_02);
  EXPECT_GT(r->counters.at("flip23") + r->counters.at("flip32") + r->counters.at("flip44"), 0);
  EXPECT_GT(r->counters.count("interface_edge_removal") + r->counters.count("flip22") +
                r->counters.count("boundary_edge_removal"),
            0u)
      << "no interface or boundary operation was ever used";
  auto inv = topology::CompareTopology(before, m, iface);
  ASSERT_TRUE(inv.ok()) << inv.status();
  EXPECT_EQ(inv->Violations(1e-3), "");
  // The interfaces are exactly flat: a replaced triangle lies in the plane up to rounding, and
  // neither areas nor volumes change beyond rounding.
  EXPECT_GT(inv->interface_triangles_new, 0);
  EXPECT_LT(inv->max_new_triangle_angle_deg, 1e-5);
  EXPECT_LT(inv->max_relative_volume_change, 1e-12);
  EXPECT_LT(inv->max_relative_area_change, 1e-12);
  EXPECT_EQ(inv->interface_triangles_before, inv->interface_triangles_after);
}

TEST(TopologySweep, ReturnsTheAdjacencyOfTheNewTets) {
  SegmentedMesh m = PerturbedGrid(0.3, 11);
  const InterfaceStructure iface = Iface(m);
  const auto tets_before = m.tets;
  TetNeighbors nb;
  auto r = ImproveTopology(m, iface, TopologyOptions{}, nullptr, &nb);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_NE(m.tets, tets_before) << "nothing was flipped: the test shows nothing";
  auto want = BuildTetNeighbors(m);
  ASSERT_TRUE(want.ok()) << want.status();
  EXPECT_EQ(nb, *want);
}

TEST(TopologySweep, DeterministicWhateverTheThreadCount) {
  SegmentedMesh a = PerturbedGrid(0.3, 5), b = a;
  const InterfaceStructure iface = Iface(a);
  TopologyOptions o;
  o.threads = 1;
  ASSERT_TRUE(ImproveTopology(a, iface, o).ok());
  o.threads = 2;
  ASSERT_TRUE(ImproveTopology(b, iface, o).ok());
  EXPECT_EQ(a.tets, b.tets);
  EXPECT_EQ(a.labels, b.labels);
  EXPECT_NE(a.tets, PerturbedGrid(0.3, 5).tets) << "nothing was flipped: the test shows nothing";
}

// The bad tets are evaluated in parallel blocks and an evaluation is reused only when nothing it
// read has changed: with 1, 2 and 3 threads the same operations are applied as when every bad
// tet is evaluated at its turn (reuse_evaluations off), and both reused and redone evaluations
// occur (else the test would not exercise the check).
TEST(TopologySweep, ParallelEvaluationReusedOnlyWhereValid) {
  const SegmentedMesh input = PerturbedGrid(0.35, 9);
  const InterfaceStructure iface = Iface(input);
  SegmentedMesh reference = input;
  {
    TopologyOptions o;
    o.reuse_evaluations = false;
    auto r = ImproveTopology(reference, iface, o);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->counters.at("evaluations_reused"), 0);
  }
  std::vector<SegmentedMesh> out;
  std::vector<std::map<std::string, int64_t>> counters;
  for (int threads : {1, 2, 3}) {
    SegmentedMesh m = input;
    TopologyOptions o;
    o.threads = threads;
    auto r = ImproveTopology(m, iface, o);
    ASSERT_TRUE(r.ok()) << r.status();
    out.push_back(m);
    for (auto it = r->counters.begin(); it != r->counters.end();)  // ms_*: times
      it = it->first.rfind("ms_", 0) == 0 ? r->counters.erase(it) : std::next(it);
    counters.push_back(r->counters);
  }
  for (size_t k = 0; k < out.size(); ++k) {
    EXPECT_EQ(out[k].tets, reference.tets) << k + 1 << " threads";
    EXPECT_EQ(out[k].points, reference.points) << k + 1 << " threads";
    EXPECT_EQ(counters[k], counters[0]) << k + 1 << " threads";
  }
  EXPECT_GT(counters[0].at("evaluations_reused"), 0);
  EXPECT_GT(counters[0].at("evaluations_redone"), 0);
}

// touched_vertices marks every vertex whose star changed (the pipeline keeps the interior step's
// settled vertices elsewhere): a vertex whose set of tets differs, or that moved, is marked.
TEST(TopologySweep, TouchedVerticesCoverEveryChangedStar) {
  SegmentedMesh m = PerturbedGrid(0.35, 9);
  const SegmentedMesh before = m;
  const InterfaceStructure iface = Iface(m);
  auto r = ImproveTopology(m, iface, TopologyOptions{});
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->touched_vertices.size(), m.points.size());
  auto stars = [](const SegmentedMesh& mesh) {
    std::vector<std::vector<Tet>> s(mesh.points.size());
    for (Tet t : mesh.tets) {
      std::sort(t.begin(), t.end());
      for (int32_t v : t) s[v].push_back(t);
    }
    for (auto& x : s) std::sort(x.begin(), x.end());
    return s;
  };
  const auto s0 = stars(before), s1 = stars(m);
  int64_t changed = 0, marked = 0;
  for (size_t v = 0; v < m.points.size(); ++v) {
    const bool c = s0[v] != s1[v] || before.points[v] != m.points[v];
    changed += c;
    marked += r->touched_vertices[v] != 0;
    if (c) EXPECT_TRUE(r->touched_vertices[v]) << "vertex " << v << "'s star changed unmarked";
  }
  EXPECT_GT(changed, 0) << "nothing was flipped: the test shows nothing";
  std::printf("stars changed %lld, vertices marked %lld\n", (long long)changed, (long long)marked);
}

TEST(TopologySweep, CancelledLeavesAValidMesh) {
  SegmentedMesh m = PerturbedGrid(0.3, 11);
  const SegmentedMesh before = m;
  const InterfaceStructure iface = Iface(m);
  // The first poll of the sweeps: after those of the face matching in MutableMesh::Build.
  int build_polls = 0;
  ASSERT_TRUE(topology::MutableMesh::Build(m, topology::FlipMeasure::kQDihedral,
                                           [&] { return ++build_polls < 0; })
                  .ok());
  int polls = 0;
  auto r = ImproveTopology(m, iface, TopologyOptions{}, [&] { return ++polls > build_polls + 1; });
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kCancelled) << r.status();
  EXPECT_NE(std::string(r.status().message()).find("pass 1"), std::string::npos) << r.status();
  auto inv = topology::CompareTopology(before, m, iface);
  ASSERT_TRUE(inv.ok()) << inv.status();
  EXPECT_EQ(inv->Violations(1e-3), "");
  EXPECT_NE(m.tets, before.tets) << "cancelled before anything was done";
}

TEST(TopologySweep, BadInputRefusedWithAMessage) {
  SegmentedMesh m = PerturbedGrid(0.3, 11);
  TopologyOptions o;
  o.quality_threshold = 1.5;
  auto r = ImproveTopology(m, {}, o);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(r.status().message()).find("quality_threshold"), std::string::npos);
  InterfaceStructure wrong;
  wrong.vertex_class.resize(3);
  r = ImproveTopology(m, wrong, TopologyOptions{});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(r.status().message()).find("vertex classes"), std::string::npos);
  SegmentedMesh dup = m;
  dup.tets.push_back(dup.tets[0]);
  dup.labels.push_back(1);
  r = ImproveTopology(dup, {}, TopologyOptions{});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(r.status().message()).find("not conforming"), std::string::npos)
      << r.status();
}

TEST(TopologySweep, TetgenCorpusMesh) {
  CORPUS_OR_SKIP(path, "tetgen_regions_small.mesh");
  auto read = ReadMesh(path);
  ASSERT_TRUE(read.ok()) << read.status();
  SegmentedMesh m = std::move(*read);
  const SegmentedMesh before = m;
  const InterfaceStructure iface = Iface(m);
  const Figures f0 = Measure(m);
  auto r = ImproveTopology(m, iface, TopologyOptions{});
  ASSERT_TRUE(r.ok()) << r.status();
  const Figures f1 = Measure(m);
  std::printf("tetgen_regions_small: Q min %.4f -> %.4f, Q<0.2 %lld -> %lld; %s\n", f0.q_min,
              f1.q_min, (long long)f0.below_02, (long long)f1.below_02, Counters(*r).c_str());
  EXPECT_GT(f1.q_min, f0.q_min);
  EXPECT_LT(f1.below_02, f0.below_02 * 7 / 10);  // flips alone: 3717 -> 2248
  auto inv = topology::CompareTopology(before, m, iface);
  ASSERT_TRUE(inv.ok()) << inv.status();
  EXPECT_EQ(inv->Violations(1e-3), "");
  std::printf("  volume change %.3g, area change %.3g, new interface triangles %lld (max angle %.3f deg)\n",
              inv->max_relative_volume_change, inv->max_relative_area_change,
              (long long)inv->interface_triangles_new, inv->max_new_triangle_angle_deg);
}

}  // namespace
}  // namespace tetflow
