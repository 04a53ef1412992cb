// A checker for the tests that shares no code with the engine: its own signed volumes, Liu-Joe Q,
// dihedral angles, face table, label pairs and interface distance, computed from the mesh's arrays
// only (nothing from core/quality, core/mesh/adjacency, core/interfaces or core/geometry). The
// engine tests judge Improve() with it, so a bug in the engine's statistics cannot hide a bug in
// the engine.
#pragma once

#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <utility>

#include "core/mesh/segmented_mesh.h"

namespace tetflow::testing {

struct IndependentReport {
  int64_t bad_indices = 0;      // tets naming a vertex outside [0, #points) or one vertex twice
  int64_t bad_labels = 0;       // labels < 1
  int64_t inverted = 0;         // signed volume <= 0 (det(b-a, c-a, d-a) / 6 in file order)
  int64_t faces_over_two = 0;   // faces shared by more than two tets
  // Interior faces whose two tets lie on the same side of the face's plane (or one of them on
  // it): a fold or overlap. Zero with `inverted` zero means every interior face's two tets are on
  // opposite sides: the mesh is conforming there.
  int64_t folded_faces = 0;
  std::map<int32_t, double> label_volume;      // signed
  std::set<std::pair<int32_t, int32_t>> patches;  // (lo, hi) with a common face; 0 = exterior
  double q_min = 0;             // Liu-Joe Q = 8 3^(5/2) V / (sum of squared edges)^(3/2)
  int64_t q_below_0_2 = 0;
  double dihedral_min = 0, dihedral_max = 0;   // degrees
  double mean_edge = 0;         // over unique edges
};

IndependentReport CheckIndependently(const SegmentedMesh& mesh);

// One line with every figure, for failure messages and for the test log.
std::string ToString(const IndependentReport& r);

// Largest, over the patches (label pairs, exterior included) of `ref`, of the symmetric sampled
// Hausdorff distance between the patch's triangles in `ref` and in `out`, divided by h. Samples:
// every triangle's vertices, edge midpoints and centroid, in both directions; each sample's exact
// distance to the nearest triangle of the same patch on the other side. Distances above
// `search_radius` * h are reported as that value (the grid search stops there); a patch that
// exists on one side only counts as `search_radius`. `worst_patch` gets "lo/hi" of the worst.
double InterfaceDistanceOverH(const SegmentedMesh& ref, const SegmentedMesh& out, double h,
                              double search_radius = 2.0, std::string* worst_patch = nullptr);
// One-sided and vertex-based: the largest distance of an interface vertex of `out` from its
// patch's triangles in `ref`, over h (the engine's max_interface_distance is stated for this kind
// of measure on staircase input, where fairing cuts the steps' corners by design).
double InterfaceVertexDistanceOverH(const SegmentedMesh& ref, const SegmentedMesh& out, double h,
                                    double search_radius = 2.0, std::string* worst_patch = nullptr);

// Distance from p to the triangle (a, b, c) (closest point by Voronoi regions of the triangle).
double PointTriangleDistance(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c);

}  // namespace tetflow::testing
