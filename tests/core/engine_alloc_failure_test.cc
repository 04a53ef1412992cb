// The engine survives an allocation failure: with the n-th allocation throwing std::bad_alloc,
// Improve() (and the set-up parts it runs: interface structure, statistics, file triangles)
// either throws std::bad_alloc, which the server's job manager turns into that job's FAILED
// RESOURCE_EXHAUSTED, or returns a status, and the process goes on: no container is left
// freeing a bad pointer (absl 20220623's hash containers were: their growth sets the capacity
// before allocating, and unwinding then ended the process with "free(): invalid size"). Every
// allocation point is tried for the set-up parts; Improve() is tried at evenly spread points.
// This binary replaces operator new (support/alloc_hook.h).
#include <omp.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <functional>
#include <new>
#include <string>

#if defined(__SANITIZE_ADDRESS__)
#include <sanitizer/lsan_interface.h>
#endif

#include "core/interfaces/interface_structure.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/file_triangles.h"
#include "core/pipeline/pipeline.h"
#include "core/quality/stats.h"
#include "core/topology/legality.h"
#include "core/topology/mutable_mesh.h"
#include "gtest/gtest.h"
#include "support/alloc_hook.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

int ThreeLabels(int i, int j, int) { return i < 2 ? 1 : (j < 2 ? 2 : 3); }

// A 4x4x4 grid of three labels, its inner vertices moved (deterministically) so that the engine
// has bad tets to work on, with the interface faces between labels 1 and 2 as file triangles
// plus one that is no face (so that RefreshFileTriangles rebuilds the list).
SegmentedMesh Phantom() {
  SegmentedMesh m = testing::CubeGrid(4, ThreeLabels);
  uint32_t seed = 12345;
  auto jitter = [&] {
    seed = seed * 1664525u + 1013904223u;
    return (double(seed >> 8) / double(1u << 24) - 0.5) * 0.5;
  };
  for (Vec3& p : m.points)
    for (int k = 0; k < 3; ++k)
      if (p[k] > 0.5 && p[k] < 3.5) p[k] += jitter();
  auto nb = BuildTetNeighbors(m);
  EXPECT_TRUE(nb.ok()) << nb.status();
  for (size_t t = 0; t < m.tets.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      const int32_t o = (*nb)[t][f];
      if (o == kNoTet || o < int32_t(t) || m.labels[t] == m.labels[o]) continue;
      if (std::min(m.labels[t], m.labels[o]) != 1 || std::max(m.labels[t], m.labels[o]) != 2) continue;
      const Tet& v = m.tets[t];
      m.triangles.push_back({v[kTetFaces[f][0]], v[kTetFaces[f][1]], v[kTetFaces[f][2]]});
      m.triangle_labels.push_back(12);
    }
  m.triangles.push_back({0, 1, int32_t(m.points.size()) - 1});
  m.triangle_labels.push_back(12);
  return m;
}

// Failure points tried per Improve() mode (a run takes ~10 ms, several times that under ASan);
// TETFLOW_ENGINE_ALLOC_POINTS=N tries N (a large N: every point, ~10 CPU minutes).
int64_t ImprovePoints() {
  const char* e = std::getenv("TETFLOW_ENGINE_ALLOC_POINTS");
  if (e != nullptr && std::atoll(e) > 0) return std::atoll(e);
#if defined(__SANITIZE_ADDRESS__)
  return 50;
#else
  return 200;
#endif
}

struct Sweep {
  int64_t total = 0;   // allocations of a run that does not fail
  int64_t tried = 0;   // failure points tried
  int64_t thrown = 0;  // runs that ended in std::bad_alloc
};

// Runs `run` once counting its allocations, then again with the n-th allocation failing for
// at most `max_points` evenly spread n (every n when there are fewer).
Sweep EveryAllocationMayFail(const std::function<void()>& run, int64_t max_points) {
  Sweep s;
  alloc_hook::count = 0;
  alloc_hook::fail_at = INT64_MAX;  // count only
  run();
  s.total = alloc_hook::count.load();
  alloc_hook::fail_at = 0;
  const int64_t stride = std::max<int64_t>(1, s.total / max_points);
  for (int64_t n = 1; n <= s.total; n += stride) {
    alloc_hook::count = 0;
    alloc_hook::fail_at = n;
    try {
#if defined(__SANITIZE_ADDRESS__)
      // Under LSan the failing runs are not leak-checked: what this test is about is that the
      // process goes on (a failure path dropping a few bytes would not end it). Runs that do not
      // fail are still checked.
      __lsan::ScopedDisabler no_leak_check;
#endif
      run();
    } catch (const std::bad_alloc&) {
      ++s.thrown;
    }
    alloc_hook::fail_at = 0;
    ++s.tried;
  }
  return s;
}

