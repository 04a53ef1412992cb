// Reading survives an allocation failure at any point: with the n-th allocation throwing
// std::bad_alloc, for every n up to the number a successful read makes, the read either throws
// std::bad_alloc (caught by its caller: the server fails that submit or job) or returns a status,
// and the process goes on (no corrupted container freeing a bad pointer). This binary replaces
// operator new. Also the gmsh reader's sparse node tags (looked up through sorted pairs).
#include <atomic>
#include <cstdlib>
#include <new>
#include <string>

#include "core/io/mesh_io.h"
#include "gtest/gtest.h"

namespace {
// When > 0: the allocation that brings g_count to g_fail_at throws.
std::atomic<int64_t> g_fail_at{0};
std::atomic<int64_t> g_count{0};
}  // namespace

void* operator new(std::size_t n) {
  const int64_t at = g_fail_at.load(std::memory_order_relaxed);
  if (at > 0 && g_count.fetch_add(1, std::memory_order_relaxed) + 1 == at) throw std::bad_alloc();
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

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

void EveryAllocationMayFail(const std::string& bytes, const std::string& name) {
  g_count = 0;
  g_fail_at = INT64_MAX;  // count only
  ASSERT_TRUE(ReadMeshFromBytes(bytes, name).ok());
  const int64_t total = g_count.load();
  g_fail_at = 0;
  ASSERT_GT(total, 5);
  int thrown = 0;
  for (int64_t n = 1; n <= total; ++n) {
    g_count = 0;
    g_fail_at = n;
    try {
      ReadMeshFromBytes(bytes, name).IgnoreError();
    } catch (const std::bad_alloc&) {
      ++thrown;
    }
    g_fail_at = 0;
  }
  EXPECT_GT(thrown, 0) << "no allocation failed: the test shows nothing";
  EXPECT_TRUE(ReadMeshFromBytes(bytes, name).ok());  // and the process is sound afterwards
}

TEST(IoAllocFailure, GmshSparseTags) { EveryAllocationMayFail(kSparseMsh, "sparse.msh"); }
TEST(IoAllocFailure, Medit) { EveryAllocationMayFail(kMedit, "m.mesh"); }

}  // namespace
}  // namespace tetflow
