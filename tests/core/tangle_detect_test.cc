// Tangled input (issue 17), detection: a writer's orientation convention is reordered and
// accepted unchanged; a mesh folded in space is refused by validation and every reader, naming
// the inverted tets and the option that repairs it; a non-conforming mesh is refused up front.
#include <algorithm>
#include <cmath>
#include <functional>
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
#include "tangle_meshes.h"

namespace tetflow {
namespace {

using namespace tangle_testing;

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

// An nx x ny x nz bar of unit cubes, 6 Kuhn tets each, label 1 for the first half along x and 2
// beyond, its points mapped by `f`.
SegmentedMesh Bar(int nx, int ny, int nz, const std::function<Vec3(const Vec3&)>& f) {
  SegmentedMesh m;
  auto id = [&](int i, int j, int k) { return int32_t((i * (ny + 1) + j) * (nz + 1) + k); };
  for (int i = 0; i <= nx; ++i)
    for (int j = 0; j <= ny; ++j)
      for (int k = 0; k <= nz; ++k) m.points.push_back(f(Vec3(i, j, k)));
  static constexpr int kKuhn[6][4] = {{0, 1, 3, 7}, {0, 1, 5, 7}, {0, 2, 3, 7},
                                      {0, 2, 6, 7}, {0, 4, 5, 7}, {0, 4, 6, 7}};
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k)
        for (const auto& t : kKuhn) {
          Tet q;
          for (int c = 0; c < 4; ++c)
            q[c] = id(i + (t[c] >> 2 & 1), j + (t[c] >> 1 & 1), k + (t[c] & 1));
          m.tets.push_back(q);
          m.labels.push_back(2 * i < nx ? 1 : 2);
        }
  return m;
}

// The bar wound around the z axis `turns` times (radius 6 to 8), rising 1.1 and widening by
// 0.55 per turn: past one turn its end overlaps its start (crossing its boundary), with every
// tet positive and every interior star covering its neighbourhood once.
SegmentedMesh Coil(double turns) {
  return Bar(30, 2, 2, [turns](const Vec3& p) {
    const double a = turns * 2 * M_PI * p.x() / 30, rise = a / (2 * M_PI);
    const double r = 6 + p.y() + 0.55 * rise;
    return Vec3(r * std::cos(a), r * std::sin(a), p.z() + 1.1 * rise);
  });
}

SegmentedMesh Concatenated(const SegmentedMesh& a, const SegmentedMesh& b, const Vec3& shift) {
  SegmentedMesh m = a;
  const int32_t off = int32_t(a.points.size());
  for (const Vec3& p : b.points) m.points.push_back(p + shift);
  for (Tet q : b.tets) {
    for (int32_t& v : q) v += off;
    m.tets.push_back(q);
  }
  m.labels.insert(m.labels.end(), b.labels.begin(), b.labels.end());
  return m;
}

void ExpectOverlapRefused(SegmentedMesh m, const std::string& how = "boundary crosses itself") {
  ValidateReport vr;
  auto s = ValidateAndOrient(m, {}, nullptr, &vr);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("overlaps itself"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find(how), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("label"), std::string::npos) << s.message();
  EXPECT_EQ(CountInverted(m).inverted, 0);  // nothing inverted: the overlap is all there is
}

// Overlaps without an inverted tet: the exterior boundary crosses itself.
TEST(Tangle, OverlapWithoutInvertedTetsIsRefused) {
  {
    SCOPED_TRACE("two overlapping components");
    const SegmentedMesh g = TwoLabelGrid();
    ExpectOverlapRefused(Concatenated(g, g, Vec3(2.5, 1.3, 0.7)));
  }
  {
    SCOPED_TRACE("one component wound past a full turn");
    ExpectOverlapRefused(Coil(1.2));
  }
}

// No false overlap: the coil short of a full turn, and two components glued along a face (each
// with its own copy of the face's vertices, as some writers store materials) are accepted.
TEST(Tangle, TouchingIsNoOverlap) {
  for (double turns : {0.5, 0.9}) {
    SegmentedMesh c = Coil(turns);
    EXPECT_TRUE(ValidateAndOrient(c, {}, nullptr, nullptr).ok()) << turns;
  }
  const SegmentedMesh g = TwoLabelGrid();
  SegmentedMesh glued = Concatenated(g, g, Vec3(6, 0, 0));
  auto s = ValidateAndOrient(glued, {}, nullptr, nullptr);
  EXPECT_TRUE(s.ok()) << s.message();
}

// A component wholly inside another, their boundaries apart: refused. One in a cavity of
// another (glued to it, or with a gap): accepted.
TEST(Tangle, ComponentInsideAnotherIsRefusedOneInACavityIsNot) {
  const auto identity = [](const Vec3& p) { return p; };
  {
    const SegmentedMesh g = TwoLabelGrid();
    ExpectOverlapRefused(Concatenated(g, Bar(2, 2, 2, [](const Vec3& p) { return 0.3 * p; }),
                                      Vec3(2.2, 2.3, 2.4)),
                         "lies inside");
  }
  // The 6^3 bar without its central 2^3 cells, and those cells as a component of their own.
  SegmentedMesh matrix = Bar(6, 6, 6, identity);
  SegmentedMesh holed;
  holed.points = matrix.points;
  for (size_t t = 0; t < matrix.tets.size(); ++t) {
    const size_t cell = t / 6;
    const int i = int(cell / 36), j = int(cell / 6 % 6), k = int(cell % 6);
    if (i >= 2 && i < 4 && j >= 2 && j < 4 && k >= 2 && k < 4) continue;
    holed.tets.push_back(matrix.tets[t]);
    holed.labels.push_back(matrix.labels[t]);
  }
  for (double scale : {1.0, 0.8}) {
    SegmentedMesh m = Concatenated(
        holed, Bar(2, 2, 2, [scale](const Vec3& p) { return Vec3::Constant(1 - scale) + scale * p; }),
        Vec3(2, 2, 2));
    auto s = ValidateAndOrient(m, {}, nullptr, nullptr);
    EXPECT_TRUE(s.ok()) << "inclusion scaled " << scale << ": " << s.message();
  }
}
}  // namespace
}  // namespace tetflow
