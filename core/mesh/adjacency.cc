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
  auto sorted_face = [&](size_t t, int f) {
    const Tet& tet = mesh.tets[t];
    std::array<int32_t, 3> s = {tet[kTetFaces[f][0]], tet[kTetFaces[f][1]], tet[kTetFaces[f][2]]};
    std::sort(s.begin(), s.end());
    return s;
  };
  std::vector<int64_t> offsets(nv + 1, 0);
  for (size_t t = 0; t < nt; ++t)
    for (int f = 0; f < 4; ++f) ++offsets[sorted_face(t, f)[0] + 1];
  for (size_t i = 0; i < nv; ++i) offsets[i + 1] += offsets[i];
  std::vector<FaceRecord> rec(offsets[nv]);
  {
    std::vector<int64_t> fill(offsets.begin(), offsets.end() - 1);
    for (size_t t = 0; t < nt; ++t)
      for (int f = 0; f < 4; ++f) {
        auto s = sorted_face(t, f);
        rec[fill[s[0]]++] = {s[1], s[2], static_cast<int32_t>(t * 4 + f)};
      }
  }
  TetNeighbors nb(nt, {kNoTet, kNoTet, kNoTet, kNoTet});
  // Per-bucket matching; the first error in vertex order wins, so the message is the same
  // whatever the thread count.
  int64_t first_bad_vertex = static_cast<int64_t>(nv);
#pragma omp parallel for schedule(dynamic, 4096) reduction(min : first_bad_vertex)
  for (int64_t v = 0; v < static_cast<int64_t>(nv); ++v) {
    FaceRecord* begin = rec.data() + offsets[v];
    FaceRecord* end = rec.data() + offsets[v + 1];
    std::sort(begin, end);
    for (FaceRecord* p = begin; p < end;) {
      FaceRecord* q = p + 1;
      while (q < end && q->b == p->b && q->c == p->c) ++q;
      if (q - p == 2) {
        nb[p->id / 4][p->id % 4] = (p + 1)->id / 4;
        nb[(p + 1)->id / 4][(p + 1)->id % 4] = p->id / 4;
      } else if (q - p > 2) {
        first_bad_vertex = std::min<int64_t>(first_bad_vertex, v);
      }
      p = q;
    }
  }
  if (first_bad_vertex < static_cast<int64_t>(nv)) {
    const int64_t v = first_bad_vertex;
    FaceRecord* begin = rec.data() + offsets[v];
    FaceRecord* end = rec.data() + offsets[v + 1];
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
  // Two tets on the same four vertices pair up on face 0 and agree on the opposite vertex.
  for (size_t t = 0; t < nt; ++t) {
    const int32_t s = nb[t][0];
    if (s == kNoTet || s < static_cast<int32_t>(t)) continue;
    if (LocalIndex(mesh.tets[s], mesh.tets[t][0]) >= 0) {
      if (error) *error = {FaceMatchError::kDuplicateTet, {}, {static_cast<int32_t>(t), s}};
      return absl::InvalidArgumentError(absl::StrFormat(
          "tets %d and %d have the same four vertices (duplicate tet)", t + 1, s + 1));
    }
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