// Every allocation point of `run`, single-threaded (a deterministic count, and no waiting at
// OpenMP barriers on a loaded machine).
void EveryPoint(const std::function<void()>& run) {
  omp_set_num_threads(1);
  const Sweep s = EveryAllocationMayFail(run, 4000);
  EXPECT_GT(s.total, 2);
  EXPECT_EQ(s.tried, s.total) << "every allocation point is tried";
  EXPECT_GT(s.thrown, 0) << "no allocation failed: the test shows nothing";
}

TEST(EngineAllocFailure, RefreshFileTriangles) {
  const SegmentedMesh input = Phantom();
  EveryPoint([&] {
    SegmentedMesh m = input;
    RefreshFileTriangles(m);
  });
  SegmentedMesh m = input;
  EXPECT_EQ(RefreshFileTriangles(m), 1u);  // the one that is no face, replaced by none
  EXPECT_EQ(m.triangles.size(), input.triangles.size() - 1);
}

TEST(EngineAllocFailure, BuildInterfaceStructure) {
  const SegmentedMesh input = Phantom();
  auto nb = BuildTetNeighbors(input);
  ASSERT_TRUE(nb.ok()) << nb.status();
  EveryPoint([&] { BuildInterfaceStructure(input, *nb, 30.0).status().IgnoreError(); });
  auto s = BuildInterfaceStructure(input, *nb, 30.0);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_FALSE(s->curve_edges.empty());
}

TEST(EngineAllocFailure, ComputeStats) {
  SegmentedMesh m = Phantom();
  std::swap(m.tets[0][0], m.tets[0][1]);  // inverted: counted, nothing else
  EveryPoint([&] { ComputeStats(m); });
  const QualityStats s = ComputeStats(m);
  EXPECT_EQ(s.inverted, 1);
  EXPECT_EQ(s.labels, 3);
  EXPECT_EQ(s.patches, 6);  // 1-2, 1-3, 2-3 and each label's exterior
}

TEST(EngineAllocFailure, VolumeBudget) {
  const SegmentedMesh input = Phantom();
  auto mm = topology::MutableMesh::Build(input);
  ASSERT_TRUE(mm.ok()) << mm.status();
  EveryPoint([&] {
    topology::VolumeBudget b;
    b.Init(*mm, 1e-3);
  });
  topology::VolumeBudget b;
  b.Init(*mm, 1e-3);
  EXPECT_GT(b.budget(3), 0.0);
  EXPECT_EQ(b.budget(4), 0.0);
}

// Improve() in both modes (aggressive inserts and removes vertices: cavities, contraction) at
// evenly spread failure points, single-threaded so that the count does not depend on scheduling.
TEST(EngineAllocFailure, ImproveFailsCleanlyWhereverAnAllocationFails) {
  const SegmentedMesh input = Phantom();
  for (const char* mode : {"keep_vertices", "aggressive"}) {
    SCOPED_TRACE(mode);
    ImproveOptions o;
    o.mode = mode;
    o.threads = 1;
    o.outer_iterations = 1;
    o.aggressive_rounds = 1;
    const Sweep s = EveryAllocationMayFail(
        [&] {
          SegmentedMesh m = input;
          Improve(m, o).status().IgnoreError();
        },
        ImprovePoints());
    EXPECT_GT(s.total, 1000);
    EXPECT_GT(s.thrown, s.tried / 2) << "most failure points end the run in std::bad_alloc";
    // The process is sound afterwards: the same input gives the same result.
    SegmentedMesh a = input, b = input;
    ASSERT_TRUE(Improve(a, o).ok());
    ASSERT_TRUE(Improve(b, o).ok());
    EXPECT_EQ(a.points, b.points);
    EXPECT_EQ(a.tets, b.tets);
  }
}

}  // namespace
}  // namespace tetflow
