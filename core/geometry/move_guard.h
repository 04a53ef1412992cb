// The state shared by the geometric steps and "move without inverting" (paper Remark 1): every
// vertex move goes through TryMove, which keeps the vertex in its class (projection onto or
// distance bound to the original interface) and accepts a position only when no incident tet is
// inverted (CertainOrientation) and the worst incident quality stays above a floor or above its
// previous value. Moves are applied colour by colour (no two vertices of one colour share a tet),
// in parallel within a colour: the result does not depend on the thread count.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "core/geometry/original_interface.h"
#include "core/interfaces/interface_structure.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/segmented_mesh.h"

namespace tetflow {

// How a candidate position is constrained to the vertex's class.
enum class Constraint {
  kProject,  // surface/curve vertices are projected onto the original patch/curve
  kBound,    // they may leave it, up to max_distance (fairing steps)
  // Projected, then made exactly volume-neutral: the displacement is projected on the null space
  // of the gradients of the volumes of every label around the vertex (a tet's volume is affine
  // in one vertex, so this keeps every label's volume to round-off); refused when that takes the
  // vertex farther than max_distance from the original interface.
  kProjectKeepVolume,
};

// How the worst incident quality may change.
enum class Acceptance {
  kFloor,    // new worst Q >= min(old worst Q, q_floor): moves made for smoothness
  kImprove,  // new worst Q > old worst Q: moves made for quality
  kRelaxed,  // new worst Q >= 0.9 min(old worst Q, q_floor): tiny volume-correction moves
};

struct GeomContext {
  SegmentedMesh* mesh = nullptr;
  bool surface_only = false;
  InterfaceStructure iface;   // current interface (triangles) with the effective vertex classes
  OriginalInterface original;
  VertexTets vt;                         // vertex -> tets (tet meshes)
  std::vector<int64_t> vtri_offsets;     // vertex -> current interface triangles
  std::vector<int32_t> vtri;
  std::vector<Vec3> original_tri_normal; // surface mode: input normal of each triangle
  std::vector<int32_t> hint;             // per vertex: original triangle or curve segment
  std::vector<int32_t> orig_patch;       // per vertex: its patch in `original` (surface), or -1
  std::vector<int32_t> orig_curve;       // per vertex: its curve in `original` (curve), or -1
  std::vector<std::vector<int32_t>> colours;  // independent sets of movable vertices, fixed order
  double h = 1;             // input mean edge length
  double max_distance = 0;  // options.max_interface_distance * h
  double q_floor = 0.1;
  // Cosine of the dihedral floor, or > 1 for none: no move makes the smallest dihedral angle
  // around the vertex smaller than min(what it was, acos(dihedral_floor_cos)).
  double dihedral_floor_cos = 2;
  int threads = 1;
  std::function<bool()> cancelled;  // polled between colours (at least once a second)
  // What the last InteriorSmoothing call left: its options' key, the positions at its end and
  // which vertices it left settled (trying them again with the same star would not move them).
  std::string interior_key;
  std::vector<Vec3> interior_snapshot;
  std::vector<char> interior_settled;

