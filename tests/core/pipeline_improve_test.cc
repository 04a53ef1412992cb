// Improve(): step order and reports, fidelity on staircase input, determinism across thread
// counts, cancellation, and the option table.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/geometry/move_guard.h"
#include "core/geometry/original_interface.h"
#include "core/geometry/steps.h"
#include "core/geometry/tet_measure.h"
#include "core/interfaces/interface_structure.h"
#include "core/mesh/example_meshes.h"
#include "core/mesh/orientation.h"
#include "core/pipeline/options.h"
#include "core/pipeline/pipeline.h"
#include "core/quality/tet_quality.h"
#include "core/topology/flip_measure.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using testing::CubeGrid;

int Ball(int i, int j, int k) {
  const double c = 5, x = i + 0.5 - c, y = j + 0.5 - c, z = k + 0.5 - c;
  return x * x + y * y + z * z < 3.2 * 3.2 ? 2 : 1;
}

SegmentedMesh Jittered(int n, int (*label)(int, int, int), unsigned seed) {
  SegmentedMesh m = CubeGrid(n, label);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.15, 0.15);
  for (auto& p : m.points)
    if (p.minCoeff() > 0 && p.maxCoeff() < n) p += Vec3(u(rng), u(rng), u(rng));
  return m;
}

ImproveOptions Geometric() {
  ImproveOptions o;
  o.topology = false;
  o.patch_fairing = true;  // every geometric step
  o.outer_iterations = 2;
  return o;
}

TEST(Improve, ReportsEveryStepInThePapersOrder) {
  SegmentedMesh m = Jittered(5, [](int i, int, int) { return i < 2 ? 1 : 2; }, 1);
  const std::vector<int32_t> labels = m.labels;
  std::vector<StepReport> reports;
  ImproveOptions o = Geometric();
  o.stop_when_stalled = false;
  auto r = Improve(m, o, [&](const StepReport& s) { reports.push_back(s); });
  ASSERT_TRUE(r.ok()) << r.status();
  const std::vector<std::string> round = {"curve_fairing", "curve_regularization", "patch_fairing",
                                          "patch_regularization", "interior_smoothing"};
  // No polish without the topology step; the volume correction comes last.
  ASSERT_EQ(reports.size(), 3 + 2 * round.size());
  EXPECT_EQ(reports.front().step, "input");
  EXPECT_EQ(reports[reports.size() - 2].step, "volume_correction");
  EXPECT_EQ(reports.back().step, "final");
  for (size_t k = 0; k < 2 * round.size(); ++k) {
    const StepReport& s = reports[1 + k];
    EXPECT_EQ(s.step, round[k % round.size()]);
    EXPECT_EQ(s.iteration, int(1 + k / round.size()));
    EXPECT_EQ(s.stats.inverted, 0) << s.step;
    EXPECT_LE(s.max_volume_drift, 1e-3) << s.step;
    EXPECT_EQ(s.volume_drift.size(), 2u);
    EXPECT_GE(s.elapsed_seconds, reports[k].elapsed_seconds);
  }
  EXPECT_EQ(m.labels, labels);
  // Fairing may trade quality above the floor for smoothness, never below it.
  EXPECT_GE(r->final.q_min, std::min(r->initial.q_min, o.quality_floor));
  EXPECT_EQ(r->steps, int(reports.size()));
}

// min over tets of min(Q, dihedral score): what the polish raises.
double WorstQDihedral(const SegmentedMesh& m) {
  double w = 1e300;
  for (const Tet& t : m.tets) {
    const Vec3* q[4] = {&m.points[t[0]], &m.points[t[1]], &m.points[t[2]], &m.points[t[3]]};
    w = std::min(w, MeasureTet(TetMeasure::kQDihedral, q));
  }
  return w;
}

