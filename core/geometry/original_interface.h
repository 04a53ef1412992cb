// A frozen copy of the input interface (triangles per patch, polylines per curve) and closest-point
// queries on it, so that surface vertices stay on (or near) their original patch and curve
// vertices on their original curve, however many steps run.
#pragma once

#include <cstdint>
#include <vector>

#include "core/interfaces/interface_structure.h"
#include "core/mesh/segmented_mesh.h"

namespace tetflow {

class OriginalInterface {
 public:
  OriginalInterface() = default;
  OriginalInterface(const std::vector<Vec3>& points, const InterfaceStructure& iface);

  // Closest point to `p` on the original triangles of `patch`, found by a greedy walk from the
  // triangle `*hint` (an index into the original triangles; updated). Valid for points that move
  // less than about one ring per call, which every step guarantees (moves are a fraction of h).
  Vec3 ClosestOnPatch(int32_t patch, const Vec3& p, int32_t* hint) const;
  // Whether the point ClosestOnPatch would find is within sqrt(dist2) of `p`: the same walk,
  // stopped at the first triangle within the distance (its distance only decreases). `*hint` is
  // left where the walk stopped.
  bool PatchWithin(int32_t patch, const Vec3& p, double dist2, int32_t* hint) const;
  // Closest point to `p` on the original polyline of `curve`, walking from segment `*hint`.
  Vec3 ClosestOnCurve(int32_t curve, const Vec3& p, int32_t* hint) const;

  // Initial hints for vertex v: an original triangle of its patch / a segment of its curve.
  int32_t PatchHint(int32_t v) const;
  int32_t CurveHint(int32_t v) const;

  const std::vector<Vec3>& points() const { return points_; }
  const std::vector<Tri>& triangles() const { return triangles_; }
  const std::vector<int32_t>& triangle_patch() const { return triangle_patch_; }
  // Original polyline of a curve (corner end points included; closed curves not repeated).
  const std::vector<int32_t>& curve_vertices(int32_t c) const { return curves_[c].vertices; }
  bool curve_closed(int32_t c) const { return curves_[c].closed; }
  size_t num_curves() const { return curves_.size(); }
  // Unit direction of segment `seg` of the original polyline of `curve` (zero if degenerate).
  Vec3 SegmentDirection(int32_t curve, int32_t seg) const;

 private:
  template <typename Stop>
  double WalkPatch(int32_t patch, const Vec3& p, int32_t* hint, Vec3* point, const Stop& stop) const;

  std::vector<Vec3> points_;
  std::vector<Tri> triangles_;
  std::vector<int32_t> triangle_patch_;
  std::vector<int64_t> vtri_offsets_;
  std::vector<int32_t> vtri_;
  std::vector<InterfaceStructure::Curve> curves_;
  struct TriRecord {  // a triangle's corners
    int32_t v[3];
    Vec3 p[3];
  };
  struct RingRecord {  // a candidate of a walk: a triangle and its bounding sphere, in floats
    float c[3];
    float r;
    int32_t t;
  };
  std::vector<TriRecord> tri_;
  // Per triangle s, the walk's candidates from s: the triangles of its corners' fans, in the
  // order corner by corner, fan by fan, each once, s left out; those of s's patch first (the
  // first ring_span_[s].same records), then the others, each part in that order. Each record holds
  // the candidate's bounding sphere, so that the walk reads one consecutive run of memory.
  struct RingSpan {  // where s's ring is: ring_[begin, begin + same) its patch's, then to end
    int64_t begin;
    int32_t same, size;
  };
  std::vector<RingSpan> ring_span_;  // one record per triangle: one memory access per round
  std::vector<RingRecord> ring_;
  std::vector<int32_t> vertex_curve_pos_;  // index of the vertex in its curve's list, or -1
  std::vector<int32_t> vertex_curve_;
};

// Closest point on triangle (a, b, c) to p (Ericson, Real-Time Collision Detection, 5.1.5).
Vec3 ClosestPointOnTriangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c);
// Closest point on segment [a, b] to p.
Vec3 ClosestPointOnSegment(const Vec3& p, const Vec3& a, const Vec3& b);

}  // namespace tetflow
