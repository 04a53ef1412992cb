// Exact metric values on hand-made tets, and the statistics record on hand-made meshes.
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <random>

#include "absl/strings/str_format.h"
#include "gtest/gtest.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/orientation.h"
#include "core/mesh/validate.h"
#include "core/quality/stats.h"
#include "core/quality/tet_quality.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

TEST(TetQuality, RegularTetHasQOneAndDihedralAcosThird) {
  SegmentedMesh m = testing::RegularTet();
  EXPECT_NEAR(TetQ(m, 0), 1.0, 1e-14);
  const Tet& t = m.tets[0];
  const auto ang = DihedralAngles(m.points[t[0]], m.points[t[1]], m.points[t[2]], m.points[t[3]]);
  for (double a : ang) EXPECT_NEAR(a, std::acos(1.0 / 3.0), 1e-14);
  EXPECT_NEAR(TetVolume(m, 0), 1.0 / (6.0 * std::sqrt(2.0)), 1e-15);
}

TEST(TetQuality, RightCornerTet) {
  // Corner tet of the unit cube: V = 1/6, edges 1,1,1,sqrt2 x3: sum e^2 = 9.
  const Vec3 a(0, 0, 0), b(1, 0, 0), c(0, 1, 0), d(0, 0, 1);
  EXPECT_DOUBLE_EQ(SignedVolume(a, b, c, d), 1.0 / 6.0);
  EXPECT_NEAR(LiuJoeQ(a, b, c, d), 8.0 * std::pow(3.0, 2.5) / 6.0 / 27.0, 1e-15);
  const auto ang = DihedralAngles(a, b, c, d);
  // Edges 01, 02, 03 (axes): 90 deg; edges 12, 13, 23: acos(1/sqrt3).
  for (int e = 0; e < 3; ++e) EXPECT_NEAR(ang[e], std::numbers::pi / 2, 1e-15);
  for (int e = 3; e < 6; ++e) EXPECT_NEAR(ang[e], std::acos(1.0 / std::sqrt(3.0)), 1e-15);
  // Inverted: swapping two vertices negates V and Q.
  EXPECT_LT(LiuJoeQ(a, c, b, d), 0);
}

TEST(TetQuality, SliverHasSmallQAndExtremeDihedrals) {
  const double h = 1e-3;
  const Vec3 a(0, 0, 0), b(1, 1, 0), c(1, 0, h), d(0, 1, h);
  const double q = std::abs(LiuJoeQ(a, b, c, d));
  EXPECT_LT(q, 0.01);
  const auto r = DihedralMinMax(a, b, c, d);
  EXPECT_LT(r.min, 0.01);
  EXPECT_GT(r.max, std::numbers::pi - 0.01);
}

TEST(Orientation, CertainSignAndDegenerate) {
  const Vec3 a(0, 0, 0), b(1, 0, 0), c(0, 1, 0), d(0, 0, 1);
  EXPECT_EQ(CertainOrientation(a, b, c, d), 1);
  EXPECT_EQ(CertainOrientation(a, c, b, d), -1);
  EXPECT_EQ(CertainOrientation(a, b, c, Vec3(0.3, 0.3, 0)), 0);
  // Far from the origin, a flat tet stays uncertifiable rather than taking a random sign.
  const Vec3 o(1e8, 1e8, 1e8);
  EXPECT_EQ(CertainOrientation(o, o + Vec3(1, 0, 0), o + Vec3(0, 1, 0), o + Vec3(1, 1, 0)), 0);
}

TEST(Validate, ReorientsNegativeTetsAndCountsThem) {
  SegmentedMesh m = testing::CubeGrid(2);
  for (size_t t = 0; t < m.tets.size(); t += 3) std::swap(m.tets[t][0], m.tets[t][1]);
  ValidateReport r;
  ASSERT_TRUE(ValidateAndOrient(m, {}, nullptr, &r).ok());
  EXPECT_EQ(r.reoriented, (m.tets.size() + 2) / 3);
  for (size_t t = 0; t < m.tets.size(); ++t) EXPECT_GT(TetVolume(m, t), 0);
}

TEST(Validate, RejectsZeroVolumeUnlessAllowed) {
  SegmentedMesh m;
  m.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(1, 1, 0)};
  m.tets = {{0, 1, 2, 3}};
  m.labels = {1};
  auto s = ValidateAndOrient(m, {}, [](size_t) { return std::string("line 7"); }, nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("tet 1 (line 7): zero volume"), std::string::npos) << s.message();
  ValidateReport r;
  EXPECT_TRUE(ValidateAndOrient(m, {.allow_degenerate = true}, nullptr, &r).ok());
  EXPECT_EQ(r.degenerate, 1u);
}