TEST(Improve, PolishRaisesTheWorstOfQAndDihedralsAndOnlyTouchesVerticesOfPoorTets) {
  // Interior smoothing on Q alone leaves tets that are fine by Q and poor by angle; the polish
  // (max-min on min(Q, dihedral score)) must not lower that worst and must move only vertices
  // of tets scoring below its target.
  SegmentedMesh m = Jittered(6, [](int i, int j, int) { return i + j < 6 ? 1 : 2; }, 3);
  for (auto& p : m.points)  // squash: flat tets with small dihedral angles everywhere
    p.z() *= 0.3;
  ImproveOptions o;
  o.outer_iterations = 1;
  o.polish_target = 0.3;
  double before = -1, after = -1;
  std::vector<Vec3> pts_before;
  std::vector<double> worst_at_vertex;
  auto r = Improve(m, o, [&](const StepReport& s) {
    if (s.step == "topology") {
      before = WorstQDihedral(m);
      pts_before = m.points;
      worst_at_vertex.assign(m.points.size(), 1e300);
      for (const Tet& t : m.tets) {
        const Vec3* q[4] = {&m.points[t[0]], &m.points[t[1]], &m.points[t[2]], &m.points[t[3]]};
        const double x = MeasureTet(TetMeasure::kQDihedral, q);
        for (int32_t v : t) worst_at_vertex[v] = std::min(worst_at_vertex[v], x);
      }
    }
    if (s.step == "polish") after = WorstQDihedral(m);
  });
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_GT(before, 0);
  ASSERT_GT(after, 0);
  EXPECT_GE(after, before);
  std::printf("worst min(Q, dihedral score): %.4f before the polish, %.4f after\n", before, after);
  EXPECT_EQ(r->final.inverted, 0);
  // It starts from the vertices of poor tets: one that is far from all of them (no poor tet
  // within two rings) never moves; and it found work on this grid.
  int moved = 0, far_moved = 0;
  std::vector<char> near(m.points.size(), 0);
  for (int ring = 0; ring < 3; ++ring) {
    std::vector<char> next = near;
    for (const Tet& t : m.tets) {
      bool hit = false;
      for (int32_t v : t) hit |= ring == 0 ? worst_at_vertex[v] < o.polish_target : near[v] != 0;
      if (hit)
        for (int32_t v : t) next[v] = 1;
    }
    near.swap(next);
  }
  for (size_t v = 0; v < m.points.size(); ++v) {
    if (m.points[v] == pts_before[v]) continue;
    ++moved;
    far_moved += !near[v];
  }
  EXPECT_GT(moved, 0) << "the polish found nothing to do on a squashed grid";
  EXPECT_EQ(far_moved, 0);
}

// The last step's correction (kFloor acceptance) gives every label its volume back: the
// interface plane x = 3 of a two-label grid is pushed by 0.05 (label 1 grows by 1.7 %), and the
// correction moves it back, measured with TetVolume, without lowering the worst Q.
TEST(VolumeCorrection, GivesEveryLabelItsVolumeBackWithoutLoweringTheWorstTet) {
  const int n = 6;
  SegmentedMesh m = testing::CubeGrid(n, [](int i, int, int) { return i < 3 ? 1 : 2; });
  std::map<int32_t, double> v0;
  for (size_t t = 0; t < m.tets.size(); ++t) v0[m.labels[t]] += TetVolume(m, t);
  auto made = MakeGeomContext(m, 45, 0.3, 0.0, 2);
  ASSERT_TRUE(made.ok()) << made.status();
  GeomContext ctx = std::move(*made);
  ctx.mesh = &m;
  int pushed = 0;
  for (size_t v = 0; v < m.points.size(); ++v)
    if (ctx.iface.vertex_class[v] == VertexClass::kSurface && m.points[v].x() == 3) {
      m.points[v].x() += 0.05;
      ++pushed;
    }
  ASSERT_EQ(pushed, (n - 1) * (n - 1));
  double q_before = 1;
  for (size_t t = 0; t < m.tets.size(); ++t) q_before = std::min(q_before, TetQ(m, t));
  auto drift = [&] {
    std::map<int32_t, double> v1;
    for (size_t t = 0; t < m.tets.size(); ++t) v1[m.labels[t]] += TetVolume(m, t);
    double w = 0;
    for (auto [l, v] : v0) w = std::max(w, std::abs(v1[l] - v) / v);
    return w;
  };
  ASSERT_GT(drift(), 1e-2);
  LabelVolumeCorrection(ctx, v0, 5, Acceptance::kFloor);
  EXPECT_LT(drift(), 1e-9);
  double q_after = 1;
  for (size_t t = 0; t < m.tets.size(); ++t) q_after = std::min(q_after, TetQ(m, t));
  EXPECT_GE(q_after, q_before - 1e-12);
}

