// ctest label `engine`: default Improve() on the example mesh (always) and on the small meshes of
// the shared corpus (skipped with a message where ../shared is absent), judged by the independent
// checker of tests/support (no engine statistics code): no inverted tet, every interior face's two
// tets on opposite sides, labels and patches unchanged, vertex count kept, each label's volume
// within 1e-3, interfaces within the engine's stated 0.3 mean edge lengths (two-sided sampled
// Hausdorff per patch), and a quality floor per mesh taken from the figures measured when the
// test was written, less a margin. A regression in any engine step fails here.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <ostream>
#include <string>

#include "core/io/mesh_io.h"
#include "core/mesh/example_meshes.h"
#include "core/pipeline/options.h"
#include "core/pipeline/pipeline.h"
#include "support/independent_check.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using testing::CheckIndependently;
using testing::IndependentReport;
using testing::InterfaceDistanceOverH;

// The engine's own stated bounds (ImproveOptions' defaults; README: "each material's volume kept",
// interfaces within max_interface_distance input mean edge lengths).
constexpr double kMaxVolumeChange = 1e-3;
constexpr double kMaxInterfaceDistance = 0.3;
// What the final volume correction holds every label's volume to (Engine IV's target).
constexpr double kVolumeKept = 1e-4;

// Quality floors: the independent checker's figures on default Improve() output when this test
// was written (beside the cases), less a margin (Q about 0.02, dihedral angles 1.5 degrees, at
// most 2 tets with Q < 0.2 where there were none), so that tuning noise passes and a broken step
// does not.
struct Floor {
  double q_min;
  double dihedral_min, dihedral_max;
  int64_t q_below_0_2;
};

struct Case {
  std::string name;  // corpus file name, or "example"
  Floor floor;
};

void PrintTo(const Case& c, std::ostream* os) { *os << c.name; }

SegmentedMesh ExampleMesh() {
  // What `tetflow example` writes (client/cpp/cli/cmd_example.cc's defaults).
  return MakeVoxelPhantom({.n = 16, .jitter = 0.15, .seed = 1});
}

void JudgeDefaultImprove(const SegmentedMesh& input, const std::string& name, const Floor& floor,
                         bool staircase) {
  const IndependentReport before = CheckIndependently(input);
  ASSERT_EQ(before.inverted, 0) << name << " input: " << ToString(before);
  SegmentedMesh out = input;
  const ImproveOptions options;  // the defaults: every step a user gets
  ASSERT_EQ(options.max_volume_change, kMaxVolumeChange);
  ASSERT_EQ(options.max_interface_distance, kMaxInterfaceDistance);
  auto r = Improve(out, options);
  ASSERT_TRUE(r.ok()) << name << ": " << r.status();
  const IndependentReport after = CheckIndependently(out);
  std::printf("%s: before %s\n%s: after  %s\n", name.c_str(), ToString(before).c_str(),
              name.c_str(), ToString(after).c_str());

  // Validity and conformity.
  EXPECT_EQ(after.bad_indices, 0) << name;
  EXPECT_EQ(after.bad_labels, 0) << name;
  EXPECT_EQ(after.inverted, 0) << name;
  EXPECT_EQ(after.faces_over_two, 0) << name;
  EXPECT_EQ(after.folded_faces, 0) << name;
  // The segmentation: same labels, same label pairs, same vertices (default mode keeps the count,
  // hence the numbering), each label's volume within the bound.
  EXPECT_EQ(out.points.size(), input.points.size()) << name;
  ASSERT_EQ(after.label_volume.size(), before.label_volume.size()) << name;
  for (const auto& [label, v0] : before.label_volume) {
    ASSERT_TRUE(after.label_volume.count(label)) << name << ": label " << label << " vanished";
    const double change = std::abs(after.label_volume.at(label) - v0) / v0;
    // The last step (final_volume_correction) gives the volume back: far inside the budget.
    EXPECT_LE(change, kVolumeKept) << name << ": label " << label << " volume " << v0 << " -> "
                                        << after.label_volume.at(label);
  }
  EXPECT_TRUE(after.patches == before.patches)
      << name << ": " << before.patches.size() << " patches before, " << after.patches.size() << " after";
  // Interfaces stay in place: on the corpus within the bound measured both ways between the
  // patches' triangles; on staircase input (the example), where fairing cuts the steps' corners on
  // purpose, the bound holds for the interface vertices.
  std::string worst, worst_v;
  const double dist = InterfaceDistanceOverH(input, out, before.mean_edge, 2.0, &worst);
  const double vdist = testing::InterfaceVertexDistanceOverH(input, out, before.mean_edge, 2.0, &worst_v);
  std::printf("%s: interface distance %.3f h (patch %s), vertices %.3f h (patch %s)\n", name.c_str(),
              dist, worst.c_str(), vdist, worst_v.c_str());
  EXPECT_LE(vdist, kMaxInterfaceDistance) << name << ": worst patch " << worst_v;
  if (!staircase) {
    EXPECT_LE(dist, kMaxInterfaceDistance) << name << ": worst patch " << worst;
  }
  // Quality floor.
  EXPECT_GE(after.q_min, floor.q_min) << name;
  EXPECT_GE(after.dihedral_min, floor.dihedral_min) << name;
  EXPECT_LE(after.dihedral_max, floor.dihedral_max) << name;
  EXPECT_LE(after.q_below_0_2, floor.q_below_0_2) << name;
  // And better than the input where the input leaves room.
  EXPECT_GT(after.q_min, before.q_min) << name;
}

class EngineCorpus : public ::testing::TestWithParam<Case> {};

TEST_P(EngineCorpus, DefaultImproveKeepsTheSegmentationAndReachesTheQualityFloor) {
  const Case& c = GetParam();
  if (c.name == "example") {
    JudgeDefaultImprove(ExampleMesh(), c.name, c.floor, /*staircase=*/true);
    return;
  }
  CORPUS_OR_SKIP(path, c.name);
  auto m = ReadMesh(path);
  ASSERT_TRUE(m.ok()) << m.status();
  JudgeDefaultImprove(*m, c.name, c.floor, /*staircase=*/false);
}

// One distinct mesh per corpus case (poly52_small.msh and gmsh_multi_small.mesh are the same
// meshes as poly52_small.mesh and gmsh_multi_small.msh; the io tests check that); the medium
// meshes belong in scripts/bench-engine.
INSTANTIATE_TEST_SUITE_P(
    Meshes, EngineCorpus,
    // Measured (this checker, default options): example Q 0.3339, 18.06..145.87 deg;
    // poly52_small 0.2430, 12.93..158.42; gmsh_multi_small 0.3829, 21.56..148.07;
    // tetgen_regions_small 0.2258, 13.17..148.34; single_t20_small 0.4023, 22.19..145.04; no
    // tet with Q < 0.2 in any.
    ::testing::Values(Case{"example", {0.31, 16.5, 147.5, 2}},
                      Case{"poly52_small.mesh", {0.22, 11.4, 160.0, 2}},
                      Case{"gmsh_multi_small.msh", {0.36, 20.0, 149.5, 2}},
                      Case{"tetgen_regions_small.mesh", {0.20, 11.6, 149.8, 2}},
                      Case{"single_t20_small.msh", {0.38, 20.6, 146.5, 2}}),
    [](const ::testing::TestParamInfo<Case>& i) {
      std::string n = i.param.name.substr(0, i.param.name.find('.'));
      return n;
    });

}  // namespace
}  // namespace tetflow
