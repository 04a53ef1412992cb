// Operations that change the vertex set (aggressive mode): insertion by splitting an edge or a
// face at one of its points, and removal by contracting an edge. Each evaluator fills a
// VertexCandidate (the cavity, the tets that replace it, the worst new measure, what the new or
// removed vertex is) or returns false when the operation is illegal; nothing is changed except
// that an insertion's trial vertex sits at the end of the points while it is evaluated.
//
// What keeps them legal (aggressive-mode rules): every new tet is certainly positive; every
// tet keeps the label of the region it fills; interfaces are split only at points of their own
// triangles and edges (wedge division: or of the input patch), and contracted only within one
// patch or along one curve, so the patches, curves and corners stay as they were; corners never
// move or go.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "core/interfaces/interface_structure.h"
#include "core/topology/edge_ring.h"
#include "core/topology/legality.h"
#include "core/topology/mutable_mesh.h"

namespace tetflow::refinement {

using topology::Candidate;
using topology::FlipContext;
using topology::kRefused;
using topology::MutableMesh;

enum class VertexOp : uint8_t { kNone, kEdgeSplit, kFaceSplit, kCavityInsertion, kContraction };
const char* VertexOpName(VertexOp op, VertexClass cls);

struct VertexCandidate {
  VertexOp op = VertexOp::kNone;
  double min_q = kRefused;  // worst measure of the new tets
  std::vector<int32_t> old_tets;
  std::vector<Tet> new_tets;  // an insertion's tets name the new vertex by `vertex`
  std::vector<int32_t> new_labels;
  // Insertion: the new vertex (its index: the points' size at evaluation), where it goes, its
  // class, and a vertex of the split edge or face on the same patch or curve whose input
  // interface record (patch, curve, closest-point hint) it inherits.
  // Contraction: `vertex` is removed, its tets join `target`; `cls` is the removed one's class.
  int32_t vertex = -1;
  Vec3 point = Vec3::Zero();
  VertexClass cls = VertexClass::kInterior;
  int32_t parent = -1;
  int32_t target = -1;
  int32_t split_a = -1, split_b = -1;  // the split edge (curve edges are renamed)
  // A new curve vertex with no curve vertex to inherit from (the split of an edge between two
  // corners): its input curve and a segment of it to start closest-point walks from.
  int32_t curve = -1, curve_hint = -1;
  // Likewise a new surface vertex with no surface vertex to inherit from (InputPatches::find).
  int32_t patch = -1, patch_hint = -1;
  // Per-label volume change (contractions on interfaces; splits change none).
  std::vector<std::pair<int32_t, double>> volume_delta;