// On staircase input (every tet good, the interfaces voxel steps) fairing trades angles for
// smoothness; with keep_min_dihedral (the default) no step takes the smallest dihedral angle
// below the input's, and the interfaces are still faired. Without it, and with the interfaces
// let farther from the input (0.6 h, as suggested for voxel input), the same run loses angle.
TEST(Improve, StaircaseInputKeepsItsSmallestDihedralAngle) {
  auto run = [](bool keep, double max_interface_distance) {
    SegmentedMesh m = MakeVoxelPhantom({.n = 12, .jitter = 0.15, .seed = 1});  // as `tetflow example`
    ImproveOptions o;
    o.keep_min_dihedral = keep;
    o.max_interface_distance = max_interface_distance;
    auto r = Improve(m, o, [](const StepReport&) {});
    EXPECT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->final.inverted, 0);
    EXPECT_LT(r->final.interface_area, 0.95 * r->initial.interface_area) << keep;
    if (keep) EXPECT_GE(r->final.q_min, r->initial.q_min);
    return std::pair{r->initial.dihedral_min, r->final.dihedral_min};
  };
  const auto [in, kept] = run(true, ImproveOptions().max_interface_distance);
  const auto [in2, lost] = run(false, 0.6);
  ASSERT_GT(in, 1.0);
  ASSERT_LT(in, 25.0);  // (the floor is capped at 25 deg)
  EXPECT_GE(kept, in - 1e-9);
  EXPECT_LT(lost, in2 - 0.5);  // what the floor prevents
}

TEST(Improve, FairsAStaircaseBallAndKeepsItsVolume) {
  SegmentedMesh m = CubeGrid(10, Ball);
  ImproveOptions o = Geometric();
  o.outer_iterations = 4;
  o.stop_when_stalled = false;
  o.max_interface_distance = 0.6;
  o.patch_fairing = true;  // off by default (smooth input); on for staircases
  o.patch_fairing_iterations = 6;
  double area0 = -1;
  StepReport last;
  auto r = Improve(m, o, [&](const StepReport& s) {
    if (area0 < 0) area0 = s.stats.interface_area;
    last = s;
  });
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_LT(r->final.interface_area, 0.95 * area0);
  EXPECT_LE(last.max_volume_drift, 1e-3);
  EXPECT_LE(last.max_interface_distance, 0.6);
  EXPECT_EQ(r->final.inverted, 0);
}

// Interface triangles of a tet mesh per label pair (lo * 1000 + hi), for the distance check.
std::map<int, std::vector<Tri>> InterfaceByPair(const SegmentedMesh& m) {
  auto nb = BuildTetNeighbors(m);
  auto s = BuildInterfaceStructure(m, *nb, 70);
  std::map<int, std::vector<Tri>> out;
  for (size_t t = 0; t < s->triangles.size(); ++t)
    out[s->triangle_labels[t][0] * 1000 + s->triangle_labels[t][1]].push_back(s->triangles[t]);
  return out;
}

