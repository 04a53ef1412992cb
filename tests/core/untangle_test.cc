// Tangled input (issue 17), untangling: Improve refuses a tangled mesh unless asked; with the
// untangle option a mesh with K pushed vertices (interior and on interfaces) is untangled
// (conforming, no inverted tet, labels' volumes kept) and then improves as the mesh it was made
// from.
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
#include "core/geometry/untangle.h"
#include "core/pipeline/untangle_step.h"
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
// Interface vertices are taken only where every label around them holds at least
// `min_label_volume` (in cubed mean edge lengths): a label of a few tets (gmsh_multi_small has
// one of 0.6 h^3) changes its volume by more than 2e-3 for any vertex move of 0.01 h.
std::vector<int32_t> Push(SegmentedMesh& m, int k, VertexClass want, uint64_t seed,
                          double min_label_volume = 50) {
  double h = 0;
  for (const Tet& q : m.tets)
    for (auto [a, b] : kTetEdges) h += (m.points[q[a]] - m.points[q[b]]).norm();
  h /= 6.0 * double(m.tets.size());
  const auto volumes = Volumes(m);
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
    bool exterior = false;  // material interfaces only (see the tests' comment)
    for (int32_t s : star)
      for (int f = 0; f < 4; ++f) exterior |= (*nb)[s][f] == kNoTet && m.tets[s][f] != v;
    if (want != VertexClass::kInterior && exterior) continue;
    bool small_label = false;
    for (int32_t s : star) small_label |= volumes.at(m.labels[s]) < min_label_volume * h * h * h;
    if (want != VertexClass::kInterior && small_label) continue;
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

TEST(Tangle, ImproveRefusesTangledInputUnlessAsked) {
  SegmentedMesh m = TwoLabelGrid();
  Push(m, 1, VertexClass::kInterior, 11);
  ASSERT_TRUE(ValidateAndOrient(m, {.allow_tangled = true}, nullptr, nullptr).ok());
  SegmentedMesh kept = m;
  auto r = Improve(m, ImproveOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("--untangle=true"), std::string::npos) << r.status().message();
  EXPECT_EQ(m.points, kept.points);
}

TEST(Tangle, WhatCannotBeUntangledIsNamedAndLeftUnchanged) {
  SegmentedMesh m = TwoLabelGrid();
  Push(m, 3, VertexClass::kInterior, 13);
  ASSERT_TRUE(ValidateAndOrient(m, {.allow_tangled = true}, nullptr, nullptr).ok());
  const SegmentedMesh before = m;
  auto nb = BuildTetNeighbors(m);
  ASSERT_TRUE(nb.ok());
  UntangleOptions uo;
  uo.max_sweeps = 0;  // no sweep allowed: the tangle stays
  auto r = Untangle(m, *nb, uo);
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->untangled);
  EXPECT_EQ(r->left_count, CountInverted(before).inverted);
  ASSERT_FALSE(r->left.empty());
  for (int32_t t : r->left) EXPECT_LT(TetVolume(before, t), 0);
}

struct Case {
  int k;
  VertexClass where;
};

