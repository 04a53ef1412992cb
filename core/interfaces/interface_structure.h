// Interfaces of a segmented mesh (paper §2.2): interface triangles grouped into patches (one
// label pair, connected), curves where patches meet or a patch folds sharply, corners, and the
// class of every vertex.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <unordered_set>
#include <vector>

#include "absl/status/statusor.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/segmented_mesh.h"

namespace tetflow {

enum class VertexClass : uint8_t {
  kInterior = 0,  // inside one label: moves freely
  kSurface = 1,   // on exactly one patch, manifold there: moves on the patch
  kCurve = 2,     // on a curve, not an end point: moves along the curve
  kFixed = 3,     // corner or other non-manifold vertex: never moves
};

inline uint64_t EdgeKey(int32_t a, int32_t b) {
  if (a > b) std::swap(a, b);
  return (uint64_t(uint32_t(a)) << 32) | uint32_t(b);
}

struct InterfaceStructure {
  // Interface triangles: faces between tets of different labels or on the exterior. Each is
  // oriented outward of its `hi` label's tet (normal from hi into lo).
  std::vector<Tri> triangles;
  std::vector<std::array<int32_t, 2>> triangle_labels;  // (lo, hi), lo < hi, 0 = exterior
  std::vector<int32_t> triangle_patch;                  // index into patches
  std::vector<int32_t> triangle_tet;                    // the tet on the hi side

  struct Patch {
    int32_t lo, hi;  // a label pair may own several connected patches
  };
  std::vector<Patch> patches;

  // Curves: maximal chains of curve edges between corners (or closed loops), as vertex ids in
  // order; for a closed loop the first vertex is not repeated.
  struct Curve {
    std::vector<int32_t> vertices;
    bool closed = false;
  };
  std::vector<Curve> curves;
  // EdgeKey of every curve edge. A std::unordered_set, not absl's: a failed allocation while it
  // grows leaves it as it was (absl 20220623's flat_hash_set then frees a bad pointer), so
  // std::bad_alloc fails the job alone.
  std::unordered_set<uint64_t> curve_edges;

  std::vector<VertexClass> vertex_class;  // per mesh vertex
  std::vector<int32_t> vertex_patch;      // surface vertices: their patch; else -1
  std::vector<int32_t> vertex_curve;      // curve vertices: their curve; else -1

  bool is_curve_edge(int32_t a, int32_t b) const { return curve_edges.contains(EdgeKey(a, b)); }
};

// Polled between the phases of the builders below and every 65536 items of their long loops
// (well under a second apart on 3 M tets); when it answers true they return CancelledError.
using CancelPoll = std::function<bool()>;

// Builds the structure from tet labels (file triangles are not used). `feature_angle_deg`: an
// edge inside one patch whose two triangles' normals differ by more than this is a curve edge.
absl::StatusOr<InterfaceStructure> BuildInterfaceStructure(const SegmentedMesh& mesh,
                                                           const TetNeighbors& neighbors,
                                                           double feature_angle_deg,
                                                           const CancelPoll& cancelled = nullptr);

// Surface-only meshes (mesh.is_surface_only()): the interface is the file's triangles, with
// ref = 1000*lo + hi giving the label pair (a ref below 1000 is the pair (0, ref)).
absl::StatusOr<InterfaceStructure> BuildSurfaceInterfaceStructure(const SegmentedMesh& mesh,
                                                                  double feature_angle_deg,
                                                                  const CancelPoll& cancelled = nullptr);

// The common part: patches, curves and classes from given interface triangles and label pairs.
// `mesh`/`vt` (optional) let the vertex test reject vertices touching tets of other labels.
absl::StatusOr<InterfaceStructure> BuildInterfaceFromTriangles(
    size_t num_points, const std::vector<Vec3>& points, std::vector<Tri> triangles,
    std::vector<std::array<int32_t, 2>> pairs, std::vector<int32_t> triangle_tet,
    const SegmentedMesh* mesh, const VertexTets* vt, double feature_angle_deg,
    const CancelPoll& cancelled = nullptr);

}  // namespace tetflow