// Largest distance from points sampled on the triangles `a` (vertices, edge midpoints, centroids)
// to the triangles `b` (brute force: small meshes only).
double OneSidedDistance(const std::vector<Vec3>& pa, const std::vector<Tri>& a, const std::vector<Vec3>& pb,
                        const std::vector<Tri>& b) {
  double worst = 0;
  for (const Tri& t : a) {
    const Vec3 &x = pa[t[0]], &y = pa[t[1]], &z = pa[t[2]];
    for (const Vec3& s : {x, y, z, Vec3(0.5 * (x + y)), Vec3(0.5 * (y + z)), Vec3(0.5 * (z + x)), Vec3((x + y + z) / 3)}) {
      double d = 1e300;
      for (const Tri& u : b) d = std::min(d, (ClosestPointOnTriangle(s, pb[u[0]], pb[u[1]], pb[u[2]]) - s).squaredNorm());
      worst = std::max(worst, d);
    }
  }
  return std::sqrt(worst);
}

TEST(Improve, DetectsAVoxelStaircaseAndFairsItWithDefaultOptions) {
  PhantomOptions po;
  po.n = 10;
  po.jitter = 0.15;
  SegmentedMesh m = MakeVoxelPhantom(po);
  const SegmentedMesh input = m;
  std::map<int32_t, double> v0;
  for (size_t t = 0; t < m.tets.size(); ++t) v0[m.labels[t]] += TetVolume(m, t);
  StepReport first, last;
  bool faired = false;
  auto r = Improve(m, ImproveOptions(), [&](const StepReport& s) {
    if (s.step == "input") first = s;
    faired |= s.step == "patch_fairing";
    last = s;
  });
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(first.counters["staircase_input"], 1);
  EXPECT_TRUE(faired);
  // Visible work: the interface area drops by 5 % or more.
  EXPECT_LT(r->final.interface_area, 0.95 * r->initial.interface_area);
  // Every label keeps its volume within 0.1 %.
  std::map<int32_t, double> v1;
  for (size_t t = 0; t < m.tets.size(); ++t) v1[m.labels[t]] += TetVolume(m, t);
  for (auto [l, v] : v0) EXPECT_NEAR(v1[l] / v, 1.0, 1e-3) << "label " << l;
  EXPECT_EQ(r->final.inverted, 0);
  // The interfaces stay within 0.6 h, both ways, per label pair (h: the input mean edge length).
  const auto before = InterfaceByPair(input), after = InterfaceByPair(m);
  ASSERT_EQ(before.size(), after.size());
  const double h = r->initial.edge_length_mean;
  for (const auto& [pair, tris] : before) {
    ASSERT_TRUE(after.count(pair)) << pair;
    EXPECT_LE(OneSidedDistance(input.points, tris, m.points, after.at(pair)), 0.6 * h) << pair;
    EXPECT_LE(OneSidedDistance(m.points, after.at(pair), input.points, tris), 0.6 * h) << pair;
  }
}

TEST(Improve, SmoothInterfacesAreNotTakenForAStaircase) {
  // A flat, jittered interface (x = 4) between two labels in a cube: no fold inside a patch (the
  // cube edges are curves; on a cube of 5 the short edge runs would not be).
  SegmentedMesh m = Jittered(8, [](int i, int, int) { return i < 4 ? 1 : 2; }, 3);
  ImproveOptions o;
  o.outer_iterations = 1;
  o.topology = false;
  StepReport first;
  bool faired = false;
  ASSERT_TRUE(Improve(m, o, [&](const StepReport& s) {
                if (s.step == "input") first = s;
                faired |= s.step == "patch_fairing";
              }).ok());
  EXPECT_EQ(first.counters["staircase_input"], 0);
  EXPECT_FALSE(faired);
}

TEST(Improve, SameResultWhateverTheThreadCount) {
  std::vector<Vec3> results[2];
  for (int k = 0; k < 2; ++k) {
    SegmentedMesh m = Jittered(6, Ball, 7);
    ImproveOptions o = Geometric();
    o.threads = k == 0 ? 1 : 3;
    ASSERT_TRUE(Improve(m, o).ok());
    results[k] = m.points;
  }
  ASSERT_EQ(results[0].size(), results[1].size());
  for (size_t v = 0; v < results[0].size(); ++v) ASSERT_EQ(results[0][v], results[1][v]) << v;
}

