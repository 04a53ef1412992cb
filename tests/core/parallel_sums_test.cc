// The engine's parallel sums and tables give the serial loop's result bit for bit at any thread
// count: the label volumes (summed in tet order per label), the interface triangle figures, the
// vertex->tets rows, KeyedSumsInOrder and SortInParallel. A 24^3 grid (82 944 tets) is large enough for every
// loop to run in parallel; labels are shuffled so that runs of equal labels are short.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <random>

#include "core/geometry/move_guard.h"
#include "core/geometry/triangle_figures.h"
#include "core/mesh/adjacency.h"
#include "core/parallel/keyed_sums.h"
#include "core/parallel/sorted_in_parallel.h"
#include "core/quality/tet_quality.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

// A jittered grid (irregular volumes, so rounding differs with the summation order) with labels
// 1..7 drawn per tet.
SegmentedMesh ShuffledGrid() {
  SegmentedMesh m = testing::CubeGrid(24);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-0.01, 0.01);
  for (Vec3& p : m.points) p += Vec3(jitter(rng), jitter(rng), jitter(rng));
  std::uniform_int_distribution<int> label(1, 7);
  for (auto& l : m.labels) l = label(rng);
  return m;
}

struct Threads {  // omp_set_num_threads for a scope
  int saved = omp_get_max_threads();
  explicit Threads(int n) { omp_set_num_threads(n); }
  ~Threads() { omp_set_num_threads(saved); }
};

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

TEST(ParallelSums, LabelVolumesAreTheSerialSumAtAnyThreadCount) {
  const SegmentedMesh m = ShuffledGrid();
  ASSERT_GT(m.tets.size(), 65536u);
  std::map<int32_t, double> serial;
  for (size_t t = 0; t < m.tets.size(); ++t) serial[m.labels[t]] += TetVolume(m, t);
  for (int threads : {1, 2, 3}) {
    Threads scope(threads);
    const auto v = LabelVolumeMap(m);
    ASSERT_EQ(v.size(), serial.size()) << threads << " threads";
    for (auto [l, x] : serial) EXPECT_TRUE(SameBits(v.at(l), x)) << "label " << l << ", " << threads << " threads";
  }
}

TEST(ParallelSums, KeyedSumsAreInIndexOrder) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> value(-1, 1);
  std::uniform_int_distribution<int> key(-1, 4);  // -1: skipped
  const int64_t n = 100000;
  std::vector<int32_t> k(n);
  std::vector<double> x(n);
  std::vector<double> serial(5, 0.0);
  for (int64_t i = 0; i < n; ++i) {
    k[i] = key(rng), x[i] = value(rng) * std::exp(10 * value(rng));
    if (k[i] >= 0) serial[k[i]] += x[i];
  }
  for (int threads : {1, 2, 3}) {
    Threads scope(threads);
    const auto s = KeyedSumsInOrder([&](int64_t i) { return k[i]; }, x.data(), n, 5);
    for (int j = 0; j < 5; ++j) EXPECT_TRUE(SameBits(s[j], serial[j])) << "key " << j << ", " << threads << " threads";
  }
}

TEST(ParallelSums, TriangleFiguresAreTheSerialOnes) {
  const SegmentedMesh m = ShuffledGrid();
  std::vector<Tri> tris;
  for (const Tet& t : m.tets) tris.push_back({t[0], t[1], t[2]});
  double qsum = 0, qmin = 1e300;
  for (const Tri& t : tris) {
    const double q = TriangleQuality(m.points[t[0]], m.points[t[1]], m.points[t[2]]);
    qsum += q, qmin = std::min(qmin, q);
  }
  const TriangleFigureSet one = [&] {
    Threads scope(1);
    return MeasureTriangleFigures(m.points, tris);
  }();
  EXPECT_TRUE(SameBits(one.q_avg, qsum / double(tris.size())));
  EXPECT_TRUE(SameBits(one.q_min, qmin));
  int64_t angles = 0;
  for (int64_t c : one.angle_histogram) angles += c;
  EXPECT_EQ(angles, 3 * int64_t(tris.size()));
  for (int threads : {2, 3}) {
    Threads scope(threads);
    const TriangleFigureSet f = MeasureTriangleFigures(m.points, tris);
    EXPECT_TRUE(SameBits(f.q_avg, one.q_avg)) << threads << " threads";
    EXPECT_TRUE(SameBits(f.q_min, one.q_min));
    EXPECT_TRUE(SameBits(f.angle_min, one.angle_min));
    EXPECT_TRUE(SameBits(f.angle_max, one.angle_max));
    EXPECT_EQ(f.angle_histogram, one.angle_histogram);
  }
}

TEST(ParallelSums, VertexTetRowsAreInTetOrderAtAnyThreadCount) {
  const SegmentedMesh m = ShuffledGrid();
  std::vector<std::vector<int32_t>> rows(m.points.size());
  for (size_t t = 0; t < m.tets.size(); ++t)
    for (int32_t v : m.tets[t]) rows[v].push_back(int32_t(t));
  for (int threads : {1, 2, 3}) {
    Threads scope(threads);
    const VertexTets vt = BuildVertexTets(m);
    ASSERT_EQ(vt.offsets.size(), m.points.size() + 1);
    for (size_t v = 0; v < m.points.size(); ++v) {
      const auto row = vt.of(int32_t(v));
      ASSERT_EQ(std::vector<int32_t>(row.begin(), row.end()), rows[v]) << "vertex " << v << ", " << threads << " threads";
    }
  }
}

TEST(ParallelSums, SortInParallelIsStdSort) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<uint64_t> key(0, 5000);  // many equal keys: the second member decides
  std::vector<std::pair<uint64_t, int32_t>> v(200000);
  for (size_t i = 0; i < v.size(); ++i) v[i] = {key(rng), int32_t(i)};
  std::vector<std::pair<uint64_t, int32_t>> sorted = v;
  std::sort(sorted.begin(), sorted.end());
  for (int threads : {1, 2, 3, 5}) {
    Threads scope(threads);
    std::vector<std::pair<uint64_t, int32_t>> w = v;
    SortInParallel(w);
    EXPECT_EQ(w, sorted) << threads << " threads";
  }
}

}  // namespace
}  // namespace tetflow
