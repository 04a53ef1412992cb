// Segmented meshes made in code: the example the README's first command improves, and the
// staircase inputs of the tests (a labeled voxel image split into tets, as meshes made
// straight from segmented images are).
#pragma once

#include <cstdint>
#include <functional>

#include "core/mesh/segmented_mesh.h"

namespace tetflow {

struct PhantomOptions {
  int n = 16;             // voxels per side of the unit cube
  double jitter = 0.0;    // random move of every vertex not on the cube's faces, in voxel sizes
                          // (kept below the value that would invert a tet)
  uint64_t seed = 1;
};

// An n x n x n grid of cubes of side h over [0, n h]^3, each split into the 6 Kuhn tets along its
// main diagonal (all positively oriented), with label(i, j, k) for the cube at (i, j, k): a labeled
// voxel image split into tets. `label` may be empty (every tet gets label 1).
SegmentedMesh MakeLabeledGrid(int n, double h, const std::function<int(int, int, int)>& label);

// A unit cube of label 1 holding a ball of label 2 (centre 0.5, radius 0.3) and a box of label 3
// touching the face x = 1 and the ball ([0.7,1] x [0.15,0.45] x [0.2,0.8]), voxelized on an n^3 grid, each
// voxel split into 6 Kuhn tets. The interfaces are staircases; jitter adds bumps and slivers.
SegmentedMesh MakeVoxelPhantom(const PhantomOptions& options);

}  // namespace tetflow