TEST(Improve, CancelsAndLeavesAValidMesh) {
  SegmentedMesh m = Jittered(6, Ball, 8);
  int calls = 0;
  auto r = Improve(m, Geometric(), nullptr, [&] { return ++calls > 5; });
  EXPECT_TRUE(absl::IsCancelled(r.status())) << r.status();
  for (const Tet& t : m.tets)
    ASSERT_EQ(CertainOrientation(m.points[t[0]], m.points[t[1]], m.points[t[2]], m.points[t[3]]), 1);
}

TEST(Improve, SetUpPollsCancellationAndLeavesTheMeshUnchanged) {
  // Cancelled at the k-th poll: the first polls come from the set-up (interface structure,
  // original interface, colouring), before any step; every k gives CancelledError and a valid mesh.
  for (int k = 1; k <= 12; ++k) {
    SegmentedMesh m = Jittered(6, Ball, 8);
    const std::vector<Vec3> p0 = m.points;
    int calls = 0, reports = 0;
    auto r = Improve(m, Geometric(), [&](const StepReport&) { ++reports; }, [&] { return ++calls >= k; });
    EXPECT_TRUE(absl::IsCancelled(r.status())) << k << ": " << r.status();
    if (k == 1) {
      EXPECT_EQ(reports, 0);
      EXPECT_EQ(m.points, p0);
    }
    for (const Tet& t : m.tets)
      ASSERT_EQ(CertainOrientation(m.points[t[0]], m.points[t[1]], m.points[t[2]], m.points[t[3]]), 1);
  }
}

TEST(Improve, SurfaceOnlyMeshReportsTriangleAngles) {
  SegmentedMesh tm = Jittered(5, [](int i, int, int) { return i < 2 ? 1 : 2; }, 9);
  // The interface and boundary triangles of a tet mesh as a segmented surface.
  SegmentedMesh s;
  s.points = tm.points;
  std::map<std::array<int32_t, 3>, std::pair<int, Tri>> faces;
  for (size_t t = 0; t < tm.tets.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      Tri tr = {tm.tets[t][kTetFaces[f][0]], tm.tets[t][kTetFaces[f][1]], tm.tets[t][kTetFaces[f][2]]};
      std::array<int32_t, 3> key = tr;
      std::sort(key.begin(), key.end());
      auto [it, fresh] = faces.emplace(key, std::make_pair(tm.labels[t], tr));
      if (!fresh) {
        const int a = it->second.first, b = tm.labels[t];
        if (a != b) {
          s.triangles.push_back(a > b ? it->second.second : tr);
          s.triangle_labels.push_back(1000 * std::min(a, b) + std::max(a, b));
        }
        faces.erase(it);
      }
    }
  for (const auto& [k, v] : faces) s.triangles.push_back(v.second), s.triangle_labels.push_back(v.first);
  std::vector<StepReport> reports;
  auto r = Improve(s, Geometric(), [&](const StepReport& x) { reports.push_back(x); });
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_GE(reports.size(), 2u);
  EXPECT_TRUE(reports.back().surface_only);
  EXPECT_EQ(reports.back().triangle_angle_histogram.size(), 180u);
  EXPECT_GT(reports.back().triangle_q_min, reports.front().triangle_q_min);
  EXPECT_GT(reports.back().triangle_angle_min, 0);
}

// The worst tet's aggressive-mode targets measure (capped at 1, where a tet meets them all),
// then the worst min(Q, S) (default mode's polish measure): how aggressive mode ranks meshes.
std::pair<double, double> TargetsRank(const SegmentedMesh& m) {
  double t_worst = 1e300, b_worst = 1e300;
  for (size_t t = 0; t < m.tets.size(); ++t) {
    const Tet& v = m.tets[t];
    const Vec3 &a = m.points[v[0]], &b = m.points[v[1]], &c = m.points[v[2]], &d = m.points[v[3]];
    const double q = TetQ(m, t);
    t_worst = std::min(t_worst, topology::TargetsMeasure(a, b, c, d, q));
    b_worst = std::min(b_worst, topology::DihedralScore(a, b, c, d, q));
  }
  return {std::min(t_worst, 1.0), b_worst};
}

