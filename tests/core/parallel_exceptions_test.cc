// Exceptions thrown inside OpenMP parallel loops reach the caller instead of ending the process:
// FirstException itself (a loop whose body throws), and the engine's allocating loops (face
// matching, statistics, the coloured sweeps, patch regularization) with every allocation inside
// a parallel region failing (this binary replaces operator new).
#include <omp.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <numeric>
#include <stdexcept>
#include <vector>

#include "core/geometry/move_guard.h"
#include "core/geometry/steps.h"
#include "core/mesh/adjacency.h"
#include "core/parallel/first_exception.h"
#include "core/quality/stats.h"
#include "gtest/gtest.h"
#include "support/test_support.h"

namespace {
// While set, every allocation made inside an active parallel region throws std::bad_alloc.
std::atomic<bool> g_fail_in_parallel{false};
}  // namespace

void* operator new(std::size_t n) {
  if (g_fail_in_parallel.load(std::memory_order_relaxed) && omp_in_parallel()) throw std::bad_alloc();
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace tetflow {
namespace {

constexpr int kThreads = 4;

// Allocations in parallel regions fail while an instance lives.
struct FailParallelAllocations {
  FailParallelAllocations() { g_fail_in_parallel = true; }
  ~FailParallelAllocations() { g_fail_in_parallel = false; }
};

int TwoLabels(int i, int, int) { return i < 6 ? 1 : 2; }

GeomContext Context(SegmentedMesh& m) {
  auto made = MakeGeomContext(m, 30, 0.3, 0.0, kThreads);
  EXPECT_TRUE(made.ok()) << made.status();
  GeomContext ctx = std::move(*made);
  ctx.mesh = &m;
  return ctx;
}

// The loop's thread-local buffers are empty in a fresh process (nothing else uses them): they allocate.
TEST(ParallelExceptions, PatchRegularizationRethrowsBadAlloc) {
  SegmentedMesh m = testing::CubeGrid(12, TwoLabels);
  GeomContext ctx = Context(m);
  FailParallelAllocations fail;
  EXPECT_THROW(PatchRegularization(ctx, 1, 0.5, false), std::bad_alloc);
}

TEST(ParallelExceptions, BodyExceptionsAreKeptAndRethrownAfterTheLoop) {
  const int64_t n = 1000;
  std::vector<int> ran(n, 0);
  {
    FirstException ex;
#pragma omp parallel for schedule(dynamic, 7) num_threads(kThreads)
    for (int64_t i = 0; i < n; ++i) ex.Run([&] { ++ran[i]; });
    EXPECT_FALSE(ex.failed());
    EXPECT_NO_THROW(ex.RethrowIfAny());
    EXPECT_TRUE(ex.ToStatus("loop").ok());
    EXPECT_EQ(std::accumulate(ran.begin(), ran.end(), 0), n);  // every body once
  }
  {
    FirstException ex;
#pragma omp parallel for schedule(static) num_threads(kThreads)
    for (int64_t i = 0; i < n; ++i) ex.Run([&] {
      if (i % 97 == 5) throw std::bad_alloc();
    });
    EXPECT_TRUE(ex.failed());
    EXPECT_THROW(ex.RethrowIfAny(), std::bad_alloc);
    const absl::Status s = ex.ToStatus("summing");
    EXPECT_TRUE(absl::IsResourceExhausted(s)) << s;
    EXPECT_NE(s.message().find("summing: ran out of memory"), std::string::npos) << s;
  }
  {
    FirstException ex;
#pragma omp parallel for schedule(static) num_threads(kThreads)
    for (int64_t i = 0; i < n; ++i) ex.Run([&] {
      if (i >= 300) throw std::runtime_error("no good");
    });
    EXPECT_THROW(ex.RethrowIfAny(), std::runtime_error);
    const absl::Status s = ex.ToStatus("summing");
    EXPECT_TRUE(absl::IsInternal(s)) << s;
    EXPECT_EQ(s.message(), "summing: no good");
  }
}

// What the guard prevents: the same throw out of an unguarded parallel loop ends the process.
void UnguardedThrowingLoop() {
#pragma omp parallel for num_threads(kThreads)
  for (int64_t i = 0; i < 100; ++i)
    if (i == 50) throw std::bad_alloc();
}

TEST(ParallelExceptionsDeathTest, AnUnguardedThrowEndsTheProcess) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");  // a fresh process, not a fork of a threaded one
  EXPECT_DEATH(UnguardedThrowingLoop(), "");
}

TEST(ParallelExceptions, FaceMatchingRethrowsBadAlloc) {
  omp_set_num_threads(kThreads);
  const SegmentedMesh m = testing::CubeGrid(12, TwoLabels);
  {
    FailParallelAllocations fail;
    EXPECT_THROW(BuildTetNeighbors(m).IgnoreError(), std::bad_alloc);
  }
  EXPECT_TRUE(BuildTetNeighbors(m).ok());  // and works again afterwards
}

TEST(ParallelExceptions, StatisticsRethrowBadAlloc) {
  omp_set_num_threads(kThreads);
  const SegmentedMesh m = testing::CubeGrid(20, TwoLabels);  // 48 000 tets: 3 blocks
  auto nb = BuildTetNeighbors(m);
  ASSERT_TRUE(nb.ok()) << nb.status();
  {
    FailParallelAllocations fail;
    EXPECT_THROW(ComputeStats(m, &*nb), std::bad_alloc);
  }
  EXPECT_EQ(ComputeStats(m, &*nb).tets, int64_t(m.tets.size()));
}

TEST(ParallelExceptions, ColouredSweepRethrowsBadAlloc) {
  SegmentedMesh m = testing::CubeGrid(12, TwoLabels);
  GeomContext ctx = Context(m);
  FailParallelAllocations fail;
  static std::atomic<std::vector<int32_t>*> escape{nullptr};  // keeps the allocation from being elided
  auto fn = [](int32_t v) {
    auto* a = new std::vector<int32_t>(8, v);
    delete escape.exchange(a);
  };
  EXPECT_THROW(ForEachColoured(ctx, [](int32_t) { return true; }, fn), std::bad_alloc);
  delete escape.exchange(nullptr);
}

}  // namespace
}  // namespace tetflow
