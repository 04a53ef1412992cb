// Face matching around a vertex of very high valence (a fan of tets sharing one vertex):
// the neighbours are those of a reference matching (a map of sorted faces), deterministic, and
// every set-up phase polls its CancelCheck.
#include <cmath>
#include <map>

#include "core/mesh/cancellable_setup.h"
#include "core/quality/cancellable_stats.h"
#include "gtest/gtest.h"

namespace tetflow {
namespace {

// Tets (apex, p_i, p_i+1, p_i+2) over points p_i on a helix: every tet has the apex, each
// interior face is shared by two consecutive tets.
SegmentedMesh Fan(int n) {
  SegmentedMesh m;
  m.points.push_back(Vec3(0, 0, -5));
  for (int i = 0; i < n + 2; ++i)
    m.points.push_back(Vec3(std::cos(0.1 * i), std::sin(0.1 * i), 0.01 * i));
  for (int i = 0; i < n; ++i) {
    m.tets.push_back({0, i + 1, i + 2, i + 3});
    m.labels.push_back(1 + i % 3);
  }
  return m;
}

TetNeighbors Reference(const SegmentedMesh& m) {
  std::map<std::array<int32_t, 3>, std::vector<std::pair<int32_t, int>>> faces;
  for (int32_t t = 0; t < int32_t(m.tets.size()); ++t)
    for (int f = 0; f < 4; ++f) {
      std::array<int32_t, 3> k;
      int j = 0;
      for (int i = 0; i < 4; ++i)
        if (i != f) k[j++] = m.tets[t][i];
      std::sort(k.begin(), k.end());
      faces[k].push_back({t, f});
    }
  TetNeighbors nb(m.tets.size(), {kNoTet, kNoTet, kNoTet, kNoTet});
  for (const auto& [k, v] : faces)
    if (v.size() == 2) {
      nb[v[0].first][v[0].second] = v[1].first;
      nb[v[1].first][v[1].second] = v[0].first;
    }
  return nb;
}

TEST(AdjacencyValence, FanAroundOneVertexMatchesTheReference) {
  const SegmentedMesh m = Fan(20000);
  auto nb = BuildTetNeighbors(m);
  ASSERT_TRUE(nb.ok()) << nb.status();
  EXPECT_EQ(*nb, Reference(m));
  // And with the apex numbered last (its faces then fall in other buckets).
  SegmentedMesh r = m;
  std::swap(r.points.front(), r.points.back());
  const int32_t last = int32_t(r.points.size()) - 1;
  for (Tet& t : r.tets)
    for (int32_t& v : t) v = v == 0 ? last : (v == last ? 0 : v);
  auto nr = BuildTetNeighbors(r);
  ASSERT_TRUE(nr.ok()) << nr.status();
  EXPECT_EQ(*nr, Reference(r));
}

TEST(AdjacencyValence, AFaceSharedByThreeTetsInAHighValenceBucketIsReported) {
  SegmentedMesh m = Fan(5000);
  m.points.push_back(Vec3(3, 3, 3));
  const int32_t extra = int32_t(m.points.size()) - 1;
  m.tets.push_back({0, 2500, 2501, extra});  // face (0, 2500, 2501) is already in two tets
  m.labels.push_back(1);
  FaceMatchError e;
  auto nb = BuildTetNeighbors(m, &e);
  ASSERT_FALSE(nb.ok());
  EXPECT_EQ(e.kind, FaceMatchError::kFaceSharedBy3);
  EXPECT_EQ(e.face, (std::array<int32_t, 3>{0, 2500, 2501}));
  EXPECT_EQ(e.tets, (std::vector<int32_t>{2498, 2499, 5000}));
}

TEST(AdjacencyValence, EverySetUpPhasePollsItsCancelCheck) {
  const SegmentedMesh m = Fan(3000);
  int polls = 0;
  CancelCheck count = [&] { return ++polls < 0; };
  ASSERT_TRUE(BuildTetNeighbors(m, nullptr, count).ok());
  EXPECT_GE(polls, 3);
  CancelCheck now = [] { return true; };
  EXPECT_EQ(BuildTetNeighbors(m, nullptr, now).status().code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(BuildVertexTets(m, now).status().code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(ComputeStats(m, nullptr, now).status().code(), absl::StatusCode::kCancelled);
  // Not cancelled: the same results as the calls without a check.
  auto vt = BuildVertexTets(m, count);
  ASSERT_TRUE(vt.ok());
  EXPECT_EQ(vt->tets, BuildVertexTets(m).tets);
  auto st = ComputeStats(m, nullptr, count);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->q_min, ComputeStats(m).q_min);
  EXPECT_EQ(st->interface_triangles, ComputeStats(m).interface_triangles);
}

}  // namespace
}  // namespace tetflow
