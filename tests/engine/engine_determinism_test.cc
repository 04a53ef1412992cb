// "Same input and options give the same output, bit for bit, whatever options.threads is"
// (core/pipeline/pipeline.h), with every step on (patch fairing, the topology step, the polish):
// the written binary Medit bytes (positions as raw doubles, tets, labels) of 1 and 2 threads.
#include <gtest/gtest.h>

#include <cstdio>
#include <map>
#include <set>
#include <string>

#include "core/io/mesh_io.h"
#include "core/mesh/example_meshes.h"
#include "core/pipeline/options.h"
#include "core/pipeline/pipeline.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

// The written output and the steps that ran.
std::string ImprovedBytes(SegmentedMesh m, int threads, std::set<std::string>* steps,
                          int64_t* topology_work, std::map<std::string, int64_t>* counters) {
  ImproveOptions o;
  o.patch_fairing = true;  // off by default: on here so that every step runs
  o.stop_when_stalled = false;
  o.outer_iterations = 2;
  o.threads = threads;
  *topology_work = 0;
  auto r = Improve(m, o, [&](const StepReport& s) {
    steps->insert(s.step);
    for (const auto& [name, n] : s.counters) {
      if (name.rfind("ms_", 0) == 0) continue;  // milliseconds spent: not part of the result
      (*counters)[s.step + "." + name] += n;
      if (s.step == "topology") *topology_work += n;
    }
  });
  EXPECT_TRUE(r.ok()) << r.status();
  auto bytes = WriteMeshToBytes(m, MeshFormat::kMeditBinary);
  EXPECT_TRUE(bytes.ok()) << bytes.status();
  return bytes.ok() ? *bytes : std::string();
}

void ExpectSameBytesFor1And2Threads(const SegmentedMesh& input, const std::string& name) {
  std::set<std::string> steps1, steps2;
  int64_t work1 = 0, work2 = 0;
  std::map<std::string, int64_t> c1, c2;
  const std::string one = ImprovedBytes(input, 1, &steps1, &work1, &c1);
  const std::string two = ImprovedBytes(input, 2, &steps2, &work2, &c2);
  for (const auto& [k, v] : c1)
    EXPECT_EQ(v, c2[k]) << name << ": counter " << k << " with 1 and 2 threads";
  for (const char* s : {"curve_fairing", "curve_regularization", "patch_fairing", "patch_regularization",
                        "interior_smoothing", "topology", "polish"})
    EXPECT_TRUE(steps1.count(s)) << name << ": step " << s << " did not run";
  EXPECT_GT(work1, 0) << name << ": the topology step did nothing, so it was not tested";
  EXPECT_EQ(steps1, steps2);
  ASSERT_FALSE(one.empty());
  auto in = WriteMeshToBytes(input, MeshFormat::kMeditBinary);
  ASSERT_TRUE(in.ok());
  EXPECT_NE(one, *in) << name << ": the engine left the mesh unchanged";
  ASSERT_EQ(one.size(), two.size()) << name;
  size_t first = 0;
  while (first < one.size() && one[first] == two[first]) ++first;
  EXPECT_EQ(first, one.size()) << name << ": 1 and 2 threads differ from byte " << first << " of "
                               << one.size() << " (binary Medit)";
}

TEST(EngineDeterminism, ExampleMeshSameBytesWithOneAndTwoThreads) {
  ExpectSameBytesFor1And2Threads(MakeVoxelPhantom({.n = 12, .jitter = 0.15, .seed = 1}), "example n=12");
}

TEST(EngineDeterminism, CorpusMeshSameBytesWithOneAndTwoThreads) {
  CORPUS_OR_SKIP(path, "tetgen_regions_small.mesh");
  auto m = ReadMesh(path);
  ASSERT_TRUE(m.ok()) << m.status();
  ExpectSameBytesFor1And2Threads(*m, "tetgen_regions_small");
}

}  // namespace
}  // namespace tetflow
