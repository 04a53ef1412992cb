// Where to put one vertex so that the worst of its tets is best (max-min, by the flip measure),
// for the composite operations (flip_and_smooth.cc): a compass search, since the measure's
// minimum over the tets is not smooth.
#pragma once

#include <cstdint>

#include "core/topology/flip_measure.h"
#include "core/topology/mutable_mesh.h"

namespace tetflow::topology {

// The tets tets[0..n-1] all contain vertex v (positions `points`, v's taken as its start).
// Searches for the position of v maximizing the minimum measure of the tets (a compass search
// led by the worst tet): from the start, steps along the gradient of the worst tet's measure,
// the outward normal of its face opposite v and the six axes, the first that raises the
// minimum taken; the step (at most 1/4 of the mean distance from v to the other vertices)
// doubled after a success and halved when no direction succeeds, down to 1e-3 of that
// distance (at most `max_iter` steps). The search gives up after 5 steps when twice their
// gain would still leave the minimum below `want` (the caller needs at least that), and after
// 15 when their gain once more would. It first runs over the tets within 0.3 of the worst at
// the start only, and again over all when one of the others ends below the minimum found. Writes the position to *pos and returns the minimum there; every tet is certainly
// positive there (CertainOrientation), else the start is kept. kRefused when a tet is not
// certainly positive at the start.
double MaxMinVertexPosition(const std::vector<Vec3>& points, int32_t v, const Tet* tets, int n,
                            FlipMeasure measure, Vec3* pos, int max_iter = 60,
                            double want = -2.0);

}  // namespace tetflow::topology
