#include "core/mesh/adjacency.h"

#include <algorithm>

#include "absl/strings/str_format.h"

namespace tetflow {

VertexTets BuildVertexTets(const SegmentedMesh& mesh) {
  VertexTets vt;
  const size_t nv = mesh.points.size();
  vt.offsets.assign(nv + 1, 0);
  for (const Tet& t : mesh.tets)
    for (int32_t v : t) ++vt.offsets[v + 1];
  for (size_t i = 0; i < nv; ++i) vt.offsets[i + 1] += vt.offsets[i];
  vt.tets.resize(vt.offsets[nv]);
  std::vector<int64_t> fill(vt.offsets.begin(), vt.offsets.end() - 1);
  for (size_t t = 0; t < mesh.tets.size(); ++t)
    for (int32_t v : mesh.tets[t]) vt.tets[fill[v]++] = static_cast<int32_t>(t);
  return vt;
}

namespace {
struct FaceRecord {
  int32_t b, c;  // the two larger vertices of the sorted face
  int32_t id;    // tet * 4 + local face
  bool operator<(const FaceRecord& o) const {
    if (b != o.b) return b < o.b;
    if (c != o.c) return c < o.c;
    return id < o.id;
  }
};
}  // namespace

absl::StatusOr<TetNeighbors> BuildTetNeighbors(const SegmentedMesh& mesh, FaceMatchError* error) {
  const size_t nv = mesh.points.size();
  const size_t nt = mesh.tets.size();
  // Faces are matched in buckets by their smallest vertex. A bucket's faces are generated from
  // that vertex's tets (vertex->tets rows), so no global face table is scattered in memory.
  const VertexTets vt = BuildVertexTets(mesh);
  auto bucket_faces = [&](int64_t v, std::vector<FaceRecord>& rec) {
    rec.clear();
    for (int32_t t : vt.of(static_cast<int32_t>(v))) {
      const Tet& tet = mesh.tets[t];
      for (int f = 0; f < 4; ++f) {
        int32_t a = tet[kTetFaces[f][0]], b = tet[kTetFaces[f][1]], c = tet[kTetFaces[f][2]];
        if (a > b) std::swap(a, b);
        if (b > c) std::swap(b, c);
        if (a > b) std::swap(a, b);
        if (a == v) rec.push_back({b, c, static_cast<int32_t>(t * 4 + f)});
      }
    }
    std::sort(rec.begin(), rec.end());
  };
  TetNeighbors nb(nt, {kNoTet, kNoTet, kNoTet, kNoTet});
  // The first error in vertex order wins, so the message is the same whatever the thread count.
  int64_t first_bad_vertex = static_cast<int64_t>(nv);
  int64_t first_duplicate = static_cast<int64_t>(nt);
#pragma omp parallel reduction(min : first_bad_vertex, first_duplicate)
  {
    std::vector<FaceRecord> rec;
#pragma omp for schedule(dynamic, 4096)
    for (int64_t v = 0; v < static_cast<int64_t>(nv); ++v) {
      bucket_faces(v, rec);
      const FaceRecord* begin = rec.data();
      const FaceRecord* end = rec.data() + rec.size();
      for (const FaceRecord* p = begin; p < end;) {
        const FaceRecord* q = p + 1;
        while (q < end && q->b == p->b && q->c == p->c) ++q;
        if (q - p == 2) {
          const int32_t t = p->id / 4, u = (p + 1)->id / 4;
          nb[t][p->id % 4] = u;
          nb[u][(p + 1)->id % 4] = t;
          // Two tets on one face with the same opposite vertex are the same tet twice.
          if (mesh.tets[t][p->id % 4] == mesh.tets[u][(p + 1)->id % 4])
            first_duplicate = std::min<int64_t>(first_duplicate, std::min(t, u));
        } else if (q - p > 2) {
          first_bad_vertex = std::min<int64_t>(first_bad_vertex, v);
        }
        p = q;
      }
    }
  }
  if (first_bad_vertex < static_cast<int64_t>(nv)) {
    const int64_t v = first_bad_vertex;
    std::vector<FaceRecord> rec;
    bucket_faces(v, rec);
    FaceRecord* begin = rec.data();
    FaceRecord* end = rec.data() + rec.size();
    for (FaceRecord* p = begin; p < end;) {
      FaceRecord* q = p + 1;
      while (q < end && q->b == p->b && q->c == p->c) ++q;
      if (q - p > 2) {
        std::vector<int32_t> tets;
        for (FaceRecord* r = p; r < q; ++r) tets.push_back(r->id / 4);
        if (error) *error = {FaceMatchError::kFaceSharedBy3, {static_cast<int32_t>(v), p->b, p->c}, tets};
        return absl::InvalidArgumentError(absl::StrFormat(
            "face (%d %d %d) is shared by %d tets (tets %d and %d and %d%s); a conforming mesh "
            "has at most two tets on a face",
            v + 1, p->b + 1, p->c + 1, q - p, tets[0] + 1, tets[1] + 1, tets[2] + 1,
            q - p > 3 ? " ..." : ""));
      }
      p = q;
    }
  }
  if (first_duplicate < static_cast<int64_t>(nt)) {
    const int32_t t = static_cast<int32_t>(first_duplicate);
    int32_t s2 = kNoTet;
    for (int f = 0; f < 4 && s2 == kNoTet; ++f) {
      const int32_t o = nb[t][f];
      if (o != kNoTet && LocalIndex(mesh.tets[o], mesh.tets[t][f]) >= 0) s2 = o;
    }
    if (error) *error = {FaceMatchError::kDuplicateTet, {}, {t, s2}};
    return absl::InvalidArgumentError(absl::StrFormat(
        "tets %d and %d have the same four vertices (duplicate tet)", std::min(t, s2) + 1,
        std::max(t, s2) + 1));
  }
  return nb;
}

std::vector<int32_t> TetsAroundEdge(const SegmentedMesh& mesh, const VertexTets& vt, int32_t a,
                                    int32_t b) {
  std::vector<int32_t> out;
  for (int32_t t : vt.of(a))
    if (LocalIndex(mesh.tets[t], b) >= 0) out.push_back(t);
  return out;
}

}  // namespace tetflow
