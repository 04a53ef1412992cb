// Writers never leave a half-written file: they write a temporary beside the target and rename
// it; on any error the temporary is removed and an existing target is untouched.
#include <sys/resource.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "core/io/mesh_io.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::StartsWith;

std::vector<std::string> Listing(const std::string& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}
std::string Slurp(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(IoAtomicWrite, FailedWriteMidwayLeavesNothingAndKeepsTheOldFile) {
  const std::string dir = testing::TempDir();
  const std::string path = dir + "/out.mesh";
  std::ofstream(path) << "old content\n";
  // A file-size limit makes write() fail with EFBIG part way through the mesh.
  struct rlimit old;
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &old), 0);
  auto* prev = std::signal(SIGXFSZ, SIG_IGN);
  struct rlimit lim = old;
  lim.rlim_cur = 4096;
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &lim), 0);
  const absl::Status s = WriteMesh(testing::CubeGrid(6), path);
  setrlimit(RLIMIT_FSIZE, &old);
  std::signal(SIGXFSZ, prev);
  EXPECT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.message()), StartsWith(path + ": write error"));
  EXPECT_EQ(Slurp(path), "old content\n");
  EXPECT_EQ(Listing(dir), std::vector<std::string>{"out.mesh"});
}

TEST(IoAtomicWrite, FailedGzipWriteLeavesNothing) {
  const std::string dir = testing::TempDir();
  const std::string path = dir + "/out.msh.gz";
  struct rlimit old;
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &old), 0);
  auto* prev = std::signal(SIGXFSZ, SIG_IGN);
  struct rlimit lim = old;
  lim.rlim_cur = 2048;
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &lim), 0);
  const absl::Status s = WriteMesh(testing::CubeGrid(12), path);
  setrlimit(RLIMIT_FSIZE, &old);
  std::signal(SIGXFSZ, prev);
  EXPECT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.message()), StartsWith(path + ": "));
  EXPECT_TRUE(Listing(dir).empty());
}

TEST(IoAtomicWrite, FailedRenameRemovesTheTemporary) {
  // The target is a non-empty directory: the temporary is written in full, the rename fails.
  const std::string dir = testing::TempDir();
  const std::string path = dir + "/target.vtu";
  fs::create_directories(path + "/inside");
  const absl::Status s = WriteMesh(testing::RegularTet(), path);
  EXPECT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.message()), HasSubstr("cannot rename the temporary file onto it"));
  EXPECT_EQ(Listing(dir), std::vector<std::string>{"target.vtu"});
  EXPECT_TRUE(fs::is_directory(path + "/inside"));
}

TEST(IoAtomicWrite, MissingDirectoryCreatesNothing) {
  const std::string dir = testing::TempDir();
  const absl::Status s = WriteMesh(testing::RegularTet(), dir + "/no/such/dir/x.mesh");
  EXPECT_EQ(s.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(s.message()), StartsWith(dir + "/no/such/dir/x.mesh: cannot create a temporary file"));
  EXPECT_TRUE(Listing(dir).empty());
}

TEST(IoAtomicWrite, InconsistentMeshIsRefusedBeforeTouchingTheFile) {
  const std::string dir = testing::TempDir();
  const std::string path = dir + "/out.msh";
  std::ofstream(path) << "keep\n";
  SegmentedMesh m = testing::RegularTet();
  m.labels.clear();
  const absl::Status s = WriteMesh(m, path);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Slurp(path), "keep\n");
  EXPECT_EQ(Listing(dir), std::vector<std::string>{"out.msh"});
}

TEST(IoAtomicWrite, SuccessfulWriteReplacesTheFileAndKeepsItsMode) {
  const std::string dir = testing::TempDir();
  const std::string path = dir + "/out.mesh";
  std::ofstream(path) << "old\n";
  fs::permissions(path, fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read);
  ASSERT_TRUE(WriteMesh(testing::RegularTet(), path).ok());
  EXPECT_THAT(Slurp(path), StartsWith("MeshVersionFormatted 2\n"));
  EXPECT_EQ(fs::status(path).permissions() & fs::perms::all,
            fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read);
  EXPECT_EQ(Listing(dir), std::vector<std::string>{"out.mesh"});
}

TEST(IoAtomicWrite, TetgenWritesNodeEleAndFace) {
  const std::string dir = testing::TempDir();
  SegmentedMesh m = testing::RegularTet();
  m.triangles = {{0, 1, 2}};
  m.triangle_labels = {5};
  ASSERT_TRUE(WriteMesh(m, dir + "/t.1.node").ok());
  EXPECT_EQ(Listing(dir), (std::vector<std::string>{"t.1.ele", "t.1.face", "t.1.node"}));
  const Tet& t = m.tets[0];
  EXPECT_EQ(Slurp(dir + "/t.1.ele"),
            absl::StrCat("1 4 1\n1 ", t[0] + 1, " ", t[1] + 1, " ", t[2] + 1, " ", t[3] + 1, " 1\n"));
  EXPECT_EQ(Slurp(dir + "/t.1.face"), "1 1\n1 1 2 3 5\n");
}

}  // namespace
}  // namespace tetflow
