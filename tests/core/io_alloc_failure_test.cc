// Reading survives an allocation failure at any point: with the n-th allocation throwing
// std::bad_alloc, for every n up to the number a successful read makes, the read either throws
// std::bad_alloc (caught by its caller: the server fails that submit or job) or returns a status,
// and the process goes on (no corrupted container freeing a bad pointer). This binary replaces
// operator new (support/alloc_hook.h). Also the gmsh reader's sparse node tags (looked up
// through sorted pairs).
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "core/io/mesh_io.h"
#include "gtest/gtest.h"
#include "support/alloc_hook.h"

namespace tetflow {
namespace {

// Node tags far apart (the sparse lookup), listed out of order.
const char kSparseMsh[] = R"($MeshFormat
2.2 0 8
$EndMeshFormat
$Nodes
5
90000000 0 0 0
7 1 0 0
5000000 0 1 0
123456789 0 0 1
42 1 1 1
$EndNodes
$Elements
2
1 4 2 3 1 90000000 7 5000000 123456789
2 4 2 4 1 7 5000000 123456789 42
$EndElements
)";

const char kMedit[] = R"(MeshVersionFormatted 2
Dimension 3
Vertices
5
0 0 0 1
1 0 0 1
0 1 0 1
0 0 1 1
1 1 1 1
Tetrahedra
2
1 2 3 4 3
2 3 4 5 4
End
)";

TEST(IoAllocFailure, GmshSparseNodeTagsAreFound) {
  auto m = ReadMeshFromBytes(kSparseMsh, "sparse.msh");
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->points.size(), 5u);
  ASSERT_EQ(m->tets.size(), 2u);
  // File order of the nodes; the orientation may be flipped (the last two swapped).
  EXPECT_EQ(m->tets[0][0], 0);
  EXPECT_EQ(m->tets[0][1], 1);
  EXPECT_EQ(m->tets[1][0], 1);
  EXPECT_EQ(m->labels[0], 3);
  EXPECT_EQ(m->labels[1], 4);
  std::string dup = kSparseMsh;
  dup.replace(dup.find("42 1 1 1"), 8, "7 1 1 1");
  auto d = ReadMeshFromBytes(dup, "dup.msh");
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("node tag 7 appears twice"), std::string::npos) << d.status();
}

// At most this many failure points per input (evenly spread when a read makes more).
constexpr int64_t kMaxPoints = 1500;

void EveryAllocationMayFail(const std::string& bytes, const std::string& name) {
  alloc_hook::count = 0;
  alloc_hook::fail_at = INT64_MAX;  // count only
  const absl::StatusCode code = ReadMeshFromBytes(bytes, name).status().code();
  const int64_t total = alloc_hook::count.load();
  alloc_hook::fail_at = 0;
  ASSERT_GT(total, 5) << name;
  const int64_t stride = std::max<int64_t>(1, total / kMaxPoints);
  int thrown = 0;
  for (int64_t n = 1; n <= total; n += stride) {
    alloc_hook::count = 0;
    alloc_hook::fail_at = n;
    try {
      ReadMeshFromBytes(bytes, name).IgnoreError();
    } catch (const std::bad_alloc&) {
      ++thrown;
    }
    alloc_hook::fail_at = 0;
  }
  EXPECT_GT(thrown, 0) << name << ": no allocation failed: the test shows nothing";
  // And the process is sound afterwards.
  EXPECT_EQ(ReadMeshFromBytes(bytes, name).status().code(), code) << name;
}

TEST(IoAllocFailure, GmshSparseTags) { EveryAllocationMayFail(kSparseMsh, "sparse.msh"); }
TEST(IoAllocFailure, Medit) { EveryAllocationMayFail(kMedit, "m.mesh"); }

// The fuzzers' seeds: every reader (gmsh 2.2/4.1 ASCII and binary, medit, meshb, legacy VTK,
// VTU ascii/base64/zlib/appended, gzip).
TEST(IoAllocFailure, EveryReadersSeeds) {
  const std::filesystem::path corpus =
      std::filesystem::path(TETFLOW_TEST_DATA).parent_path().parent_path() / "fuzz" / "corpus";
  if (!std::filesystem::is_directory(corpus)) GTEST_SKIP() << corpus << " not found";
  int files = 0;
  for (const char* reader : {"gmsh", "medit", "meshb", "vtk", "vtu", "gzip"}) {
    for (const auto& e : std::filesystem::directory_iterator(corpus / reader)) {
      std::ifstream in(e.path(), std::ios::binary);
      std::stringstream ss;
      ss << in.rdbuf();
      SCOPED_TRACE(e.path().string());
      EveryAllocationMayFail(ss.str(), e.path().filename().string());
      ++files;
    }
  }
  EXPECT_GE(files, 12);
}

}  // namespace
}  // namespace tetflow
