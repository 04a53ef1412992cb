// Tangled meshes for the tests of issue 17: a jittered two-label grid, vertices pushed through
// the face opposite them, and the file order a tet-by-tet "fixing" writer leaves.
#pragma once

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "core/interfaces/interface_structure.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/example_meshes.h"
#include "core/mesh/orientation.h"
#include "core/mesh/segmented_mesh.h"
#include "core/quality/tet_quality.h"

namespace tetflow::tangle_testing {

// 6^3 cubes, label 1 for x < 3 and 2 beyond: a flat interface at x = 3, jittered a little inside
// so that the tets are not all congruent.
inline SegmentedMesh TwoLabelGrid() {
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

inline std::map<int32_t, double> Volumes(const SegmentedMesh& m) {
  std::map<int32_t, double> v;
  for (size_t t = 0; t < m.tets.size(); ++t) v[m.labels[t]] += TetVolume(m, t);
  return v;
}

// Pushes k vertices of the given class (no two in one tet) through the face opposite them in
// one of their tets: to 30 % of their distance beyond that face's plane, as a bad smoother or a
// large deformation leaves them.
// Interface vertices are taken on material interfaces only unless `exterior_too`, and only where every label around them holds at least
// `min_label_volume` (in cubed mean edge lengths): a label of a few tets (gmsh_multi_small has
// one of 0.6 h^3) changes its volume by more than 2e-3 for any vertex move of 0.01 h.
inline std::vector<int32_t> Push(SegmentedMesh& m, int k, VertexClass want, uint64_t seed,
                          double min_label_volume = 50, bool exterior_too = false) {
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
    if (want != VertexClass::kInterior && exterior && !exterior_too) continue;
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
inline void ReorderEachTetPositive(SegmentedMesh& m) {
  for (Tet& q : m.tets)
    if (Orient3d(m.points[q[0]], m.points[q[1]], m.points[q[2]], m.points[q[3]]) < 0)
      std::swap(q[2], q[3]);
}

}  // namespace tetflow::tangle_testing
