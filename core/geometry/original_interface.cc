#include "core/geometry/original_interface.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace tetflow {

Vec3 ClosestPointOnTriangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + ab * (d1 / (d1 - d3));
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + ac * (d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
  const double denom = va + vb + vc;
  if (!(std::abs(denom) > 0)) return a;
  const double v = vb / denom, w = vc / denom;
  return a + ab * v + ac * w;
}

Vec3 ClosestPointOnSegment(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double l2 = ab.squaredNorm();
  if (!(l2 > 0)) return a;
  const double t = std::clamp((p - a).dot(ab) / l2, 0.0, 1.0);
  return a + ab * t;
}

OriginalInterface::OriginalInterface(const std::vector<Vec3>& points, const InterfaceStructure& iface)
    : points_(points), triangles_(iface.triangles), triangle_patch_(iface.triangle_patch),
      curves_(iface.curves), vertex_curve_(iface.vertex_curve) {
  const size_t n = points.size();
  vtri_offsets_.assign(n + 1, 0);
  for (const Tri& t : triangles_)
    for (int32_t v : t) ++vtri_offsets_[v + 1];
  for (size_t v = 0; v < n; ++v) vtri_offsets_[v + 1] += vtri_offsets_[v];
  vtri_.resize(vtri_offsets_[n]);
  std::vector<int64_t> fill(vtri_offsets_.begin(), vtri_offsets_.end() - 1);
  for (int32_t t = 0; t < int32_t(triangles_.size()); ++t)
    for (int32_t v : triangles_[t]) vtri_[fill[v]++] = t;
  // The walk's data laid out for it (its cost is memory latency): per triangle, its corners'
  // indices and positions in one record, and its ring of candidates (original_interface.h), so
  // that the walk neither filters by patch nor looks for repeats in its first round.
  // A candidate's bounding sphere: centroid and largest corner distance, padded by 1e-9 of the
  // coordinates' magnitude so that a skipped triangle is farther than the best by more than any
  // rounding of the distances compared; stored in floats with the radius rounded up past the
  // centre's rounding, so the float sphere holds the double one (it skips no more).
  // (The loops fill independent records: in parallel.)
  const int64_t ntri = int64_t(triangles_.size());
  tri_.resize(ntri);
  std::vector<RingRecord> sphere(ntri);
#pragma omp parallel for schedule(static) if (ntri > 16384)
  for (int64_t t = 0; t < ntri; ++t) {
    const Tri& tr = triangles_[t];
    for (int k = 0; k < 3; ++k) tri_[t].v[k] = tr[k], tri_[t].p[k] = points_[tr[k]];
    const Vec3 c = (points_[tr[0]] + points_[tr[1]] + points_[tr[2]]) / 3.0;
    double r = 0;
    for (int32_t u : tr) r = std::max(r, (points_[u] - c).norm());
    r += 1e-9 * (c.lpNorm<Eigen::Infinity>() + r);
    RingRecord& s = sphere[t];
    for (int k = 0; k < 3; ++k) s.c[k] = float(c[k]);
    const Vec3 moved(double(s.c[0]) - c[0], double(s.c[1]) - c[1], double(s.c[2]) - c[2]);
    s.r = std::nextafter(float((r + moved.norm()) * (1 + 1e-6)), std::numeric_limits<float>::infinity());
    s.t = int32_t(t);
  }
  // The ring of s, written to `out` (room for the three fans); returns its size and sets *same
  // to the count of s's patch.
  auto ring_of = [&](int64_t s, RingRecord* out, int32_t* same) {
    int n = 0;
    for (int pass = 0; pass < 2; ++pass) {
      for (int32_t corner : triangles_[s])
        for (int64_t k = vtri_offsets_[corner]; k < vtri_offsets_[corner + 1]; ++k) {
          const int32_t t = vtri_[k];
          if (t == s || (triangle_patch_[t] == triangle_patch_[s]) != (pass == 0)) continue;
          bool repeat = false;
          for (int j = 0; j < n && !repeat; ++j) repeat = out[j].t == t;
          if (!repeat) out[n++] = sphere[t];
        }
      if (pass == 0) *same = n;
    }
    return n;
  };
  auto fans_size = [&](int64_t s) {
    int64_t m = 0;
    for (int32_t corner : triangles_[s]) m += vtri_offsets_[corner + 1] - vtri_offsets_[corner];
    return m;
  };
  ring_span_.resize(ntri);
#pragma omp parallel if (ntri > 16384)
  {
    std::vector<RingRecord> buf;
#pragma omp for schedule(static)
    for (int64_t s = 0; s < ntri; ++s) {
      buf.resize(fans_size(s));
      ring_span_[s].size = ring_of(s, buf.data(), &ring_span_[s].same);
    }
  }
  int64_t total = 0;
  for (RingSpan& r : ring_span_) r.begin = total, total += r.size;
  ring_.resize(total);
#pragma omp parallel for schedule(static) if (ntri > 16384)
  for (int64_t s = 0; s < ntri; ++s) {
    int32_t same;
    ring_of(s, ring_.data() + ring_span_[s].begin, &same);
  }
  vertex_curve_pos_.assign(n, -1);
  for (const auto& c : curves_)
    for (size_t k = 0; k < c.vertices.size(); ++k)
      if (vertex_curve_pos_[c.vertices[k]] < 0) vertex_curve_pos_[c.vertices[k]] = int32_t(k);
}

int32_t OriginalInterface::PatchHint(int32_t v) const {
  return vtri_offsets_[v] < vtri_offsets_[v + 1] ? vtri_[vtri_offsets_[v]] : -1;
}