  // Rebuilds adjacency and colours after the tets changed (topology step) or at start. Polls
  // `cancelled`; returns false (colours left empty) when it answered true.
  bool Refresh();
  absl::Span<const int32_t> tris_of(int32_t v) const {
    return absl::MakeConstSpan(vtri.data() + vtri_offsets[v], vtri.data() + vtri_offsets[v + 1]);
  }
  bool movable(int32_t v) const { return iface.vertex_class[v] != VertexClass::kFixed; }
};

// Builds the context for `mesh` (tet mesh, or surface-only): the interface structure, the frozen
// copy of the input interface, hints, adjacency and colours. `max_distance` is absolute.
// `cancelled` (kept as ctx.cancelled) is polled between the phases and within the long loops:
// CancelledError when it answers true. `neighbors_out`, if given, receives the tet neighbours.
absl::StatusOr<GeomContext> MakeGeomContext(SegmentedMesh& mesh, double feature_angle_deg,
                                            double max_distance, double q_floor, int threads,
                                            const std::function<bool()>& cancelled = nullptr,
                                            TetNeighbors* neighbors_out = nullptr);

// Worst quality of the elements around v (tets: Liu-Joe Q; surface mode: triangle quality
// 4 sqrt(3) A / sum e^2 of its interface triangles) with v at `p`; sets *valid to false when one
// would be inverted (uncertain orientation counts as inverted; in surface mode, a triangle whose
// normal turns more than 90 degrees from the input's).
// `bad`, if given, receives the number of those elements with quality below kBadQuality.
// An element with quality below `reject_below` also sets *valid to false (and ends the scan:
// callers that refuse such a position need not measure the rest).
inline constexpr double kBadQuality = 0.2;  // the paper's first bin, [0, 0.2)
double WorstQualityAt(const GeomContext& ctx, int32_t v, const Vec3& p, bool* valid, int* bad = nullptr,
                      double reject_below = -1e300);

// Constrains `p` to v's class: interior unchanged; surface/curve projected or distance-bounded.
// Returns false when no acceptable position exists (kProjectKeepVolume too far off). For
// kProjectKeepVolume the caller also checks TrianglesStayClose at the result (last: it is dear).
// `volume_projector`, if given, is VolumeNeutralProjector(ctx, v) (computed once per move).
bool ConstrainToClass(GeomContext& ctx, int32_t v, const Vec3& p, Constraint c, Vec3* out,
                      const Eigen::Matrix3d* volume_projector = nullptr);

// Projector on the displacements of v that keep every label's volume (to first order, which is
// exact: a tet's volume is affine in one vertex).
Eigen::Matrix3d VolumeNeutralProjector(const GeomContext& ctx, int32_t v);

// Whether the interface triangles around surface vertex v, with v at p, stay close to v's
// original patch: their edge midpoints and centroids within 1.5 max_distance of it (sliding
// along a curved patch must not cut chords through it). Curve vertex v: each of its interface
// triangles against the original patch of one of the triangle's surface vertices. And the
// converse, InputStaysCovered (input_coverage.h), with the same limit: the input around v within
// 1.5 max_distance of the new triangles. Applied to tet meshes and surface-only ones alike. True
// for interior and fixed vertices.
bool TrianglesStayClose(GeomContext& ctx, int32_t v, const Vec3& p);

// Remark 1: tries x_v + s * d for s = 1, 0.618, 0.618^2, ... (at most `max_shrinks` times),
// constrained to the class, and applies the first acceptable one. Returns the accepted
// displacement length, 0 if none.
double TryMove(GeomContext& ctx, int32_t v, const Vec3& d, Constraint c, Acceptance a,
               int max_shrinks = 8);

// Runs `fn(v)` for every vertex of every colour, colour by colour (parallel within a colour with
// ctx.threads), for vertices where `want(v)` is true. Returns false if cancelled.
bool ForEachColoured(GeomContext& ctx, const std::function<bool(int32_t)>& want,
                     const std::function<void(int32_t)>& fn);

// The exact volume enclosed between a patch's triangles and the origin (signed, eq. (11)),
// per patch. Used for the volume-preserving correction of AMCF.
std::vector<double> PatchVolumes(const GeomContext& ctx);

// Per-label volumes (fixed-order sum), indexed by label value.
std::map<int32_t, double> LabelVolumeMap(const SegmentedMesh& mesh);

// Triangle quality 4 sqrt(3) A / sum e^2 (1 for equilateral).
double TriangleQuality(const Vec3& a, const Vec3& b, const Vec3& c);

// Unit normal at a surface vertex from its current interface triangles of its patch (area
// weighted, oriented from hi into lo).
Vec3 VertexNormal(const GeomContext& ctx, int32_t v);

}  // namespace tetflow
