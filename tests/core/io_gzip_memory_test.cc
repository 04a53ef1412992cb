// Gzip input is inflated into one buffer of exactly its decoded size, after a counting pass: a
// bomb is refused without any allocation of the budget's size, and a good file's largest
// allocation is its decoded size, not a doubling buffer's next power of two. Both readers:
// bytes in memory (the server's submit) and a file (the CLI). This binary replaces operator new
// (support/alloc_hook.h) to record the largest allocation.
#include <fstream>
#include <string>

#include "absl/strings/str_cat.h"
#include "core/io/mesh_io.h"
#include "gtest/gtest.h"
#include "support/alloc_hook.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

constexpr int64_t kMiB = 1 << 20;

// The largest single allocation made by fn().
template <typename F>
size_t LargestAllocation(F&& fn) {
  alloc_hook::largest = 0;
  alloc_hook::track_largest = true;
  fn();
  alloc_hook::track_largest = false;
  return alloc_hook::largest.load();
}

std::string WriteTemp(const std::string& name, const std::string& bytes) {
  const std::string p = absl::StrCat(::testing::TempDir(), "/", name);
  std::ofstream(p, std::ios::binary) << bytes;
  return p;
}

// A valid medit mesh of about `target` bytes: one tet, then comment lines.
std::string MeditText(size_t target) {
  std::string s =
      "MeshVersionFormatted 2\nDimension 3\nVertices\n4\n0 0 0 1\n1 0 0 1\n0 1 0 1\n0 0 1 1\n"
      "Tetrahedra\n1\n1 2 3 4 1\n";
  const std::string line = "# padding padding padding padding padding padding padding\n";
  while (s.size() + line.size() + 4 < target) s += line;
  return s + "End\n";
}

TEST(GzipMemory, BombIsRefusedWithoutAllocatingItsSize) {
  const std::string gz = testing::Gzip(std::string(32 * kMiB, '\0'));
  const std::string path = WriteTemp("bomb.mesh.gz", gz);
  ReadOptions ro;
  ro.max_decoded_bytes = 8 * kMiB;
  absl::Status from_bytes, from_file;
  const size_t largest_bytes =
      LargestAllocation([&] { from_bytes = ReadMeshFromBytes(gz, "bomb.mesh.gz", ro).status(); });
  const size_t largest_file = LargestAllocation([&] { from_file = ReadMesh(path, ro).status(); });
  EXPECT_TRUE(absl::IsResourceExhausted(from_bytes)) << from_bytes;
  EXPECT_TRUE(absl::IsResourceExhausted(from_file)) << from_file;
  // A doubling buffer grew past the budget before it could tell (16 MiB + 1 here).
  EXPECT_LT(largest_bytes, size_t(1 * kMiB));
  EXPECT_LT(largest_file, size_t(1 * kMiB));
}

TEST(GzipMemory, GoodFileTakesOneBufferOfItsDecodedSize) {
  const std::string text = MeditText(size_t(5 * kMiB));  // between two powers of two
  const std::string gz = testing::Gzip(text);
  const std::string path = WriteTemp("good.mesh.gz", gz);
  ReadOptions ro;
  absl::StatusOr<SegmentedMesh> a, b;
  const size_t largest_bytes =
      LargestAllocation([&] { a = ReadMeshFromBytes(gz, "good.mesh.gz", ro); });
  const size_t largest_file = LargestAllocation([&] { b = ReadMesh(path, ro); });
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(a->tets.size(), 1u);
  EXPECT_EQ(b->tets.size(), 1u);
  // The decoded text plus the string's terminator; a doubling buffer took 8 MiB + 1.
  EXPECT_LE(largest_bytes, text.size() + 1);
  EXPECT_LE(largest_file, text.size() + 1);
  EXPECT_GE(largest_bytes, text.size());  // the text was held in one buffer
}

}  // namespace
}  // namespace tetflow