TEST(Improve, AggressiveModeNeverEndsBelowDefaultMode) {
  // Jittered phantoms. The first one default mode already takes past the targets (Q 0.3,
  // 25..140 deg); the aggressive rounds' measure counts anything above them as met and trades
  // angles (25.50..133.53 deg, Q 0.417 against default mode's 25.17..127.66, Q 0.455), so the
  // pipeline goes back to the default rounds' mesh. On the second (two rounds, no dihedral
  // floor) the rounds gain (28.6..131.3 deg against 21.8..138.1) and are kept.
  struct Case {
    int n;
    double jitter;
    bool floor;
    int rounds;
    bool reverts;
  };
  for (const Case& k : {Case{8, 0.3, true, 0, true}, Case{6, 0.3, false, 2, false}}) {
    PhantomOptions po;
    po.n = k.n;
    po.jitter = k.jitter;
    const SegmentedMesh input = MakeVoxelPhantom(po);
    SegmentedMesh def = input, agg = input;
    ImproveOptions o;
    o.threads = 2;
    o.keep_min_dihedral = k.floor;
    if (k.rounds > 0) o.outer_iterations = k.rounds;
    auto rd = Improve(def, o);
    ASSERT_TRUE(rd.ok()) << rd.status();
    o.mode = "aggressive";
    int64_t reverted = -1;
    auto ra = Improve(agg, o, [&](const StepReport& r) {
      if (r.step == "final") reverted = r.counters.at("aggressive_rounds_reverted");
    });
    ASSERT_TRUE(ra.ok()) << ra.status();
    std::printf("jitter %.2f: default %.2f..%.2f Q %.3f; aggressive %.2f..%.2f Q %.3f, %zu of %zu vertices, reverted %lld\n",
                k.jitter, rd->final.dihedral_min, rd->final.dihedral_max, rd->final.q_min,
                ra->final.dihedral_min, ra->final.dihedral_max, ra->final.q_min, agg.points.size(),
                input.points.size(), (long long)reverted);
    EXPECT_EQ(reverted, int64_t(k.reverts)) << "jitter " << k.jitter;
    const auto [td, bd] = TargetsRank(def);
    const auto [ta, ba] = TargetsRank(agg);
    EXPECT_TRUE(ta > td || (ta == td && ba >= bd))
        << "jitter " << k.jitter << ": aggressive " << ta << "/" << ba << ", default " << td << "/" << bd;
    if (reverted) {
      EXPECT_EQ(agg.points.size(), input.points.size());
      EXPECT_EQ(agg.points, def.points);  // staircase input: the same default rounds and polish
      EXPECT_EQ(agg.tets, def.tets);
    }
  }
}

TEST(Options, EveryOptionHasDocRangeAndRoundTrips) {
  ImproveOptions o;
  for (const OptionInfo& i : OptionTable()) {
    EXPECT_FALSE(i.doc.empty()) << i.name;
    EXPECT_EQ(GetOption(o, i.name), i.default_value) << i.name;
    ASSERT_TRUE(SetOption(o, i.name, i.default_value).ok()) << i.name;
    if (i.type == OptionInfo::Type::kInt || i.type == OptionInfo::Type::kDouble) {
      EXPECT_LT(i.min, i.max) << i.name;
      EXPECT_FALSE(SetOption(o, i.name, "1e9").ok()) << i.name;
    }
  }
  EXPECT_TRUE(ValidateImproveOptions(o).ok());
  auto bad = SetOption(o, "interior_objective", "magic");
  EXPECT_FALSE(bad.ok());
  EXPECT_NE(std::string(bad.message()).find("interior_objective"), std::string::npos);
}

}  // namespace
}  // namespace tetflow
