// An independent check of what topological improvement promises, comparing the mesh before
// and after: no inverted tet, conforming, per-label volume, the same patches (label pairs) at
// every vertex, curve edges kept with their patches, interface triangles preserved or replaced
// by nearly coplanar ones of the same label pair. Used by the tests and the benchmark; it
// rebuilds everything from scratch and shares no code with the flips.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <utility>

#include "absl/status/statusor.h"
#include "core/interfaces/interface_structure.h"
#include "core/mesh/segmented_mesh.h"

namespace tetflow::topology {

struct InvariantReport {
  int64_t not_positive = 0;          // tets whose orientation is not certainly positive
  // Points differing (bit for bit) from the input: on an interface or the exterior boundary
  // of the input (a violation), and inside one label (allowed: composite operations move
  // interior vertices inside their stars, which changes no volume and no interface).
  int64_t vertices_changed = 0;
  int64_t interior_vertices_moved = 0;
  std::map<int32_t, double> volume_before, volume_after;  // per label
  double max_relative_volume_change = 0;
  bool same_label_pairs = true;      // the set of (lo, hi) pairs with a common face
  int64_t vertex_patch_mismatches = 0;  // vertices whose set of incident label pairs changed
  int64_t curve_edges_changed = 0;   // curve edges missing, or with other incident label pairs
  int64_t interface_triangles_before = 0, interface_triangles_after = 0;
  int64_t interface_triangles_new = 0;   // in `after` only
  // Over new interface triangles: the angle (degrees) to the closest-in-normal input
  // triangle of the same label pair sharing a vertex with it (0 when none is new).
  double max_new_triangle_angle_deg = 0;
  std::map<std::pair<int32_t, int32_t>, double> area_before, area_after;
  double max_relative_area_change = 0;

  // Empty when every hard property holds (positivity, surface vertices kept, label pairs, vertex patches,
  // curve edges, volume within `volume_tolerance`); else what failed.
  std::string Violations(double volume_tolerance) const;
};

// `curve_edges_of` gives the curve edges to check (usually the input's InterfaceStructure);
// fails when `after` is not conforming or the vertex counts differ.
absl::StatusOr<InvariantReport> CompareTopology(const SegmentedMesh& before,
                                                const SegmentedMesh& after,
                                                const InterfaceStructure& curve_edges_of);

}  // namespace tetflow::topology
