#include "core/mesh/file_triangles.h"

#include <algorithm>

#include "absl/container/flat_hash_map.h"
#include "core/mesh/adjacency.h"

namespace tetflow {
namespace {

struct FaceKey {
  int32_t a, b, c;
  bool operator==(const FaceKey&) const = default;
  template <typename H>
  friend H AbslHashValue(H h, const FaceKey& k) {
    return H::combine(std::move(h), k.a, k.b, k.c);
  }
};

FaceKey Key(int32_t a, int32_t b, int32_t c) {
  std::array<int32_t, 3> s = {a, b, c};
  std::sort(s.begin(), s.end());
  return {s[0], s[1], s[2]};
}

uint64_t PairKey(int32_t x, int32_t y) {
  if (x > y) std::swap(x, y);
  return (uint64_t(uint32_t(x)) << 32) | uint32_t(y);
}

}  // namespace

size_t RefreshFileTriangles(SegmentedMesh& mesh) {
  if (mesh.triangles.empty() || mesh.tets.empty()) return 0;
  auto nb = BuildTetNeighbors(mesh);
  if (!nb.ok()) return 0;  // not a conforming mesh: leave the file's triangles alone
  // Every face of the mesh, with its label pair (0 = exterior) and whether it is an interface.
  struct FaceInfo {
    uint64_t pair;
    bool interface;
    size_t order;  // tet * 4 + face of its first occurrence
  };
  absl::flat_hash_map<FaceKey, FaceInfo> faces;
  faces.reserve(mesh.tets.size() * 2 + 16);
  for (size_t t = 0; t < mesh.tets.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      const int32_t o = (*nb)[t][f];
      if (o != kNoTet && o < static_cast<int32_t>(t)) continue;
      const Tet& v = mesh.tets[t];
      const auto& fv = kTetFaces[f];
      const int32_t la = mesh.labels[t], lb = o == kNoTet ? 0 : mesh.labels[o];
      faces.emplace(Key(v[fv[0]], v[fv[1]], v[fv[2]]), FaceInfo{PairKey(la, lb), la != lb, t * 4 + f});
    }
  // File triangles still present, and each label pair's ref.
  absl::flat_hash_map<uint64_t, int32_t> pair_ref;
  absl::flat_hash_map<FaceKey, bool> kept_faces;
  std::vector<Tri> tris;
  std::vector<int32_t> refs;
  size_t dropped = 0;
  for (size_t i = 0; i < mesh.triangles.size(); ++i) {
    const Tri& tr = mesh.triangles[i];
    const FaceKey k = Key(tr[0], tr[1], tr[2]);
    auto it = faces.find(k);
    if (it == faces.end()) {
      ++dropped;
      continue;
    }
    if (it->second.interface) {
      auto [r, inserted] = pair_ref.emplace(it->second.pair, mesh.triangle_labels[i]);
      if (!inserted) r->second = std::min(r->second, mesh.triangle_labels[i]);
    }
    kept_faces[k] = true;
    tris.push_back(tr);
    refs.push_back(mesh.triangle_labels[i]);
  }
  if (dropped == 0) return 0;
  // New interface faces of label pairs that had file triangles, in tet order.
  std::vector<std::pair<size_t, FaceKey>> added;
  for (const auto& [k, info] : faces)
    if (info.interface && !kept_faces.contains(k) && pair_ref.contains(info.pair))
      added.emplace_back(info.order, k);
  std::sort(added.begin(), added.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
  for (const auto& [order, k] : added) {
    const Tet& v = mesh.tets[order / 4];
    const auto& fv = kTetFaces[order % 4];
    tris.push_back({v[fv[0]], v[fv[1]], v[fv[2]]});  // oriented outward of its first tet
    refs.push_back(pair_ref.at(faces.at(k).pair));
  }
  mesh.triangles = std::move(tris);
  mesh.triangle_labels = std::move(refs);
  return dropped;
}

}  // namespace tetflow
