// The input-to-output half of the two-sided interface distance, for one vertex move. The move
// guard's triangle test (TrianglesStayClose) asks that the new triangles stay near the input
// interface; this asks the converse: that the input interface stays near the new triangles.
// Sliding a vertex along its patch or curve keeps it on the input, but where the input bends
// (a rounded box edge that is no feature curve, a kink of a curve polyline) the new chords cut
// the bend off and leave the input's vertex there behind, farther from the output than any
// output point is from the input.
#pragma once

#include <cstdint>

#include "core/geometry/move_guard.h"

namespace tetflow {

// Whether, with vertex v at p, the input interface around v is within sqrt(limit2) of v's new
// interface triangles, or no farther than it is with v where it is now (a move is not blocked by
// what it does not make worse).
// - Surface vertex: the input points tested are v's own input position and the corners of the
//   input triangle under v (its hint), against v's fan. A fan point with barycentric weight w at
//   v moves by w |p - x|: the input points near v are the ones a move can leave behind. A point
//   whose nearest point on the current fan is on the fan's rim (the link edges, which the move
//   leaves in place) is left out: a neighbouring fan covers it at least as closely.
// - Curve vertex: the vertices of the input polyline between v's two curve neighbours a and b,
//   against the chords [a, p] and [p, b]. The distance from a segment is convex along each input
//   segment, so the polyline's vertices are where it is largest: this test is exact for curves.
// Interior and fixed vertices: true.
bool InputStaysCovered(const GeomContext& ctx, int32_t v, const Vec3& p, double limit2);

}  // namespace tetflow
