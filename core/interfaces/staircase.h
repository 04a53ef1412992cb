// Whether the interfaces of a mesh are a staircase, as in meshes made straight from a labeled
// voxel image: many interface edges inside a patch where the two triangles fold sharply (the
// steps' 90 degree ridges and valleys), where meshers of smooth surfaces (CGAL, gmsh, TetGen)
// keep adjacent interface triangles nearly flat except along feature curves. The measure is
// invariant to rotation (a rotated voxel grid is still a staircase) and to jitter of a fraction
// of a voxel.
#pragma once

#include <cstdint>
#include <vector>

#include "core/interfaces/interface_structure.h"

namespace tetflow {

struct StaircaseMeasure {
  int64_t patch_edges = 0;   // edges with exactly two interface triangles of the same patch, not
                             // on a curve (CAD and cube edges are curves: they do not count)
  int64_t folded_edges = 0;  // of those, the ones whose triangles' normals differ by > fold_deg
  double fraction() const { return patch_edges ? double(folded_edges) / double(patch_edges) : 0.0; }
};

inline constexpr double kStaircaseFoldDeg = 75.0;
// Input whose fraction of folded patch edges is at least this is treated as a staircase.
// Measured (engine_bench --staircase): MakeVoxelPhantom n = 8..32, jitter 0..0.25 voxel:
// 0.068..0.100; the shared corpus: poly52 (CGAL) 0.027 / 0.017, gmsh_multi 0.007 / 0,
// tetgen_regions 0 / 0, single_t20 0 / 0 (small / medium).
inline constexpr double kStaircaseFraction = 0.045;

StaircaseMeasure MeasureStaircase(const std::vector<Vec3>& points, const InterfaceStructure& iface,
                                  double fold_deg = kStaircaseFoldDeg);

}  // namespace tetflow
