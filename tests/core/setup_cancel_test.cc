// Cancellation during set-up: every phase that runs before Improve()'s first report (face
// matching, interface structure, vertex->tets, colouring, the initial statistics), validation
// and MutableMesh::Build poll the caller's check, and a check that turns true at any of those
// polls ends the call with CANCELLED, before any step and with the mesh unchanged.
#include <string>
#include <vector>

#include "core/interfaces/interface_structure.h"
#include "core/io/mesh_io.h"
#include "core/mesh/cancellable_setup.h"
#include "core/mesh/validate.h"
#include "core/pipeline/pipeline.h"
#include "core/topology/mutable_mesh.h"
#include "gtest/gtest.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

int TwoLabels(int i, int, int) { return i < 12 ? 1 : 2; }

// 24^3 cubes x 6 = 82 944 tets, two materials: large enough that every set-up phase has work.
SegmentedMesh MidSizeMesh() { return testing::CubeGrid(24, TwoLabels); }

// A check that answers true from its n-th call on (n >= 1), counting its calls.
struct CancelAfter {
  int n;
  int calls = 0;
  bool operator()() { return ++calls >= n; }
};

TEST(SetupCancel, ImproveStopsAtEveryPollBeforeTheFirstReport) {
  const SegmentedMesh input = MidSizeMesh();
  ImproveOptions options;
  options.threads = 2;

  // Polls made before the "input" report (the end of set-up): the check answers false until then.
  int setup_polls = -1, polls = 0;
  {
    SegmentedMesh m = input;
    auto r = Improve(
        m, options, [&](const StepReport&) { if (setup_polls < 0) setup_polls = polls; },
        [&] {
          ++polls;
          return setup_polls >= 0;  // stop at the first poll after the first report
        });
    ASSERT_TRUE(absl::IsCancelled(r.status())) << r.status();
  }
  // At least one poll in each set-up phase: face matching (between its passes), interface
  // structure (triangles, then curves), vertex->tets (for the interface, for the colouring),
  // colouring and the initial statistics, plus those between the phases: 22 on this mesh. Without
  // the cancellable set-up calls (face matching, vertex->tets, initial statistics) it made 13, so
  // dropping any one of them fails here.
  EXPECT_GE(setup_polls, 22);

  for (int n = 1; n <= setup_polls; ++n) {
    SegmentedMesh m = input;
    CancelAfter check{n};
    int reports = 0;
    auto r = Improve(m, options, [&](const StepReport&) { ++reports; }, std::ref(check));
    ASSERT_TRUE(absl::IsCancelled(r.status())) << "cancelled at poll " << n << ": " << r.status();
    EXPECT_EQ(reports, 0) << "cancelled at poll " << n;
    EXPECT_EQ(check.calls, n) << "polled again after answering true (poll " << n << ")";
    EXPECT_EQ(m.points, input.points) << "cancelled at poll " << n;
    EXPECT_EQ(m.tets, input.tets) << "cancelled at poll " << n;
  }
}

TEST(SetupCancel, InterfaceStructureStopsAtEveryPoll) {
  const SegmentedMesh m = MidSizeMesh();
  auto nb = BuildTetNeighbors(m);
  ASSERT_TRUE(nb.ok()) << nb.status();
  int total = 0;
  ASSERT_TRUE(BuildInterfaceStructure(m, *nb, 30, [&] { return ++total < 0; }).ok());
  // Before and after the triangles, in vertex->tets (two passes), in the curves: 9 (7 without the
  // cancellable vertex->tets).
  EXPECT_GE(total, 9);
  for (int n = 1; n <= total; ++n) {
    CancelAfter check{n};
    auto s = BuildInterfaceStructure(m, *nb, 30, std::ref(check));
    EXPECT_TRUE(absl::IsCancelled(s.status())) << "cancelled at poll " << n << ": " << s.status();
  }
}

TEST(SetupCancel, MutableMeshBuildPollsTheFaceMatching) {
  const SegmentedMesh m = MidSizeMesh();
  CancelAfter check{1};
  auto built = topology::MutableMesh::Build(m, topology::FlipMeasure::kQ, std::ref(check));
  EXPECT_TRUE(absl::IsCancelled(built.status())) << built.status();
  EXPECT_EQ(check.calls, 1);
  EXPECT_TRUE(topology::MutableMesh::Build(m, topology::FlipMeasure::kQ).ok());
}

TEST(SetupCancel, ValidationPollsTheFaceMatching) {
  SegmentedMesh m = MidSizeMesh();
  ValidateOptions vo;
  CancelAfter check{1};
  vo.cancelled = std::ref(check);
  ValidateReport rep;
  absl::Status s = ValidateAndOrient(m, vo, nullptr, &rep);
  EXPECT_TRUE(absl::IsCancelled(s)) << s;
  EXPECT_EQ(check.calls, 1);
  vo.cancelled = nullptr;
  EXPECT_TRUE(ValidateAndOrient(m, vo, nullptr, &rep).ok());
}

TEST(SetupCancel, ReadingStopsWithCancelledNamingTheFile) {
  const std::string file = R"(MeshVersionFormatted 2
Dimension 3
Vertices
4
0 0 0 1
1 0 0 1
0 1 0 1
0 0 1 1
Tetrahedra
1
1 2 3 4 1
End
)";
  ReadOptions ro;
  ro.validate.cancelled = [] { return true; };
  auto m = ReadMeshFromBytes(file, "t.mesh", ro, nullptr);
  ASSERT_TRUE(absl::IsCancelled(m.status())) << m.status();
  EXPECT_NE(m.status().message().find("t.mesh"), std::string::npos) << m.status();
  ro.validate.cancelled = nullptr;
  EXPECT_TRUE(ReadMeshFromBytes(file, "t.mesh", ro, nullptr).ok());
}

}  // namespace
}  // namespace tetflow
