#include "support/test_support.h"

#include <gtest/gtest.h>
#include <zlib.h>

#include <atomic>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "core/mesh/example_meshes.h"
#include <unistd.h>

namespace tetflow::testing {

std::string Gzip(const std::string& raw) {
  z_stream zs{};
  EXPECT_EQ(deflateInit2(&zs, 9, Z_DEFLATED, 16 + MAX_WBITS, 9, Z_DEFAULT_STRATEGY), Z_OK);
  std::string out(deflateBound(&zs, raw.size()), '\0');
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(raw.data()));
  zs.avail_in = static_cast<uInt>(raw.size());
  zs.next_out = reinterpret_cast<Bytef*>(out.data());
  zs.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(deflate(&zs, Z_FINISH), Z_STREAM_END);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

std::string DataPath(const std::string& name) { return absl::StrCat(TETFLOW_TEST_DATA, "/", name); }

std::string CorpusPath(const std::string& name) {
  const std::string p = absl::StrCat(TETFLOW_SHARED_DIR, "/corpus/", name);
  return std::filesystem::exists(p) ? p : std::string();
}

std::string TempDir() {
  static std::atomic<int> counter{0};
  const auto base = std::filesystem::temp_directory_path() /
                    absl::StrCat("tetflow-test-", getpid(), "-", counter++);
  std::filesystem::remove_all(base);
  std::filesystem::create_directories(base);
  return base.string();
}

SegmentedMesh RegularTet() {
  SegmentedMesh m;
  const double s = 1.0 / std::sqrt(8.0);  // edge length 1 for (+-s, ...) alternate corners
  m.points = {Vec3(s, s, s), Vec3(s, -s, -s), Vec3(-s, s, -s), Vec3(-s, -s, s)};
  m.tets = {{0, 1, 2, 3}};
  if ((m.points[1] - m.points[0]).dot((m.points[2] - m.points[0]).cross(m.points[3] - m.points[0])) < 0)
    std::swap(m.tets[0][2], m.tets[0][3]);
  m.labels = {1};
  return m;
}

SegmentedMesh CubeGrid(int n, int (*label)(int, int, int)) {
  return MakeLabeledGrid(n, 1.0, label ? std::function<int(int, int, int)>(label) : nullptr);
}

}  // namespace tetflow::testing