TEST(Validate, RejectsIndexOutOfRangeNanLabelZeroDuplicateAndTripleFace) {
  {
    SegmentedMesh m = testing::RegularTet();
    m.tets[0][2] = 9;
    auto s = ValidateAndOrient(m, {}, nullptr, nullptr);
    EXPECT_NE(s.message().find("vertex index 10 is out of range 1..4"), std::string::npos) << s;
  }
  {
    SegmentedMesh m = testing::RegularTet();
    m.points[1].y() = std::nan("");
    auto s = ValidateAndOrient(m, {}, nullptr, nullptr);
    EXPECT_NE(s.message().find("vertex 2 has a non-finite coordinate"), std::string::npos) << s;
  }
  {
    SegmentedMesh m = testing::RegularTet();
    m.labels[0] = 0;
    auto s = ValidateAndOrient(m, {}, nullptr, nullptr);
    EXPECT_NE(s.message().find("label 0"), std::string::npos) << s;
  }
  {
    SegmentedMesh m = testing::RegularTet();
    m.tets.push_back({m.tets[0][1], m.tets[0][0], m.tets[0][3], m.tets[0][2]});
    m.labels.push_back(1);
    auto s = ValidateAndOrient(m, {}, nullptr, nullptr);
    EXPECT_NE(s.message().find("duplicate tet"), std::string::npos) << s;
  }
  {
    // Three tets on face (0 1 2): apexes above, below, and above again.
    SegmentedMesh m;
    m.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0.2, 0.2, 1), Vec3(0.2, 0.2, -1),
                Vec3(0.3, 0.1, 2)};
    m.tets = {{0, 1, 2, 3}, {0, 2, 1, 4}, {0, 1, 2, 5}};
    m.labels = {1, 1, 2};
    auto s = ValidateAndOrient(m, {}, nullptr, nullptr);
    EXPECT_NE(s.message().find("face (1 2 3) is shared by 3 tets"), std::string::npos) << s;
  }
}

TEST(Adjacency, NeighborsOfACubeGridAreSymmetric) {
  SegmentedMesh m = testing::CubeGrid(3);
  auto nb = BuildTetNeighbors(m);
  ASSERT_TRUE(nb.ok());
  int64_t boundary = 0;
  for (size_t t = 0; t < m.tets.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      const int32_t o = (*nb)[t][f];
      if (o == kNoTet) {
        ++boundary;
        continue;
      }
      bool back = false;
      for (int g = 0; g < 4; ++g) back |= (*nb)[o][g] == static_cast<int32_t>(t);
      EXPECT_TRUE(back);
    }
  EXPECT_EQ(boundary, 6 * 3 * 3 * 2);  // 6 faces of the cube, 9 squares each, 2 triangles
  VertexTets vt = BuildVertexTets(m);
  // The main diagonal of every unit cube is shared by all 6 of its tets.
  EXPECT_EQ(TetsAroundEdge(m, vt, 0, 1 + 4 + 16).size(), 6u);
}