int32_t OriginalInterface::CurveHint(int32_t v) const {
  const int32_t c = vertex_curve_[v];
  if (c < 0) return -1;
  const int32_t pos = vertex_curve_pos_[v];
  // Segment k joins vertices k and k+1 (for closed curves, the last joins back to 0).
  return std::max(0, pos - 1);
}

// The greedy walk of ClosestOnPatch. `stop(best_d)` is asked after every improvement (and for
// the start): the walk's distance only decreases, so a caller that needs only "closer than r"
// may stop at the first triangle within r. Returns the squared distance of the result.
template <typename Stop>
double OriginalInterface::WalkPatch(int32_t patch, const Vec3& p, int32_t* hint, Vec3* point,
                                    const Stop& stop) const {
  int32_t best = *hint;
  // The start's ring is read next unless the start alone answers: fetched while it is measured.
  const RingSpan& r0 = ring_span_[best];
  __builtin_prefetch(ring_.data() + r0.begin);
  const TriRecord& t0 = tri_[best];
  Vec3 best_point = ClosestPointOnTriangle(p, t0.p[0], t0.p[1], t0.p[2]);
  double best_d = (best_point - p).squaredNorm();
  if (stop(best_d)) {
    *point = best_point;
    return best_d;
  }
  // Triangles already measured in this walk (the rings of neighbouring triangles overlap): a
  // repeat would give the same distance, so skipping it does not change the result. The first
  // round's ring has no repeats; it is only recorded for the later rounds.
  constexpr int kSeen = 96;
  int32_t seen[kSeen];
  int nseen = 0;
  seen[nseen++] = best;
  double best_r = std::sqrt(best_d);
  for (int round = 0; round < 16; ++round) {
    const int32_t start = best;
    // A start of another patch (a hint from elsewhere) takes its whole ring, filtered.
    const bool own = triangle_patch_[start] == patch;
    const RingSpan& span = ring_span_[start];
    const int64_t k0 = span.begin;
    const int64_t k1 = k0 + (own ? span.same : span.size);
    for (int64_t k = k0; k < k1; ++k) {
      const RingRecord& f = ring_[k];
      const int32_t t = f.t;
      if (!own && triangle_patch_[t] != patch) continue;
      if (round > 0) {
        bool done = false;
        for (int j = 0; j < nseen && !done; ++j) done = seen[j] == t;
        if (done) continue;
      }
      if (nseen < kSeen) seen[nseen++] = t;
      // A triangle whose bounding sphere is farther than the best cannot be as close (best_d
      // only decreases: it stays skipped).
      const double dx = p.x() - double(f.c[0]), dy = p.y() - double(f.c[1]), dz = p.z() - double(f.c[2]);
      const double reach = double(f.r) + best_r;
      if (dx * dx + dy * dy + dz * dz > reach * reach) continue;
      const TriRecord& tr = tri_[t];
      const Vec3 q = ClosestPointOnTriangle(p, tr.p[0], tr.p[1], tr.p[2]);
      const double d = (q - p).squaredNorm();
      if (d < best_d || (d == best_d && t < best)) {
        best_d = d, best = t, best_point = q, best_r = std::sqrt(d);
        if (stop(best_d)) {
          *hint = best;
          *point = best_point;
          return best_d;
        }
      }
    }
    if (best == start) break;
  }
  *hint = best;
  *point = best_point;
  return best_d;
}

Vec3 OriginalInterface::ClosestOnPatch(int32_t patch, const Vec3& p, int32_t* hint) const {
  if (*hint < 0) return p;
  Vec3 q;
  WalkPatch(patch, p, hint, &q, [](double) { return false; });
  return q;
}

bool OriginalInterface::PatchWithin(int32_t patch, const Vec3& p, double dist2, int32_t* hint) const {
  if (*hint < 0) return true;  // ClosestOnPatch answers p itself
  Vec3 q;
  return WalkPatch(patch, p, hint, &q, [dist2](double d) { return d <= dist2; }) <= dist2;
}

Vec3 OriginalInterface::SegmentDirection(int32_t curve, int32_t seg) const {
  const auto& c = curves_[curve];
  const int32_t nv = int32_t(c.vertices.size());
  if (nv < 2 || seg < 0) return Vec3::Zero();
  const Vec3 d = points_[c.vertices[(seg + 1) % nv]] - points_[c.vertices[seg % nv]];
  const double l = d.norm();
  return l > 0 ? Vec3(d / l) : Vec3::Zero();
}

Vec3 OriginalInterface::ClosestOnCurve(int32_t curve, const Vec3& p, int32_t* hint) const {
  const auto& c = curves_[curve];
  const int32_t nv = int32_t(c.vertices.size());
  const int32_t nseg = c.closed ? nv : nv - 1;
  if (nseg <= 0) return p;
  auto seg_point = [&](int32_t s) {
    const Vec3& a = points_[c.vertices[s]];
    const Vec3& b = points_[c.vertices[(s + 1) % nv]];
    return ClosestPointOnSegment(p, a, b);
  };
  int32_t best = std::clamp(*hint, 0, nseg - 1);
  Vec3 best_point = seg_point(best);
  double best_d = (best_point - p).squaredNorm();
  for (int round = 0; round < 64; ++round) {
    const int32_t start = best;
    for (int32_t ds : {-1, 1}) {
      int32_t s = start + ds;
      if (c.closed) s = (s + nseg) % nseg;
      if (s < 0 || s >= nseg) continue;
      const Vec3 q = seg_point(s);
      const double d = (q - p).squaredNorm();
      if (d < best_d) best_d = d, best = s, best_point = q;
    }
    if (best == start) break;
  }
  *hint = best;
  return best_point;
}

}  // namespace tetflow
