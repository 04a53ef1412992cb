#include "core/mesh/adjacency.h"

#include "core/mesh/cancellable_setup.h"

#include <algorithm>
#include <memory>

#include <omp.h>

#include "absl/strings/str_format.h"
#include "core/parallel/first_exception.h"

namespace tetflow {

VertexTets BuildVertexTets(const SegmentedMesh& mesh) {
  return *BuildVertexTets(mesh, CancelCheck());
}

absl::StatusOr<VertexTets> BuildVertexTets(const SegmentedMesh& mesh, const CancelCheck& cancelled) {
  const auto kCancelled = [] { return absl::CancelledError("cancelled while building vertex->tets"); };
  VertexTets vt;
  const int64_t nv = int64_t(mesh.points.size());
  const int64_t nt = int64_t(mesh.tets.size());
  // A counting sort by vertex over K contiguous ranges of tets, one per thread: range k counts
  // its tets per vertex, each vertex's row gives range k the slots after ranges 0..k-1, and each
  // range fills its slots in tet order. So every row is in increasing tet order, as one pass
  // would leave it, whatever K. The counts are K rows of nv (small meshes: one range).
  const int64_t K = nt < 65536 ? 1 : std::clamp<int64_t>(omp_get_max_threads(), 1, 16);
  std::vector<int64_t> slot(size_t(K * nv), 0);
  auto begin = [&](int64_t k) { return nt * k / K; };
  if (cancelled && cancelled()) return kCancelled();
#pragma omp parallel for schedule(static, 1) num_threads(int(K))
  for (int64_t k = 0; k < K; ++k) {
    int64_t* count = slot.data() + k * nv;
    for (int64_t t = begin(k); t < begin(k + 1); ++t)
      for (int32_t v : mesh.tets[t]) ++count[v];
  }
  if (cancelled && cancelled()) return kCancelled();
  vt.offsets.assign(nv + 1, 0);
  for (int64_t v = 0; v < nv; ++v) {
    int64_t at = vt.offsets[v];
    for (int64_t k = 0; k < K; ++k) {
      const int64_t c = slot[k * nv + v];
      slot[k * nv + v] = at;
      at += c;
    }
    vt.offsets[v + 1] = at;
  }
  vt.tets.resize(vt.offsets[nv]);
  if (cancelled && cancelled()) return kCancelled();
#pragma omp parallel for schedule(static, 1) num_threads(int(K))
  for (int64_t k = 0; k < K; ++k) {
    int64_t* fill = slot.data() + k * nv;
    for (int64_t t = begin(k); t < begin(k + 1); ++t)
      for (int32_t v : mesh.tets[t]) vt.tets[fill[v]++] = static_cast<int32_t>(t);
  }
  return vt;
}

namespace {

// A tet face keyed by its sorted vertices a < b < c; id = tet * 4 + local face.
struct FaceRecord {
  int32_t a, b, c;
  uint32_t id;
};

// The four faces of tet t as sorted triples, face f opposite local vertex f: the tet's vertices
// are sorted once and face f is the sorted list without vertex f.
inline void TetFaces(const Tet& v, uint32_t t, FaceRecord out[4]) {
  int32_t s[4] = {v[0], v[1], v[2], v[3]};
  int l[4] = {0, 1, 2, 3};  // local index of s[i]
  auto cswap = [&](int i, int j) {
    if (s[i] > s[j]) {
      std::swap(s[i], s[j]);
      std::swap(l[i], l[j]);
    }
  };
  cswap(0, 1), cswap(2, 3), cswap(0, 2), cswap(1, 3), cswap(1, 2);
  out[l[0]] = {s[1], s[2], s[3], t * 4 + l[0]};
  out[l[1]] = {s[0], s[2], s[3], t * 4 + l[1]};
  out[l[2]] = {s[0], s[1], s[3], t * 4 + l[2]};
  out[l[3]] = {s[0], s[1], s[2], t * 4 + l[3]};
}

// The first face (lowest a, then b, c) found with three or more tets.
struct BadFace {
  int64_t a = -1;
  int32_t b = 0, c = 0;
  std::vector<int32_t> tets;
};

}  // namespace

absl::StatusOr<TetNeighbors> BuildTetNeighbors(const SegmentedMesh& mesh, FaceMatchError* error) {
  return BuildTetNeighbors(mesh, error, CancelCheck());
}

absl::StatusOr<TetNeighbors> BuildTetNeighbors(const SegmentedMesh& mesh, FaceMatchError* error,
                                               const CancelCheck& cancelled) {
  auto stop = [&] { return cancelled && cancelled(); };
  const auto kCancelled = [] { return absl::CancelledError("cancelled while matching faces"); };
  if (stop()) return kCancelled();
  const int64_t nv = static_cast<int64_t>(mesh.points.size());
  const int64_t nt = static_cast<int64_t>(mesh.tets.size());
  if (nt >= (int64_t{1} << 30))
    return absl::InvalidArgumentError(
        absl::StrFormat("%d tets: face matching supports fewer than 2^30 tets", nt));
  // Faces are matched in buckets by their smallest vertex a. They are first distributed, in tet
  // order, into partitions of 2^shift consecutive vertices (few enough partitions that the
  // scattered writes stream), then each partition, which fits in cache, is counting-sorted by
  // a, each bucket sorted by (b, c) and equal faces paired. Only the tets are read, once per
  // pass and in order (a counting pass, then one pass per round of partitions); the result
  // does not depend on the thread count.
  int shift = 0;
  while ((nv >> shift) >= 512) ++shift;
  const int64_t nparts = (nv >> shift) + 1;
  constexpr int64_t kChunkTets = 1 << 16;
  const int64_t nchunks = std::max<int64_t>(1, (nt + kChunkTets - 1) / kChunkTets);
  // counts[k * nparts + p]: faces of chunk k in partition p; then the chunk's write position.
  std::vector<int64_t> counts(nchunks * nparts, 0);
  int64_t bad_index = nt;  // the first tet with an index out of range
#pragma omp parallel for schedule(dynamic, 1) reduction(min : bad_index)
  for (int64_t k = 0; k < nchunks; ++k) {
    int64_t* c = counts.data() + k * nparts;
    const int64_t end = std::min(nt, (k + 1) * kChunkTets);
    for (int64_t t = k * kChunkTets; t < end; ++t) {
      const Tet& v = mesh.tets[t];
      const uint32_t lo =
          static_cast<uint32_t>(std::min(std::min(v[0], v[1]), std::min(v[2], v[3])));
      const uint32_t hi =
          static_cast<uint32_t>(std::max(std::max(v[0], v[1]), std::max(v[2], v[3])));
      if (hi >= static_cast<uint64_t>(nv) || lo >= static_cast<uint64_t>(nv)) {
        bad_index = std::min(bad_index, t);
        continue;
      }
      FaceRecord f[4];
      TetFaces(v, static_cast<uint32_t>(t), f);
      for (int i = 0; i < 4; ++i) ++c[f[i].a >> shift];
    }
  }
  if (bad_index < nt)
    return absl::InvalidArgumentError(absl::StrFormat(
        "tet %d has a vertex index out of range 1..%d", bad_index + 1, nv));
  if (stop()) return kCancelled();
  // Rounds of consecutive partitions holding at most kRoundFaces faces (or one partition):
  // one round's records at a time, in one buffer reused by every round, so that the memory
  // touched stays small (fresh memory is expensive on virtual machines).
  constexpr int64_t kRoundFaces = int64_t{1} << 21;
  std::vector<int64_t> part_size(nparts, 0);
  for (int64_t k = 0; k < nchunks; ++k)
    for (int64_t p = 0; p < nparts; ++p) part_size[p] += counts[k * nparts + p];
  std::vector<int64_t> round_first = {0};  // first partition of each round, then nparts
  int64_t largest_round = 0;
  for (int64_t p = 0, total = 0; p < nparts; ++p) {
    if (p > round_first.back() && total + part_size[p] > kRoundFaces) {
      round_first.push_back(p);
      total = 0;
    }
    total += part_size[p];
    largest_round = std::max(largest_round, total);
  }
  round_first.push_back(nparts);
  // Not zero-filled: every record of a round is written by its scatter before it is read, and
  // the pages are first touched by the (parallel) scatter instead of a serial fill.
  std::unique_ptr<FaceRecord[]> rec(new FaceRecord[static_cast<size_t>(largest_round)]);
  std::vector<int64_t> part_begin(nparts + 1, 0);  // within the round's buffer
  TetNeighbors nb(nt, {kNoTet, kNoTet, kNoTet, kNoTet});
  std::vector<BadFace> bad(nparts);
  int64_t first_duplicate = nt;
  const int64_t span = int64_t{1} << shift;
  for (size_t r = 0; r + 1 < round_first.size(); ++r) {
    if (stop()) return kCancelled();
    const int64_t p0 = round_first[r], p1 = round_first[r + 1];
    // Write positions: chunk k's faces of partition p follow those of chunks < k.
    {
      int64_t pos = 0;
      for (int64_t p = p0; p < p1; ++p) {
        part_begin[p] = pos;
        for (int64_t k = 0; k < nchunks; ++k) {
          const int64_t n = counts[k * nparts + p];
          counts[k * nparts + p] = pos;
          pos += n;
        }
      }
      part_begin[p1] = pos;
    }
#pragma omp parallel for schedule(dynamic, 1)
    for (int64_t k = 0; k < nchunks; ++k) {
      int64_t* w = counts.data() + k * nparts;
      const int64_t end = std::min(nt, (k + 1) * kChunkTets);
      for (int64_t t = k * kChunkTets; t < end; ++t) {
        const Tet& v = mesh.tets[t];
        // A tet's faces have as smallest vertex its smallest or its second smallest.
        const int32_t lo01 = std::min(v[0], v[1]), hi01 = std::max(v[0], v[1]);
        const int32_t lo23 = std::min(v[2], v[3]), hi23 = std::max(v[2], v[3]);
        const int32_t s0 = std::min(lo01, lo23);
        const int32_t s1 = std::min(std::max(lo01, lo23), std::min(hi01, hi23));
        const int64_t q0 = s0 >> shift, q1 = s1 >> shift;
        if ((q0 < p0 || q0 >= p1) && (q1 < p0 || q1 >= p1)) continue;
        FaceRecord f[4];
        TetFaces(v, static_cast<uint32_t>(t), f);
        for (int i = 0; i < 4; ++i) {
          const int64_t q = f[i].a >> shift;
          if (q >= p0 && q < p1) rec[w[q]++] = f[i];
        }
      }
    }
    // The sort buffers and the bad faces' lists allocate: an exception is kept, not let out of
    // the parallel region (which would end the process), and rethrown here, as if serial.
    FirstException ex;
#pragma omp parallel
    {
      std::vector<FaceRecord> buf;
      std::vector<int64_t> start;
      ex.Run([&] { start.assign(span + 1, 0); });
#pragma omp for schedule(dynamic, 1)
      for (int64_t p = p0; p < p1; ++p) ex.Run([&] {
        const FaceRecord* in = rec.get() + part_begin[p];
        const int64_t n = part_begin[p + 1] - part_begin[p];
        if (n == 0) return;
        const int32_t base = static_cast<int32_t>(p << shift);
        // Counting sort by a (stable: ids stay increasing within a bucket).
        std::fill(start.begin(), start.end(), 0);
        for (int64_t i = 0; i < n; ++i) ++start[in[i].a - base + 1];
        for (int64_t i = 0; i < span; ++i) start[i + 1] += start[i];
        buf.resize(n);
        for (int64_t i = 0; i < n; ++i) buf[start[in[i].a - base]++] = in[i];
        // start[i] is now the end of bucket i.
        int64_t lo = 0;
        for (int64_t i = 0; i < span && lo < n; ++i) {
          const int64_t hi = start[i];
          FaceRecord* bucket = buf.data() + lo;
          const int64_t m = hi - lo;
          lo = hi;
          if (m < 2) continue;
          // Sorted by (b, c, id): ids increase within the bucket (the counting sort is stable),
          // so equal faces keep the tet order whichever sort runs. Buckets are small (a
          // vertex's faces where it is the smallest, about a dozen) except around a vertex of
          // very high valence, where insertion sort would be quadratic.
          if (m > 32) {
            std::sort(bucket, bucket + m, [](const FaceRecord& p, const FaceRecord& q) {
              if (p.b != q.b) return p.b < q.b;
              if (p.c != q.c) return p.c < q.c;
              return p.id < q.id;
            });
          } else {
            for (int64_t x = 1; x < m; ++x) {  // stable insertion sort by (b, c)
              const FaceRecord r = bucket[x];
              int64_t y = x;
              while (y > 0 && (bucket[y - 1].b > r.b ||
                               (bucket[y - 1].b == r.b && bucket[y - 1].c > r.c))) {
                bucket[y] = bucket[y - 1];
                --y;
              }
              bucket[y] = r;
            }
          }
          for (int64_t x = 0; x < m;) {
            int64_t y = x + 1;
            while (y < m && bucket[y].b == bucket[x].b && bucket[y].c == bucket[x].c) ++y;
            if (y - x == 2) {
              const uint32_t i0 = bucket[x].id, i1 = bucket[x + 1].id;
              const int32_t t = static_cast<int32_t>(i0 / 4), u = static_cast<int32_t>(i1 / 4);
              nb[t][i0 % 4] = u;
              nb[u][i1 % 4] = t;
            } else if (y - x > 2 && bad[p].a < 0) {
              BadFace& b = bad[p];
              b.a = bucket[x].a;
              b.b = bucket[x].b;
              b.c = bucket[x].c;
              for (int64_t z = x; z < y; ++z)
                b.tets.push_back(static_cast<int32_t>(bucket[z].id / 4));
            }
            x = y;
          }
        }
      });
    }
    ex.RethrowIfAny();
  }
  rec.reset();
  if (stop()) return kCancelled();
  for (const BadFace& b : bad) {
    if (b.a < 0) continue;
    const std::vector<int32_t>& tets = b.tets;
    if (error)
      *error = {FaceMatchError::kFaceSharedBy3, {static_cast<int32_t>(b.a), b.b, b.c}, tets};
    return absl::InvalidArgumentError(absl::StrFormat(
        "face (%d %d %d) is shared by %d tets (tets %d and %d and %d%s); a conforming mesh "
        "has at most two tets on a face",
        b.a + 1, b.b + 1, b.c + 1, tets.size(), tets[0] + 1, tets[1] + 1, tets[2] + 1,
        tets.size() > 3 ? " ..." : ""));
  }
  // Two tets that share two faces have the same four vertices (two faces of a tet hold all of
  // them): a duplicate tet shows as a repeated neighbour, found in order without reading the
  // tets again.
#pragma omp parallel for schedule(static) reduction(min : first_duplicate)
  for (int64_t t = 0; t < nt; ++t) {
    const auto& n = nb[t];
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j)
        if (n[i] != kNoTet && n[i] == n[j])
          first_duplicate = std::min<int64_t>(first_duplicate, std::min<int64_t>(t, n[i]));
  }
  if (first_duplicate < nt) {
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