// A cube grid with its vertices renumbered and its tets shuffled, so that faces meet in an
// order unlike the generator's.
SegmentedMesh ShuffledGrid(int n, unsigned seed) {
  SegmentedMesh m = testing::CubeGrid(n, [](int i, int j, int k) { return 1 + (i + 2 * j + k) % 3; });
  std::mt19937 rng(seed);
  std::vector<int32_t> perm(m.points.size());
  for (size_t i = 0; i < perm.size(); ++i) perm[i] = static_cast<int32_t>(i);
  std::shuffle(perm.begin(), perm.end(), rng);
  std::vector<Vec3> pts(m.points.size());
  for (size_t i = 0; i < perm.size(); ++i) pts[perm[i]] = m.points[i];
  m.points = pts;
  std::vector<size_t> order(m.tets.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  std::vector<Tet> tets;
  std::vector<int32_t> labels;
  for (size_t i : order) {
    Tet t = m.tets[i];
    for (int32_t& v : t) v = perm[v];
    std::rotate(t.begin(), t.begin() + rng() % 3, t.begin() + 3);  // even: orientation kept
    tets.push_back(t);
    labels.push_back(m.labels[i]);
  }
  m.tets = tets;
  m.labels = labels;
  return m;
}

TEST(Adjacency, MatchesAMapOfSortedFaces) {
  const SegmentedMesh m = ShuffledGrid(5, 11);
  auto nb = BuildTetNeighbors(m);
  ASSERT_TRUE(nb.ok()) << nb.status();
  std::map<std::array<int32_t, 3>, std::vector<std::pair<int32_t, int>>> faces;
  for (size_t t = 0; t < m.tets.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      std::array<int32_t, 3> k = {m.tets[t][kTetFaces[f][0]], m.tets[t][kTetFaces[f][1]],
                                  m.tets[t][kTetFaces[f][2]]};
      std::sort(k.begin(), k.end());
      faces[k].push_back({static_cast<int32_t>(t), f});
    }
  int64_t boundary = 0;
  for (const auto& [k, v] : faces) {
    ASSERT_LE(v.size(), 2u);
    if (v.size() == 1) {
      EXPECT_EQ((*nb)[v[0].first][v[0].second], kNoTet);
      ++boundary;
    } else {
      EXPECT_EQ((*nb)[v[0].first][v[0].second], v[1].first);
      EXPECT_EQ((*nb)[v[1].first][v[1].second], v[0].first);
    }
  }
  EXPECT_EQ(boundary, 6 * 5 * 5 * 2);
}

TEST(Adjacency, ReportsTheFaceWithTheSmallestVertexSharedByThreeTets) {
  SegmentedMesh m = ShuffledGrid(4, 5);
  // Two extra tets on two different faces of the grid; the report names the face whose
  // smallest vertex is lower, with its tets in increasing order.
  const Vec3 apex(0.5, 0.5, 0.5);
  m.points.push_back(apex);
  const int32_t top = static_cast<int32_t>(m.points.size() - 1);
  auto nb0 = BuildTetNeighbors(m);
  ASSERT_TRUE(nb0.ok());
  auto interior_face = [&](size_t t) {
    int f = 0;
    while ((*nb0)[t][f] == kNoTet) ++f;
    return std::array<int32_t, 3>{m.tets[t][kTetFaces[f][0]], m.tets[t][kTetFaces[f][1]],
                                  m.tets[t][kTetFaces[f][2]]};
  };
  std::array<int32_t, 3> fa = interior_face(10);
  std::array<int32_t, 3> fb = interior_face(200);
  m.tets.push_back({fb[0], fb[1], fb[2], top});
  m.tets.push_back({fa[0], fa[1], fa[2], top});
  m.labels.push_back(1);
  m.labels.push_back(1);
  FaceMatchError e;
  auto nb = BuildTetNeighbors(m, &e);
  ASSERT_FALSE(nb.ok());
  std::sort(fa.begin(), fa.end());
  std::sort(fb.begin(), fb.end());
  const std::array<int32_t, 3> want = std::min(fa, fb);
  EXPECT_EQ(e.kind, FaceMatchError::kFaceSharedBy3);
  EXPECT_EQ(e.face, want);
  ASSERT_EQ(e.tets.size(), 3u);
  EXPECT_TRUE(std::is_sorted(e.tets.begin(), e.tets.end()));
  EXPECT_EQ(e.tets.back(), want == fa ? static_cast<int32_t>(m.tets.size() - 1)
                                      : static_cast<int32_t>(m.tets.size() - 2));
  EXPECT_NE(std::string(nb.status().message())
                .find(absl::StrFormat("face (%d %d %d) is shared by 3 tets", want[0] + 1,
                                      want[1] + 1, want[2] + 1)),
            std::string::npos)
      << nb.status();
}

TEST(Adjacency, RejectsAVertexIndexOutOfRangeNamingTheFirstTet) {
  SegmentedMesh m = testing::CubeGrid(2);
  m.tets[30][1] = -1;
  m.tets[5][3] = static_cast<int32_t>(m.points.size());
  auto nb = BuildTetNeighbors(m);
  ASSERT_FALSE(nb.ok());
  EXPECT_NE(std::string(nb.status().message()).find("tet 6 has a vertex index out of range 1..27"),
            std::string::npos)
      << nb.status();
}

TEST(Validate, KeepsTheNeighboursOfTheOrientedTets) {
  SegmentedMesh m = ShuffledGrid(3, 2);
  for (size_t t = 0; t < m.tets.size(); t += 2) std::swap(m.tets[t][0], m.tets[t][1]);
  TetNeighbors kept;
  ValidateReport r;
  ASSERT_TRUE(ValidateAndOrient(m, {}, nullptr, &r, &kept).ok());
  EXPECT_EQ(r.reoriented, (m.tets.size() + 1) / 2);
  auto fresh = BuildTetNeighbors(m);
  ASSERT_TRUE(fresh.ok());
  EXPECT_EQ(kept, *fresh);
}

TEST(TetQuality, DihedralSummaryAgreesWithTheSixAngles) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 2000; ++i) {
    Vec3 p[4];
    for (auto& x : p) x = Vec3(u(rng), u(rng), u(rng));
    if (i % 4 == 0) p[3] = 0.5 * (p[0] + p[1]) + 1e-4 * Vec3(u(rng), u(rng), u(rng));  // slivers
    const auto ang = DihedralAngles(p[0], p[1], p[2], p[3]);
    const DihedralSummary s = SummarizeDihedrals(p[0], p[1], p[2], p[3]);
    EXPECT_NEAR(s.min, *std::min_element(ang.begin(), ang.end()), 1e-15);
    EXPECT_NEAR(s.max, *std::max_element(ang.begin(), ang.end()), 1e-15);
    for (int e = 0; e < 6; ++e) EXPECT_NEAR(s.cosine[e], std::cos(ang[e]), 1e-14);
  }
  // A face of zero area: angle 0 at its edges, as DihedralAngles has it.
  const Vec3 a(0, 0, 0), b(1, 0, 0), c(2, 0, 0), d(0, 1, 0);
  const DihedralSummary s = SummarizeDihedrals(a, b, c, d);
  EXPECT_EQ(s.min, 0.0);
}

