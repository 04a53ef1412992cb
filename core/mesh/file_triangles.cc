#include "core/mesh/file_triangles.h"

#include <algorithm>
#include <tuple>
#include <vector>

#include "core/mesh/adjacency.h"

namespace tetflow {
namespace {

struct FaceKey {
  int32_t a, b, c;
  bool operator==(const FaceKey&) const = default;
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
  // Every face of the mesh, with its label pair (0 = exterior) and whether it is an interface,
  // sorted by vertices for binary search. Sorted vectors, not a hash map: a failed allocation
  // leaves a std::vector as it was (absl 20220623's flat_hash_map does not survive a throwing
  // growth), so std::bad_alloc fails the job alone.
  struct Face {
    FaceKey key;
    uint64_t pair;
    size_t order;  // tet * 4 + face of its first occurrence
    bool interface;
    bool kept = false;  // a file triangle is this face
  };
  std::vector<Face> faces;
  faces.reserve(mesh.tets.size() * 2 + 16);
  for (size_t t = 0; t < mesh.tets.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      const int32_t o = (*nb)[t][f];
      if (o != kNoTet && o < static_cast<int32_t>(t)) continue;
      const Tet& v = mesh.tets[t];
      const auto& fv = kTetFaces[f];
      const int32_t la = mesh.labels[t], lb = o == kNoTet ? 0 : mesh.labels[o];
      faces.push_back({Key(v[fv[0]], v[fv[1]], v[fv[2]]), PairKey(la, lb), t * 4 + f, la != lb});
    }
  // By key, then order: the first occurrence of a key is kept.
  std::sort(faces.begin(), faces.end(), [](const Face& x, const Face& y) {
    return std::tie(x.key.a, x.key.b, x.key.c, x.order) < std::tie(y.key.a, y.key.b, y.key.c, y.order);
  });
  faces.erase(std::unique(faces.begin(), faces.end(), [](const Face& x, const Face& y) { return x.key == y.key; }),
              faces.end());
  auto find = [&](const FaceKey& k) -> Face* {
    auto it = std::lower_bound(faces.begin(), faces.end(), k, [](const Face& f, const FaceKey& key) {
      return std::tie(f.key.a, f.key.b, f.key.c) < std::tie(key.a, key.b, key.c);
    });
    return it != faces.end() && it->key == k ? &*it : nullptr;
  };
  // File triangles still present, and each label pair's ref (the smallest of its triangles').
  std::vector<std::pair<uint64_t, int32_t>> pair_ref;
  std::vector<Tri> tris;
  std::vector<int32_t> refs;
  size_t dropped = 0;
  for (size_t i = 0; i < mesh.triangles.size(); ++i) {
    const Tri& tr = mesh.triangles[i];
    Face* f = find(Key(tr[0], tr[1], tr[2]));
    if (f == nullptr) {
      ++dropped;
      continue;
    }
    if (f->interface) pair_ref.emplace_back(f->pair, mesh.triangle_labels[i]);
    f->kept = true;
    tris.push_back(tr);
    refs.push_back(mesh.triangle_labels[i]);
  }
  if (dropped == 0) return 0;
  std::sort(pair_ref.begin(), pair_ref.end());
  pair_ref.erase(std::unique(pair_ref.begin(), pair_ref.end(),
                             [](const auto& x, const auto& y) { return x.first == y.first; }),
                 pair_ref.end());
  auto ref_of = [&](uint64_t pair) -> const int32_t* {
    auto it = std::lower_bound(pair_ref.begin(), pair_ref.end(), pair,
                               [](const auto& e, uint64_t p) { return e.first < p; });
    return it != pair_ref.end() && it->first == pair ? &it->second : nullptr;
  };
  // New interface faces of label pairs that had file triangles, in tet order.
  std::vector<std::pair<size_t, int32_t>> added;  // (order, ref)
  for (const Face& f : faces)
    if (f.interface && !f.kept)
      if (const int32_t* r = ref_of(f.pair)) added.emplace_back(f.order, *r);
  std::sort(added.begin(), added.end());
  for (const auto& [order, ref] : added) {
    const Tet& v = mesh.tets[order / 4];
    const auto& fv = kTetFaces[order % 4];
    tris.push_back({v[fv[0]], v[fv[1]], v[fv[2]]});  // oriented outward of its first tet
    refs.push_back(ref);
  }
  mesh.triangles = std::move(tris);
  mesh.triangle_labels = std::move(refs);
  return dropped;
}

}  // namespace tetflow
