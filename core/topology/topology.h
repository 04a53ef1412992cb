// Topological improvement (paper §3.6): flips 2-3, 3-2, 4-4, 2-2 and edge removal, on interior
// edges and on interfaces (Fig. 6), driven by Algorithm 1. The vertex count never changes.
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

namespace tetflow {

struct TopologyOptions {
  double quality_threshold = 0.4;  // epsilon of Algorithm 1, on the measure below
  double dihedral_floor_cos = 2;   // FlipContext::dihedral_floor_cos (> 1: no floor)
  // Candidates are ranked, and tets picked, by min(Liu-Joe Q, dihedral score) (flip_measure.h:
  // what the targets judge, a 12 deg and a 160 deg dihedral both score 0.22) instead of by Q
  // alone (the paper's Algorithm 1, false).
  bool dihedral_measure = true;
  int passes = 4;                  // sweeps of Algorithm 1
  bool worst_first = false;        // visit a pass's bad tets by increasing measure, not by slot
  // Interface / exterior triangles are replaced only when all four (old and new) are within this
  // angle of each other. 3 degrees, measured with topology_bench on poly52_small: 1 deg allows
  // 16 interface operations (label volume drift 6.6e-5), 3 deg 55 (1.9e-4), 5 deg 74 (3.7e-4),
  // for the same Q < 0.2 count (63-66): 3 keeps the drift at a fifth of the 0.1 % budget.
  double coplanar_angle_deg = 3.0;
  // Surface quads bent by more than the coplanar angle may still swap their diagonal when the
  // wedge between the old and new triangles is thin (legality.h SurfaceChangeAllowed): within
  // this angle, and the surface moving by at most thin_wedge_gap x the local edge length
  // (0: off, coplanar only). 40 deg / 0.12, measured with the full pipeline: against 30 / 0.1,
  // poly52_small 12.19..160.02 deg -> 12.18..158.58 (interface Hausdorff 0.302 -> 0.300 h),
  // poly52_medium >160 deg 5 -> 1 and Q<0.2 4 -> 2, gmsh_multi_small 9.71 -> 10.44 deg min;
  // tetgen_regions_small unchanged. Feature edges above the 45 deg feature angle are curves and
  // never flipped whatever this says.
  double thin_wedge_angle_deg = 40.0;
  double thin_wedge_gap = 0.12;
  bool multi_face_removal = true;  // Shewchuk's multi-face removal (inverse of edge removal)
  bool edge_removal = true;        // rings of >= 5 tets (interior) / >= 3 (exterior boundary)
  bool interface_flips = true;     // operations that replace interface or exterior triangles:
                                   // interface edge removal (Fig. 6), 2-2, boundary edge removal
  // Interface and boundary operations (which spend the volume budget) are tried only for tets
  // whose measure is below this (<= quality_threshold).
  double surface_threshold = 0.3;
  // Composite operations (flip_and_smooth.h): for a tet below this measure that no single
  // operation improves, an operation followed by moving one interior vertex of its new tets to
  // its max-min position (0: off; interior vertices then never move). Tried once the single
  // operations' passes are over. 0.22, the tets the targets judge (Q 0.2; a 12 or 160 deg
  // dihedral scores 0.2205), measured with the full pipeline on tetgen_regions_small: off
  // 11.26..153.57 deg, Qmin 0.175, 6 tets Q<0.2, 3.0 s user; 0.22 13.17..148.34, 0.226, 0,
  // 3.9 s; 0.3 13.54..156.09, 0.232, 0, 10.6 s (the cost is the vertex placements tried).
  double flip_and_smooth_threshold = 0.22;
  double max_volume_change = 1e-3; // per label, relative to its input volume: budget for the net
                                   // volume moved by interface / boundary flips (thin wedges)
  int threads = 0;                 // 0 = all; the result does not depend on it (sequential)
  // SweepOptions::reuse_evaluations (false: the reference the parallel evaluation must match).
  bool reuse_evaluations = true;
};

struct TopologyReport {
  // Operations done: "flip23", "flip32", "flip44", "flip22", "edge_removal",
  // "interface_edge_removal", "boundary_edge_removal", "interface_sliver_removal" (a flat tet
  // between two coplanar interface triangles given to the other label), "boundary_sliver_removal"
  // (a flat tet with two coplanar exterior faces deleted), "multi_face_removal"; "<op>+smooth" (composite: the operation, then one interior vertex
  // moved); "attempts" (bad tets examined),
  // "skipped" (bad tets not re-examined: nothing changed at their vertices since they were
  // examined in vain), "passes" (sweeps run), "evaluations_reused" / "evaluations_redone" and
  // "composites_reused" / "composites_redone" (made in parallel and used at commit, or made
  // again there), "smooth_trials" (composite vertex placements computed), "tets_before",
  // "tets_after"; "ms_build", "ms_sweeps",
  // "ms_compact": milliseconds spent building the adjacency, in the sweeps, writing back;
  // "ms_evaluate", "ms_commit": of the sweeps, in the parallel evaluation and in the commits
  // (one thread: the part that does not scale).
  std::map<std::string, int64_t> counters;
  // Net volume change per label (new - input), from the operations that moved an interface.
  std::map<int32_t, double> volume_change;
  // Per vertex, 1 when its star changed (an operation's cavity had it, or it moved).
  std::vector<char> touched_vertices;
};

// Improves `mesh` in place: tets are replaced, labels kept per region, the vertex count
// untouched and every position but those of interior vertices moved by composite operations
// (flip_and_smooth_threshold; moving an interior vertex inside its star changes no volume and
// no interface), no tet inverted, no curve or corner edge flipped, interface triangles replaced
// only by coplanar ones of the same patch. `iface` is the structure of `mesh` on entry (its
// triangle lists go stale on return; vertex classes and curves stay valid).
// `cancelled` is polled at least once a second. `neighbors_out`, if given, receives the face
// adjacency of the returned tets (BuildTetNeighbors' result, without rebuilding it), also
// when cancelled. `neighbors_in`, if given, is the face adjacency of `mesh` on entry
// (BuildTetNeighbors' result; it may be the same object as neighbors_out): not built again.
absl::StatusOr<TopologyReport> ImproveTopology(SegmentedMesh& mesh,
                                               const InterfaceStructure& iface,
                                               const TopologyOptions& options,
                                               const std::function<bool()>& cancelled = nullptr,
                                               TetNeighbors* neighbors_out = nullptr,
                                               const TetNeighbors* neighbors_in = nullptr);

}  // namespace tetflow
