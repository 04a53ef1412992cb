// A cavity (a set of tets) and the cone over its boundary from a new vertex: the pieces that
// cavity insertion (cavity_insertion.cc) and wedge division (wedge_division.cc) share.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "core/topology/mutable_mesh.h"

namespace tetflow::refinement {

using topology::MutableMesh;

// A boundary face of a cavity.
struct CavityFace {
  int32_t tet;  // the cavity tet it belongs to
  int local;    // its local index there (the face opposite that vertex)
  int at = 0;   // that tet's position in the cavity
};

// The cone tet of `f` with the new vertex nv: f's tet with the opposite vertex replaced.
Tet Cone(const MutableMesh& m, const CavityFace& f, int32_t nv);

// Face `local` of t, its vertices sorted.
std::array<int32_t, 3> SortedFace(const Tet& t, int local);

// The boundary faces of cavity `cav` except `skip` (a split face on the exterior).
void CavityBoundary(const MutableMesh& m, const std::vector<int32_t>& cav,
                    std::vector<CavityFace>* out, const std::array<int32_t, 3>* skip = nullptr);

// Whether the cone over `faces` from a new vertex gives back the cavity's region with its
// interfaces: the faces form a closed surface of genus 0 (every edge in two faces, V - E + F = 2,
// or an open disc around `split` when it was skipped), every cavity vertex lies on it, and two
// faces of different labels meet only along an edge of the split face (`split`, when given).
bool ConeIsSound(const MutableMesh& m, const std::vector<int32_t>& cav,
                 const std::vector<CavityFace>& faces, const std::array<int32_t, 3>* split,
                 bool split_skipped);

}  // namespace tetflow::refinement