TEST(Stats, HistogramAndExtremesMatchTheSixAnglesOfEveryTet) {
  SegmentedMesh m = ShuffledGrid(4, 9);
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-0.2, 0.2);
  for (Vec3& p : m.points) p += Vec3(u(rng), u(rng), u(rng));
  ValidateReport r;
  ASSERT_TRUE(ValidateAndOrient(m, {}, nullptr, &r).ok());
  const QualityStats s = ComputeStats(m);
  std::vector<int64_t> hist(180, 0);
  double lo = 180, hi = 0;
  int64_t below10 = 0;
  for (size_t t = 0; t < m.tets.size(); ++t) {
    const Tet& v = m.tets[t];
    const auto ang = DihedralAngles(m.points[v[0]], m.points[v[1]], m.points[v[2]], m.points[v[3]]);
    double tlo = 180;
    for (double x : ang) {
      const double deg = x * 180 / std::numbers::pi;
      ++hist[std::clamp(static_cast<int>(deg), 0, 179)];
      tlo = std::min(tlo, deg);
      hi = std::max(hi, deg);
    }
    lo = std::min(lo, tlo);
    below10 += tlo < 10;
  }
  EXPECT_EQ(s.dihedral_histogram, hist);
  EXPECT_NEAR(s.dihedral_min, lo, 1e-12);
  EXPECT_NEAR(s.dihedral_max, hi, 1e-12);
  EXPECT_EQ(s.min_dihedral_below[1], below10);
  // The interface summary does not depend on the numbering.
  const QualityStats g = ComputeStats(testing::CubeGrid(4, [](int i, int j, int k) { return 1 + (i + 2 * j + k) % 3; }));
  EXPECT_EQ(s.patches, g.patches);
  EXPECT_EQ(s.exterior_patches, g.exterior_patches);
  EXPECT_EQ(s.interface_triangles, g.interface_triangles);
  EXPECT_EQ(s.labels, 3);
  int64_t tets = 0;
  for (const auto& [l, ls] : s.per_label) tets += ls.tets;
  EXPECT_EQ(tets, s.tets);
}

