// A tet mesh that changes in place under flips: flat arrays of tets, labels, cached quality and
// tet-tet adjacency across faces, with a free list of dead slots. A flip replaces a small set
// of tets (a cavity) by another set with the same outer faces (or, at the exterior boundary and
// on interfaces, faces changed only where the operation says so); the adjacency is relinked
// locally, never rebuilt. Compact() writes the live tets back densely.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/segmented_mesh.h"
#include "core/topology/flip_measure.h"

namespace tetflow::topology {

// Largest ring of tets around an edge that edge removal looks at (Shewchuk reports that
// rings beyond ~7 rarely pay; 12 bounds the O(m^3) dynamic programme to a few microseconds).
inline constexpr int kMaxRing = 12;
// Upper bounds on a cavity: an edge removal of a ring of kMaxRing tets gives 2 (m - 2) tets.
inline constexpr int kMaxOld = kMaxRing;
inline constexpr int kMaxNew = 2 * kMaxRing;
// Largest cavity Replace takes (vertex insertion and removal: a vertex star and its ring).
inline constexpr int kMaxCavity = 512;

class MutableMesh {
 public:
  // Builds the adjacency of `mesh` (one global match, the only one), or takes `neighbors` when
  // given: BuildTetNeighbors(mesh)'s result, which the caller keeps (the pipeline does: the
  // match is seconds on millions of tets). quality(t) caches `measure` of every tet.
  // `cancelled` (may be empty) is polled by the face matching: CANCELLED when it answers true.
  static absl::StatusOr<MutableMesh> Build(const SegmentedMesh& mesh,
                                           FlipMeasure measure = FlipMeasure::kQDihedral,
                                           const std::function<bool()>& cancelled = nullptr,
                                           const TetNeighbors* neighbors = nullptr);

  const std::vector<Vec3>& points() const { return *points_; }
  int32_t num_slots() const { return static_cast<int32_t>(tets_.size()); }
  int64_t num_alive() const { return alive_count_; }
  bool alive(int32_t t) const { return alive_[t] != 0; }
  const Tet& tet(int32_t t) const { return tets_[t]; }
  int32_t label(int32_t t) const { return labels_[t]; }
  double quality(int32_t t) const { return quality_[t]; }  // the FlipMeasure of tet t
  FlipMeasure measure() const { return measure_; }
  // Neighbour across face i of t (the face opposite local vertex i), or kNoTet.
  int32_t neighbor(int32_t t, int i) const { return nbr_[t][i]; }

  // Replaces the tets `old_tets` (alive, distinct) by `new_tets` with `new_labels`. Every face
  // of a new tet that is not shared by two new tets is matched with the old cavity's outer
  // faces (which keep their outer neighbours); faces matching no outer face with a neighbour
  // are exterior boundary. Fails (without changing anything) when an outer face with a
  // neighbour is not covered exactly once, i.e. the new tets do not fill the cavity.
  // With `uncovered_become_exterior`, an outer face that no new tet covers becomes exterior
  // boundary of its outer neighbour instead (a flat sliver on the boundary deleted; `new_tets`
  // may then be empty). `out_slots`, if given, receives the slots of the new tets.
  absl::Status Replace(const int32_t* old_tets, int n_old, const Tet* new_tets,
                       const int32_t* new_labels, int n_new, int32_t* out_slots = nullptr,
                       bool uncovered_become_exterior = false);

  // Lets MoveVertex change the positions: `points` must be the vector the mesh was built
  // from (its owner's, written in place; nothing is copied).
  void EnableVertexMoves(std::vector<Vec3>* points);
  // Moves vertex v to `p` and re-caches the measure of `star` (the live tets containing v,
  // n of them; VertexStar). Only after EnableVertexMoves; the caller guarantees that no tet
  // inverts (no check here).
  void MoveVertex(int32_t v, const Vec3& p, const int32_t* star, int n);
  // Appends a vertex at `p` to the points (only after EnableVertexMoves; -1 otherwise) and
  // returns its index; RemoveLastVertex takes the last one back (a refused insertion). A vertex
  // that no tet uses any more (removed by a contraction) stays in the points until the owner
  // renumbers them.
  int32_t AddVertex(const Vec3& p);
  void RemoveLastVertex();
  // Puts the last vertex, which no tet uses yet (an insertion on trial), at `p`.
  void PlaceTrialVertex(const Vec3& p);

  // Checks that the adjacency is symmetric and that neighbours share the face (tests).
  absl::Status CheckConsistency() const;

  // Writes the live tets, in slot order, into mesh.tets / mesh.labels (points untouched) and,
  // if given, their face adjacency in the same numbering (what BuildTetNeighbors would give).
  void Compact(SegmentedMesh& mesh, TetNeighbors* neighbors = nullptr) const;

 private:
  const std::vector<Vec3>* points_ = nullptr;
  std::vector<Vec3>* movable_points_ = nullptr;  // == points_ after EnableVertexMoves
  std::vector<Tet> tets_;
  std::vector<int32_t> labels_;
  std::vector<double> quality_;
  std::vector<std::array<int32_t, 4>> nbr_;
  std::vector<uint8_t> alive_;
  std::vector<int32_t> free_;  // dead slots, reused last-in first-out
  int64_t alive_count_ = 0;
  FlipMeasure measure_ = FlipMeasure::kQDihedral;
};

}  // namespace tetflow::topology