  // Records an insertion of vertex nv at `pos` (the tets are already in old_tets / new_tets).
  void SetInsertion(VertexOp o, double q, int32_t nv, const Vec3& pos, VertexClass c,
                    int32_t parent_vertex, int32_t a = -1, int32_t b = -1) {
    op = o, min_q = q, vertex = nv, point = pos, cls = c, parent = parent_vertex;
    target = -1, split_a = a, split_b = b, curve = -1, curve_hint = -1;
    patch = -1, patch_hint = -1;
    volume_delta.clear();
  }
};

// Whether the interface around a contraction stays close to the input: the new interface
// triangles (as points to test) against the removed vertex's input patch or curve.
using NearInput = std::function<bool(int32_t removed_vertex, const Vec3& point)>;

// The input curve that runs from the corner at `a` to the corner at `b` (corners never move)
// within the interface bound of the segment (a, b), and in *hint a segment of it near the
// segment's midpoint; -1 when there is none.
using CurveBetweenCorners = std::function<int32_t(const Vec3& a, const Vec3& b, int32_t* hint)>;

// The input patches (OriginalInterface's numbering), for placing a new surface vertex on the
// input surface rather than on its split edge, and for the patch of one that no vertex of the
// split gives a record (wedge division). Null members: not done / refused.
struct InputPatches {
  // The input patch of label pair (lo, hi) (lo < hi, 0 = exterior) nearest `p`, if it lies within
  // the interface bound of p, and in *hint one of its triangles there; -1 when there is none.
  std::function<int32_t(int32_t lo, int32_t hi, const Vec3& p, int32_t* hint)> find;
  // The input patch of surface vertex v's record, and in *hint a triangle of it near v.
  std::function<int32_t(int32_t v, int32_t* hint)> of_vertex;
  // The closest point to p on input patch `patch`, walking from triangle *hint (updated).
  std::function<Vec3(int32_t patch, const Vec3& p, int32_t* hint)> closest;
  // Whether p lies within the interface bound of input patch `patch` (walk from *hint).
  std::function<bool(int32_t patch, const Vec3& p, int32_t* hint)> near;
};

struct VertexOpContext {
  const FlipContext* flips = nullptr;       // mesh, measure, curve edges, volume budget
  const std::vector<VertexClass>* classes = nullptr;  // per vertex, new ones included
  NearInput near_input;                     // contractions on interfaces; null: refused there
  CurveBetweenCorners curve_between;        // splits of corner-to-corner curve edges; null: refused
  InputPatches patches;                     // wedge division's surface splits off the edge
  bool allow_insertion = true;
  bool allow_contraction = true;
  bool interface_operations = true;         // on interfaces and the exterior boundary too
  // Only a candidate whose worst new measure is above this is wanted (the best found so far):
  // an evaluator may return false as soon as it knows the candidate cannot beat it.
  double bound = kRefused;
  // An insertion's trial vertex: with `trial` >= 0, the slot trial_points[trial] (past the
  // mesh's vertices, used by no tet; one per thread, so that evaluations can run side by side);
  // otherwise a vertex appended to the mesh's points and taken back afterwards.
  int32_t trial = -1;
  std::vector<Vec3>* trial_points = nullptr;
};

// The trial vertex at `p` (ctx.trial's slot, or appended to m's points): its index, -1 if none.
int32_t BeginTrial(const VertexOpContext& ctx, MutableMesh& m, const Vec3& p);
void MoveTrial(const VertexOpContext& ctx, MutableMesh& m, const Vec3& p);
void EndTrial(const VertexOpContext& ctx, MutableMesh& m);

// Splits edge (a, b) (the ring `ring`) at one of its points: an interior edge at the max-min
// position of the new vertex over its 2 nt new tets (it starts at the midpoint), an interface
// or boundary edge at the best of a few points of the segment (the interface keeps its shape
// and every label its volume exactly).
bool EvalEdgeSplit(const VertexOpContext& ctx, MutableMesh& m, const topology::EdgeRing& ring,
                   VertexCandidate* c);

// The label pair (lo < hi, 0 = exterior) of the interface faces around ring's edge, where they
// all separate the same two labels (an edge inside one patch's label pair); false otherwise.
bool RingLabelPair(const MutableMesh& m, const topology::EdgeRing& ring, int32_t* lo, int32_t* hi);

// Splits face `face` of tet t (and its neighbour across it) at one of its points: an interior
// face's new vertex then moves to its max-min position; an interface or boundary triangle's
// stays on the triangle (the best of its centroid and three points towards its corners).
bool EvalFaceSplit(const VertexOpContext& ctx, MutableMesh& m, int32_t t, int face,
                   VertexCandidate* c);

// Inserts a vertex into a cavity grown from tet t (face < 0: the vertex starts at t's centroid
// and moves to its max-min position) or from the two tets of t's face `face` (the vertex starts
// at the face's centroid; on an interface or the boundary it stays there, a surface vertex of
// the face's patch). The cavity grows across the face of its worst new tet, within that tet's
// label and never through an interface, up to a dozen tets; the best sound cavity is kept (its
// boundary a sphere, or a disc around a split boundary face, every vertex on it, labels meeting
// only along the split face's edges).
bool EvalCavityInsertion(const VertexOpContext& ctx, MutableMesh& m, int32_t t, int face,
                         VertexCandidate* c);

// Divides the material wedge at the edge (a, b) of tet t's largest dihedral angle with a new
// vertex joined to it (wedge_division.cc): the split of the opposite edge, or an insertion into
// the best cavity of t's label of up to 10 tets found by a beam search (interior new vertex at
// its max-min position). Where t is the only tet of its label at an edge whose angle is below 25 deg
// (an input wedge, which bounds t's measure whatever is done), only the opposite edge's split
// keeps that wedge: it is judged by the targets measure with that angle as the smallest-angle
// target, and wanted when it raises that by `margin` and no new tet's targets measure falls below
// t's; a new surface vertex of that split may leave the edge for the input patch
// (ctx.patches), where the budget allows the volume change and the new interface stays within
// the bound. Otherwise the candidate must beat ctx.bound. For the tets the sweep leaves (costly:
// about 50 max-min placements).
bool EvalWedgeDivision(const VertexOpContext& ctx, MutableMesh& m, int32_t t, double margin,
                       VertexCandidate* c);

// Contracts edge (v, target): v is removed and its tets not containing the edge join `target`
// (the tets containing the edge go). Interior v: anywhere; surface v: onto a vertex of its
// patch, the interface triangles renamed; curve v: along its curve; fixed: never. Refused
// unless the interface triangles of the region come out as before with v renamed, every new
// tet is certainly positive, the volume budget allows the change and, on interfaces, the new
// triangles stay near the input (ctx.near_input). `seed` is a live tet containing v. `star`,
// when given, keeps v's star once walked (a caller trying several targets of one vertex with
// the same seed walks it once).
struct StarCache {
  std::vector<int32_t> tets;
  int state = 0;  // 0: not walked yet, 1: walked, 2: too large
};
bool EvalContraction(const VertexOpContext& ctx, const MutableMesh& m, int32_t seed, int32_t v,
                     int32_t target, VertexCandidate* c, StarCache* star = nullptr);

}  // namespace tetflow::refinement
