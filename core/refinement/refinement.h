// Aggressive mode's topological step (in the spirit of Klingner & Shewchuk's Stellar): for every
// tet below the aggressive targets, worst first, the best of the flips (core/topology), vertex
// insertion (edge and face splits, interior and on interfaces) and vertex removal (edge
// contraction, interior, within a patch, along a curve), applied when it raises the worst tet
// where it acts (hill climbing). The bad tets are evaluated in batches, side by side, against
// the mesh as it is at the batch's start; the operations are then applied one at a time in the
// serial order, each only if the tets it replaces are still there unchanged (else the tet is
// evaluated again), so the result does not depend on the thread count. Vertex numbering: surviving vertices keep their order (input
// vertices first, in input order), new vertices come after them in the order they were made.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/interfaces/interface_structure.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/segmented_mesh.h"
#include "core/refinement/vertex_operation.h"
#include "core/topology/topology.h"

namespace tetflow {

// What each vertex is with respect to the input interface: its class (as in the input; a
// vertex made on a patch is a surface vertex of it, on a curve a curve vertex), and for surface
// and curve vertices the input patch or curve it belongs to and a closest-point hint there
// (OriginalInterface's numbering). Renumbered with the vertices.
struct VertexRecords {
  std::vector<VertexClass> cls;
  std::vector<int32_t> patch, curve, hint;
  void PushCopyOf(int32_t parent, VertexClass c) {
    cls.push_back(c);
    patch.push_back(parent >= 0 ? patch[parent] : -1);
    curve.push_back(parent >= 0 ? curve[parent] : -1);
    hint.push_back(parent >= 0 ? hint[parent] : -1);
  }
};

struct RefineOptions {
  // Tets whose targets measure (topology::TargetsMeasure: 1 where Q >= 0.3 and the dihedral
  // angles are within 25..140 deg) is below this are worked on.
  double quality_threshold = 1.2;
  // Insertion (which spends the growth budget) only for tets below this (1: those that miss a
  // target); flips and contractions for every tet below quality_threshold.
  double insertion_threshold = 1.0;
  int passes = 3;
  int64_t max_vertices = 0;  // insertion stops at this many vertices in use
  bool insertion = true;
  bool cavity_insertion = true;      // also insertion into grown cavities (Stellar)
  bool contraction = true;
  bool interface_operations = true;  // insert and contract on interfaces and the boundary too
  // After the passes, wedge division (refinement::EvalWedgeDivision) for each tet still over
  // 140 deg or under Q 0.3, worst first.
  bool wedge_division = true;
  // The input curve between two corners, for splits of the curve edges joining them (null:
  // those are refused).
  refinement::CurveBetweenCorners curve_between;
  // The input patches, for wedge division's placement of a new surface vertex on the input patch
  // off its split edge (null: on the edge). RefineMesh answers of_vertex from the records.
  refinement::InputPatches patches;
  TopologyOptions flips;             // the flips' legality settings and the volume budget
  // Threads that evaluate bad tets side by side (0: OpenMP's default). The result does not
  // depend on it (RefineMesh).
  int threads = 0;
};

struct RefineReport {
  std::map<std::string, int64_t> counters;  // per operation, "passes", "vertices_before/after"
};

// Whether `point` lies near the input patch (surface vertex v) or curve (curve vertex v) that
// records give v, within the interface bound.
using NearInputPatch = std::function<bool(int32_t v, const Vec3& point)>;

// The smallest material wedge of `mesh` in degrees: over every edge and every label around it, the
// sum of that label's dihedral angles at the edge, where under 180 (180 when there is none). Only
// edges where some tet's angle is under `below` deg are walked (every angle of a wedge under it
// is under it), so the answer is exact where it is under `below`.
double SmallestMaterialWedge(const SegmentedMesh& mesh, const TetNeighbors& neighbors, double below);

// Runs the step on `mesh` in place. `iface` gives the current vertex classes and curve edges
// (its triangle lists are not used; on return the classes and curve edges are those of the
// renumbered vertices, the rest stale); `records` are renumbered and extended alike.
// `neighbors_out`, if given, receives the face adjacency of the tets written back. `cancelled`
// is polled every few bad tets; on cancellation the mesh written back is valid.
absl::StatusOr<RefineReport> RefineMesh(SegmentedMesh& mesh, InterfaceStructure& iface,
                                        VertexRecords& records, const NearInputPatch& near_input,
                                        const RefineOptions& options,
                                        const std::function<bool()>& cancelled,
                                        TetNeighbors* neighbors_out = nullptr);

}  // namespace tetflow
