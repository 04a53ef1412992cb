// What makes a flip legal (paper §3.6: "the boundary is not destroyed and no inverted
// tetrahedron is produced"), in one place: certified positive new tets, interface and exterior
// triangles replaced only by coplanar ones, curve edges kept, per-label volume budget.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <vector>

#include "core/interfaces/interface_structure.h"
#include "core/topology/mutable_mesh.h"

namespace tetflow::topology {

inline constexpr double kRefused = -std::numeric_limits<double>::infinity();

// The measure (Liu-Joe Q, or min(Q, dihedral score): flip_measure.h) of a tet the operation
// would create, or kRefused when its orientation is not certainly positive
// (CertainOrientation: an uncertain sign counts as inverted). With `worth` (FlipContext::worth)
// the measure is exact where it is above `worth`, and kRefused where it is not: a tet whose Q
// is at most `worth` is answered without its orientation and dihedral angles (the measure is
// at most Q).
double NewTetQuality(const std::vector<Vec3>& p, const Tet& t,
                     FlipMeasure measure = FlipMeasure::kQDihedral, double worth = kRefused);

enum class Op : uint8_t {
  kNone,
  kFlip23,
  kFlip32,
  kFlip44,
  kFlip22,                 // two coplanar exterior triangles of one tet label
  kEdgeRemoval,            // interior edge, ring of >= 5 tets
  kInterfaceEdgeRemoval,   // edge on an interface between two labels (Fig. 6)
  kBoundaryEdgeRemoval,    // exterior boundary edge, ring of >= 3 tets
  kInterfaceSliverRemoval, // interface edge removal where one half is a single flat tet
  kBoundarySliverRemoval,  // a flat tet with two coplanar exterior faces deleted
  kMultiFaceRemoval,       // faces sandwiched between two vertices removed (Shewchuk)
};
const char* OpName(Op op);

// One evaluated operation: which tets go, which come, and the worst new quality.
struct Candidate {
  Op op = Op::kNone;
  double min_q = kRefused;
  int n_old = 0, n_new = 0;
  std::array<int32_t, kMaxOld> old_tets;
  std::array<Tet, kMaxNew> new_tets;
  std::array<int32_t, kMaxNew> new_labels;
  // Volume change per label (operations that move an interface or the boundary).
  int n_vol = 0;
  std::array<int32_t, 2> vol_label;
  std::array<double, 2> vol_delta;
  // Outer faces left uncovered become exterior (MutableMesh::Replace).
  bool uncovered_become_exterior = false;
};

// Cumulative per-label volume change against a budget of `relative` x the label's input
// volume. Labels are mapped to dense indices once.
class VolumeBudget {
 public:
  void Init(const MutableMesh& m, double relative);
  bool Allows(int32_t label, double delta) const;
  void Apply(int32_t label, double delta);
  double net_change(int32_t label) const;
  double budget(int32_t label) const;

 private:
  int Index(int32_t label) const;
  // The labels, sorted: a label's index is its position (a std::vector, not absl's map, whose
  // growth does not survive std::bad_alloc in absl 20220623).
  std::vector<int32_t> labels_;
  std::vector<double> budget_, net_;
};

// Shared state of one ImproveTopology call.
struct FlipContext {
  const MutableMesh* mesh = nullptr;
  const InterfaceStructure* iface = nullptr;
  double cos_coplanar = 1.0;   // cos(coplanar_angle)
  // A thin wedge may bend more (SurfaceChangeAllowed): cos(thin_wedge_angle), and the largest
  // gap between the old and the new triangles as a fraction of the wedge's mean edge length
  // (0: off).
  double cos_thin_wedge = 1.0;
  double thin_wedge_gap = 0.0;
  bool edge_removal = true;    // rings of >= 5 (interior) / >= 3 (exterior) tets
  bool multi_face_removal = true;
  bool interface_flips = true; // operations that replace interface or exterior triangles
  double surface_threshold = 1.0;  // ... and only for tets whose measure is below this
  // cos of the dihedral floor, or > 1 for none: an operation may not make the smallest dihedral
  // angle of its tets smaller than min(the old tets' smallest, the floor).
  double dihedral_floor_cos = 2;
  // Candidates whose worst new tet is at most this are of no interest (BestOperation: the bad
  // tet's measure, then the best candidate's): evaluators may refuse them or report any worst
  // at most this. Where the worst is above it, it is exact, and so is every choice an evaluator
  // makes among options above it (max and min keep "above worth" and the values there), so the
  // best candidate is the one the full evaluation picks whenever it beats the bad tet.
  double worth = kRefused;
  const VolumeBudget* budget = nullptr;
  // If given, every question asked of the budget and its answer is appended here (the sweep's
  // parallel evaluation checks at commit time that the budget would still answer the same).
  struct BudgetQuery {
    int32_t label;
    double delta;
    bool allowed;
  };
  std::vector<BudgetQuery>* budget_log = nullptr;

  bool is_curve_edge(int32_t a, int32_t b) const {
    return iface != nullptr && iface->is_curve_edge(a, b);
  }
};

// A triangle of an interface or of the exterior boundary with a vertex `side` of a tet on the
// side whose label we look from; the normal is taken pointing towards `side`.
struct SideTriangle {
  int32_t p, q, r, side;
  bool away = false;  // the normal points away from `side` instead
};

// True when every pair of the triangles' side-oriented normals makes an angle within the
// coplanar angle (and none is degenerate): the surface keeps its shape up to a thin wedge.
bool TrianglesCoplanar(const FlipContext& ctx, const SideTriangle* tris, int n);
bool TrianglesWithinAngle(const FlipContext& ctx, const SideTriangle* tris, int n, double cos_max);

// Whether an operation may replace the interface (or exterior) triangles tris[0] = (a, b, c)
// and tris[1] = (a, b, d) by tris[2] = (a, c, d) and tris[3] = (b, c, d), i.e. swap the
// diagonal of the surface quad (a, c, b, d): the surface moves across the wedge tet
// (a, b, c, d). Allowed when the four are coplanar within the coplanar angle, or when they are
// within the thin-wedge angle and the wedge is thin: the distance between the lines ab and cd
// (the largest gap between the old and the new surface, 6|V| / |ab x cd|) is at most
// thin_wedge_gap x the wedge's mean edge length. The second case is what removes a flat tet
// lying with two faces on a gently bent interface (a kink of 10-15 degrees at ab), which no
// coplanar-only rule can touch, while the interface moves by a small fraction of h.
bool SurfaceChangeAllowed(const FlipContext& ctx, const SideTriangle* tris);

// The same replacement for a sliver (a single tet between the old pair) that unbends the
// surface: the old two triangles bend by more than the thin-wedge angle, the new two are within
// it of each other, and the wedge is thin: the distance between the lines ab and cd is at most
// thin_wedge_gap x its mean edge length, or kFoldGapFactor times that when the old pair folds
// back over itself (side-oriented normals more than 90 degrees apart: the label is a thin blade
// at ab, its two surface triangles there nearly on top of each other; the geometric steps'
// surface slides can leave such a fold out of a flat sliver). The surface moves by at most that
// gap and comes out less bent. Off when thin_wedge_gap is 0.
inline constexpr double kFoldGapFactor = 2.0;
bool SliverUnbendAllowed(const FlipContext& ctx, const SideTriangle* tris);

// Per-label volume change of the candidate, checked against the budget. Sets c->n_vol and
// the deltas; returns false when the budget refuses it.
bool CheckVolumeBudget(const FlipContext& ctx, Candidate* c);

}  // namespace tetflow::topology
