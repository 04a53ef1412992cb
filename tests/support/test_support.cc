#include "support/test_support.h"

#include <atomic>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include <unistd.h>

namespace tetflow::testing {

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
  SegmentedMesh m;
  auto id = [n](int i, int j, int k) { return (k * (n + 1) + j) * (n + 1) + i; };
  for (int k = 0; k <= n; ++k)
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) m.points.emplace_back(i, j, k);
  // Kuhn subdivision: the 6 tets along the main diagonal, one per permutation of axes.
  const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i)
        for (const auto& p : perms) {
          int c[3] = {i, j, k};
          Tet t;
          t[0] = id(c[0], c[1], c[2]);
          for (int s = 0; s < 3; ++s) {
            c[p[s]] += 1;
            t[s + 1] = id(c[0], c[1], c[2]);
          }
          const Vec3 &a = m.points[t[0]], &b = m.points[t[1]], &cc = m.points[t[2]], &d = m.points[t[3]];
          if ((b - a).dot((cc - a).cross(d - a)) < 0) std::swap(t[2], t[3]);
          m.tets.push_back(t);
          m.labels.push_back(label ? label(i, j, k) : 1);
        }
  return m;
}

}  // namespace tetflow::testing