// The record's dihedral figures are SummarizeDihedrals' of every tet exactly (ComputeStats computes
// the extreme angles only where a cosine does not decide, and bins from a guess): strongly
// perturbed grids (slivers, caps, inverted tets) and Kuhn cubes (angles of exactly 45, 60, 90).
TEST(Stats, DihedralFiguresAreExactlyThoseOfEachTet) {
  std::array<double, 181> edge;
  for (int k = 0; k <= 180; ++k) edge[k] = std::cos(k * std::numbers::pi / 180.0);
  edge[90] = 0.0;
  edge[180] = -1.0;
  for (double amplitude : {0.0, 0.3, 0.6}) {
    SegmentedMesh m = ShuffledGrid(5, 3);
    std::mt19937 rng(9);
    std::uniform_real_distribution<double> u(-amplitude, amplitude);
    for (Vec3& p : m.points) p += Vec3(u(rng), u(rng), u(rng));
    const QualityStats s = ComputeStats(m);
    std::vector<int64_t> hist(180, 0);
    double lo = std::numeric_limits<double>::infinity(), hi = 0;
    std::array<int64_t, 4> below{};
    int64_t above160 = 0, above170 = 0;
    for (const Tet& v : m.tets) {
      const DihedralSummary d = SummarizeDihedrals(m.points[v[0]], m.points[v[1]], m.points[v[2]], m.points[v[3]]);
      for (double c : d.cosine) {
        int k = 0;
        while (k < 180 && edge[k + 1] >= c) ++k;
        ++hist[std::min(k, 179)];
      }
      const double tlo = d.min * (180.0 / std::numbers::pi), thi = d.max * (180.0 / std::numbers::pi);
      lo = std::min(lo, tlo);
      hi = std::max(hi, thi);
      for (int k = 0; k < 4; ++k) below[k] += tlo < kDihedralThresholdsDeg[k];
      above160 += thi > 160;
      above170 += thi > 170;
    }
    EXPECT_EQ(s.dihedral_histogram, hist) << amplitude;
    EXPECT_EQ(s.dihedral_min, lo) << amplitude;
    EXPECT_EQ(s.dihedral_max, hi) << amplitude;
    EXPECT_EQ(s.min_dihedral_below, below) << amplitude;
    EXPECT_EQ(s.max_dihedral_above_160, above160) << amplitude;
    EXPECT_EQ(s.max_dihedral_above_170, above170) << amplitude;
    if (amplitude == 0.6) {
      EXPECT_GT(below[0], 10);  // the thresholds are exercised
      EXPECT_GT(above170, 10);
    }
  }
}

TEST(Stats, CubeGridRecord) {
  // Two labels split at x = 1 on a 2x2x2 grid of Kuhn cubes.
  SegmentedMesh m = testing::CubeGrid(2, [](int i, int, int) { return i == 0 ? 1 : 2; });
  QualityStats s = ComputeStats(m);
  EXPECT_EQ(s.tets, 48);
  EXPECT_EQ(s.vertices, 27);
  // Every Kuhn tet is congruent: V = 1/6, edges 1,1,1,sqrt2,sqrt2,sqrt3: sum e^2 = 10.
  const double q = 8.0 * std::pow(3.0, 2.5) / 6.0 / std::pow(10.0, 1.5);
  EXPECT_NEAR(s.q_min, q, 1e-15);
  EXPECT_NEAR(s.q_max, q, 1e-15);
  EXPECT_NEAR(s.q_avg, q, 1e-15);
  EXPECT_EQ(s.q_bins[3], 48);  // q = 0.6572...
  EXPECT_NEAR(s.dihedral_min, 45.0, 1e-12);
  EXPECT_NEAR(s.dihedral_max, 90.0, 1e-12);
  EXPECT_EQ(s.min_dihedral_below[3], 0);
  EXPECT_EQ(s.inverted, 0);
  ASSERT_EQ(s.per_label.size(), 2u);
  EXPECT_NEAR(s.per_label.at(1).volume, 4.0, 1e-14);
  EXPECT_NEAR(s.per_label.at(2).volume, 4.0, 1e-14);
  EXPECT_EQ(s.per_label.at(1).tets, 24);
  EXPECT_EQ(s.patches, 3);           // (0,1) (0,2) (1,2)
  EXPECT_EQ(s.exterior_patches, 2);
  EXPECT_EQ(s.interface_triangles, 6 * 8 + 8);  // 48 exterior + 8 on the plane x = 1
  EXPECT_NEAR(s.interface_area, 4.0, 1e-14);
  EXPECT_NEAR(s.exterior_area, 24.0, 1e-13);
  int64_t hist = 0;
  for (int64_t c : s.dihedral_histogram) hist += c;
  EXPECT_EQ(hist, 6 * 48);
  const auto j = StatsToJson(s);
  EXPECT_EQ(j["Q_bins"][3], 48);
  EXPECT_EQ(j["label_tets"]["2"], 24);
}

}  // namespace
}  // namespace tetflow
