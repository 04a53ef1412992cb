// The per-step figures of the interface triangles (surface-only meshes report them instead of
// tet statistics): their quality and their angles.
#pragma once

#include <cstdint>
#include <vector>

#include "core/mesh/segmented_mesh.h"

namespace tetflow {

struct TriangleFigureSet {
  double q_min = 0, q_avg = 0;            // TriangleQuality, 4 sqrt(3) A / sum e^2
  double angle_min = 0, angle_max = 0;    // degrees
  std::vector<int64_t> angle_histogram;   // 180 one-degree bins
};

// The figures of `tris` over `points`. The triangles are measured in parallel; q_avg is summed by
// one thread in triangle order, so every figure is the same whatever the thread count (and the
// same as a serial loop's).
TriangleFigureSet MeasureTriangleFigures(const std::vector<Vec3>& points, const std::vector<Tri>& tris);

}  // namespace tetflow
