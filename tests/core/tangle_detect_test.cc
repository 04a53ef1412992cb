// Tangled input (issue 17), detection: a writer's orientation convention is reordered and
// accepted unchanged; a mesh folded in space is refused by validation and every reader, naming
// the inverted tets and the option that repairs it; a non-conforming mesh is refused up front.
#include <algorithm>
#include <cmath>
#include <map>
#include <random>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"

#include "core/interfaces/interface_structure.h"
#include "core/io/mesh_io.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/example_meshes.h"
#include "core/mesh/orientation.h"
#include "core/mesh/validate.h"
#include "core/pipeline/pipeline.h"
#include "core/quality/stats.h"
#include "core/quality/tet_quality.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

// 6^3 cubes, label 1 for x < 3 and 2 beyond: a flat interface at x = 3, jittered a little inside
// so that the tets are not all congruent.
SegmentedMesh TwoLabelGrid() {
  SegmentedMesh m = MakeLabeledGrid(6, 1.0, [](int i, int, int) { return i < 3 ? 1 : 2; });
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-0.12, 0.12);
  for (Vec3& p : m.points) {
    Vec3 q = p;
    for (int k = 0; k < 3; ++k) {
      const bool on_face = std::abs(p[k]) < 1e-9 || std::abs(p[k] - 6) < 1e-9;
      const bool on_iface = k == 0 && std::abs(p[k] - 3) < 1e-9;
      if (!on_face && !on_iface) q[k] += u(rng);
    }
    p = q;
  }
  return m;
}

std::map<int32_t, double> Volumes(const SegmentedMesh& m) {
  std::map<int32_t, double> v;
  for (size_t t = 0; t < m.tets.size(); ++t) v[m.labels[t]] += TetVolume(m, t);
  return v;
}