void ExpectUntangles(const SegmentedMesh& original, const Case& c, uint64_t seed,
                     bool compare_improve, double volume_tolerance = 2e-3) {
  SCOPED_TRACE(absl::StrCat("K=", c.k, " ", c.where == VertexClass::kInterior ? "interior" : "interface"));
  SegmentedMesh m = original;
  const std::vector<int32_t> pushed = Push(m, c.k, c.where, seed);
  const SegmentedMesh pushed_mesh = m;
  ReorderEachTetPositive(m);
  if (getenv("TANGLE_DEBUG")) {
    const auto va = Volumes(original), vb = Volumes(m);  // |V| of each tet: the pushed state
    for (auto [l, v] : va) fprintf(stderr, "  label %d V %.4g pushed %.3e\n", l, v, vb.at(l) / v - 1);
  }
  ValidateReport vr;
  ASSERT_TRUE(ValidateAndOrient(m, {.allow_tangled = true}, nullptr, &vr).ok());
  ASSERT_GT(vr.inverted, 0u);
  ImproveOptions o;
  o.untangle = true;
  o.threads = 1;
  std::vector<StepReport> steps;
  std::vector<double> drift;
  auto us = UntangleStep(m, o, [&](const StepReport& r) {
    steps.push_back(r);
    double worst = 0;
    const auto v0 = Volumes(original), v1 = Volumes(m);
    for (auto [l, v] : v0) worst = std::max(worst, std::abs(v1.at(l) / v - 1));
    drift.push_back(worst);
  }, nullptr);
  if (getenv("TANGLE_DEBUG"))
    for (size_t i = 0; i < steps.size(); ++i) {
      const StepReport& r = steps[i];
      std::string line = absl::StrCat(r.step, " dVmax=", drift[i]);
      for (auto [k, v] : r.counters) line += absl::StrCat(" ", k, "=", v);
      fprintf(stderr, "%s disp %g  %s\n", line.c_str(), r.max_displacement, StatsOneLine(r.stats).c_str());
    }
  ASSERT_TRUE(us.ok()) << us.message();
  // Conforming, nothing inverted, nothing folded.
  auto nb = BuildTetNeighbors(m);
  ASSERT_TRUE(nb.ok());
  const TangleReport tr = FindTangle(m, *nb);
  EXPECT_EQ(tr.inverted, 0);
  EXPECT_EQ(tr.degenerate, 0);
  EXPECT_EQ(tr.folded_faces, 0);
  EXPECT_EQ(m.tets, original.tets);
  // The reports: inverted / folded counts from the tangle down to 0.
  ASSERT_GE(steps.size(), 2u);
  EXPECT_EQ(steps.front().step, "untangle");
  EXPECT_EQ(steps.front().counters.at("inverted"), int64_t(vr.inverted));
  EXPECT_GT(steps.front().counters.at("folded_faces"), 0);
  EXPECT_EQ(steps.back().counters.at("inverted"), 0);
  EXPECT_EQ(steps.back().counters.at("folded_faces"), 0);
  EXPECT_EQ(steps.back().stats.inverted, 0);
  EXPECT_EQ(steps.back().counters.at("moved_corners"), 0);
  if (getenv("TANGLE_DEBUG"))
    for (int32_t v : pushed)
      fprintf(stderr, "  pushed %d: pushed off by %.4f, left off by %.4f\n", v,
              (pushed_mesh.points[v] - original.points[v]).norm(), (m.points[v] - original.points[v]).norm());
  // Every label's volume within 2e-3 of the mesh before it was tangled.
  const auto v0 = Volumes(original), v1 = Volumes(m);
  for (auto [l, v] : v0) EXPECT_NEAR(v1.at(l) / v, 1.0, volume_tolerance) << "label " << l;
  if (!compare_improve) return;
  ImproveOptions io;
  io.threads = 1;
  // The original's improvement, once per mesh (the cases of one test share it).
  static std::map<std::vector<Vec3>, absl::StatusOr<ImproveResult>,
                  bool (*)(const std::vector<Vec3>&, const std::vector<Vec3>&)>
      improved([](const std::vector<Vec3>& x, const std::vector<Vec3>& y) {
        return std::lexicographical_compare(x.begin(), x.end(), y.begin(), y.end(),
                                            [](const Vec3& p, const Vec3& q) {
                                              return std::lexicographical_compare(
                                                  p.data(), p.data() + 3, q.data(), q.data() + 3);
                                            });
      });
  auto it = improved.find(original.points);
  if (it == improved.end()) {
    SegmentedMesh a = original;
    it = improved.emplace(original.points, Improve(a, io)).first;
  }
  const absl::StatusOr<ImproveResult>& ra = it->second;
  SegmentedMesh b = m;
  auto rb = Improve(b, io);
  ASSERT_TRUE(ra.ok()) << ra.status().message();
  ASSERT_TRUE(rb.ok()) << rb.status().message();
  EXPECT_EQ(rb->final.inverted, 0);
  // The engine's default-mode targets (min dihedral >= 12 deg, max <= 160): reached on the
  // untangled mesh within 1 deg as far as they are on the mesh it was made from.
  EXPECT_GE(rb->final.dihedral_min, std::min(ra->final.dihedral_min, 12.0) - 1.0)
      << "from the original: " << ra->final.dihedral_min;
  EXPECT_LE(rb->final.dihedral_max, std::max(ra->final.dihedral_max, 160.0) + 1.0)
      << "from the original: " << ra->final.dihedral_max;
  if (getenv("TANGLE_DEBUG"))
    fprintf(stderr, "improved: original %.2f..%.2f, untangled %.2f..%.2f\n", ra->final.dihedral_min,
            ra->final.dihedral_max, rb->final.dihedral_min, rb->final.dihedral_max);
}

TEST(Tangle, UntanglesPushedVerticesOfAGeneratedMesh) {
  const SegmentedMesh original = TwoLabelGrid();
  for (Case c : {Case{1, VertexClass::kInterior}, Case{5, VertexClass::kInterior},
                 Case{20, VertexClass::kInterior}, Case{1, VertexClass::kSurface},
                 Case{5, VertexClass::kSurface}})
    ExpectUntangles(original, c, 17 + c.k, /*compare_improve=*/c.k != 20);
  // (K = 20 on this grid's one flat interface: its 25 inner vertices hold no 20 that share no
  // tet; the corpus case below has it.)
}

TEST(Tangle, UntanglesPushedVerticesOfTheCorpusMesh) {
  CORPUS_OR_SKIP(path, "gmsh_multi_small.mesh");
  auto read = ReadMesh(path);
  ASSERT_TRUE(read.ok()) << read.status().message();
  for (Case c : {Case{1, VertexClass::kInterior}, Case{5, VertexClass::kInterior},
                 Case{20, VertexClass::kInterior}})
    ExpectUntangles(*read, c, 29 + c.k, /*compare_improve=*/c.k == 5);
  // Pushed off curved interfaces, a vertex is put back on the quadric fitted through its patch
  // neighbours, not exactly where it was: the labels next to it keep their volume to 2.4e-3 /
  // 6.2e-3 (K = 5 / 20), not 2e-3. Bounded here at 1e-2; on the generated mesh's flat interface
  // it is 2e-3 (above).
  ExpectUntangles(*read, Case{5, VertexClass::kSurface}, 34, /*compare_improve=*/true, 1e-2);
  ExpectUntangles(*read, Case{20, VertexClass::kSurface}, 49, /*compare_improve=*/false, 1e-2);
}
}  // namespace
}  // namespace tetflow