// Pushes k vertices of the given class (no two in one tet) through the face opposite them in
// one of their tets: to 30 % of their distance beyond that face's plane, as a bad smoother or a
// large deformation leaves them.
std::vector<int32_t> Push(SegmentedMesh& m, int k, VertexClass want, uint64_t seed) {
  auto nb = BuildTetNeighbors(m);
  EXPECT_TRUE(nb.ok());
  auto iface = BuildInterfaceStructure(m, *nb, 180.0);
  EXPECT_TRUE(iface.ok());
  const VertexTets vt = BuildVertexTets(m);
  std::vector<int32_t> order(m.points.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = int32_t(i);
  std::mt19937_64 rng(seed);
  std::shuffle(order.begin(), order.end(), rng);
  std::vector<char> blocked(m.points.size(), 0);
  std::vector<int32_t> pushed;
  for (int32_t v : order) {
    if (int(pushed.size()) == k) break;
    if (iface->vertex_class[v] != want || blocked[v] || vt.of(v).empty()) continue;
    const auto star = vt.of(v);
    const int32_t t = star[rng() % star.size()];
    const Tet& q = m.tets[t];
    const int i = LocalIndex(q, v);
    const Vec3 &a = m.points[q[kTetFaces[i][0]]], &b = m.points[q[kTetFaces[i][1]]],
               &c = m.points[q[kTetFaces[i][2]]];
    const Vec3 n = (b - a).cross(c - a).normalized();
    const Vec3 p = m.points[v];
    const Vec3 foot = p - (p - a).dot(n) * n;
    m.points[v] = foot + 0.3 * (foot - p);
    pushed.push_back(v);
    for (int32_t s : star)
      for (int32_t w : m.tets[s]) blocked[w] = 1;
  }
  EXPECT_EQ(int(pushed.size()), k) << "not enough independent vertices to push";
  return pushed;
}

// The file order of a tangled mesh as a writer that "fixes" orientations tet by tet leaves it:
// every tet positive on its own, the folds hidden.
void ReorderEachTetPositive(SegmentedMesh& m) {
  for (Tet& q : m.tets)
    if (Orient3d(m.points[q[0]], m.points[q[1]], m.points[q[2]], m.points[q[3]]) < 0)
      std::swap(q[2], q[3]);
}

TEST(Tangle, OtherConventionIsReorderedAndAcceptedUnchanged) {
  const SegmentedMesh original = TwoLabelGrid();
  for (int every : {1, 3}) {  // all tets in the other convention; a third of them
    SegmentedMesh m = original;
    size_t swapped = 0;
    for (size_t t = 0; t < m.tets.size(); t += every) std::swap(m.tets[t][2], m.tets[t][3]), ++swapped;
    ValidateReport r;
    ASSERT_TRUE(ValidateAndOrient(m, {}, nullptr, &r).ok());
    EXPECT_EQ(r.reoriented, swapped);
    EXPECT_EQ(r.inverted, 0u);
    EXPECT_EQ(m.tets, original.tets) << "reordering gives back the writer's tets";
    EXPECT_EQ(m.points, original.points);
  }
}

TEST(Tangle, TangledMeshIsRefusedNamingTheInvertedTets) {
  SegmentedMesh m = TwoLabelGrid();
  const std::vector<int32_t> pushed = Push(m, 1, VertexClass::kInterior, 3);
  ReorderEachTetPositive(m);
  SegmentedMesh copy = m;
  auto s = ValidateAndOrient(m, {}, [](size_t t) { return absl::StrCat("line ", t + 10); }, nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  const std::string msg(s.message());
  EXPECT_NE(msg.find("the mesh is tangled"), std::string::npos) << msg;
  EXPECT_NE(msg.find("--untangle=true"), std::string::npos) << msg;
  EXPECT_NE(msg.find("folded"), std::string::npos) << msg;
  EXPECT_NE(msg.find("(line "), std::string::npos) << msg;
  EXPECT_TRUE(msg.find(" label 1") != std::string::npos || msg.find(" label 2") != std::string::npos)
      << msg;
  // Accepted for untangling: the inverted tets are kept negative (not hidden by reordering),
  // each of them in the pushed vertex's star.
  ValidateReport r;
  TetNeighbors nb;
  ASSERT_TRUE(ValidateAndOrient(copy, {.allow_tangled = true}, nullptr, &r, &nb).ok());
  EXPECT_GT(r.inverted, 0u);
  EXPECT_GT(r.folded_faces, 0u);
  EXPECT_NE(msg.find(absl::StrCat(r.inverted, " of ")), std::string::npos) << msg;
  const TangleReport tr = FindTangle(copy, nb);
  for (int32_t t : tr.first_inverted) EXPECT_GE(LocalIndex(copy.tets[t], pushed[0]), 0);
  // ComputeStats sees them: "inverted" is no longer 0 as with the tet-by-tet reordering.
  EXPECT_EQ(ComputeStats(copy, &nb).inverted, int64_t(r.inverted));
}

TEST(Tangle, EveryReaderRefusesItWithFileAndLine) {
  SegmentedMesh m = TwoLabelGrid();
  Push(m, 2, VertexClass::kInterior, 5);
  ReorderEachTetPositive(m);
  auto bytes = WriteMeshToBytes(m, MeshFormat::kMedit);
  ASSERT_TRUE(bytes.ok());
  auto read = ReadMeshFromBytes(*bytes, "folded.mesh");
  ASSERT_FALSE(read.ok());
  EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(read.status().message().rfind("folded.mesh:", 0), 0u) << read.status().message();
  EXPECT_NE(read.status().message().find("tangled"), std::string::npos) << read.status().message();
  ReadOptions ro;
  ro.validate.allow_tangled = true;
  ReadReport rep;
  auto ok = ReadMeshFromBytes(*bytes, "folded.mesh", ro, &rep);
  ASSERT_TRUE(ok.ok()) << ok.status().message();
  EXPECT_GT(CountInverted(*ok).inverted, 0);
}

// A star wound twice around its centre: the bipyramid link over an equator that goes around two
// times (radius 1 the first time, 2 the second), every tet positive and the orientation
// consistent, but the neighbourhood of the centre is covered twice.
TEST(Tangle, StarWoundTwiceIsRefusedThoughNoTetIsInverted) {
  SegmentedMesh m;
  m.points = {Vec3(0, 0, 0), Vec3(0, 0, 1), Vec3(0, 0, -1)};  // centre, N, S
  const int k = 8;
  for (int i = 0; i < k; ++i) {
    const double a = 2.0 * (2 * M_PI * i / k), r = i < k / 2 ? 1.0 : 2.0;
    m.points.push_back(Vec3(r * std::cos(a), r * std::sin(a), 0));
  }
  for (int i = 0; i < k; ++i) {
    const int32_t e0 = 3 + i, e1 = 3 + (i + 1) % k;
    m.tets.push_back({0, 1, e0, e1});
    m.tets.push_back({0, 2, e1, e0});
  }
  m.labels.assign(m.tets.size(), 1);
  ValidateReport r;
  SegmentedMesh copy = m;
  auto s = ValidateAndOrient(copy, {.allow_tangled = true}, nullptr, &r);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("vertex 1: the tets around it cover its neighbourhood 2.00 times"),
            std::string::npos)
      << s.message();
  for (const Tet& q : m.tets)
    EXPECT_GT(Orient3d(m.points[q[0]], m.points[q[1]], m.points[q[2]], m.points[q[3]]), 0);
}

TEST(Tangle, NonConformingIsRefusedUpFront) {
  SegmentedMesh m;
  m.points = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1), Vec3(0, 0, -1),
              Vec3(1, 1, 1)};
  m.tets = {{0, 1, 2, 3}, {0, 2, 1, 4}, {0, 1, 2, 5}};  // face (0 1 2) bounds three tets
  m.labels = {1, 1, 1};
  auto s = ValidateAndOrient(m, {.allow_tangled = true}, nullptr, nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("not conforming"), std::string::npos) << s.message();
  // The engine refuses it too, with the reason, before any step (no internal error).
  ImproveOptions o;
  o.untangle = true;
  auto r = Improve(m, o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << r.status().message();
}
}  // namespace
}  // namespace tetflow
