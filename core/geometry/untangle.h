// Untangling a folded tet mesh before it is improved: vertices move until every tet is certainly
// positive (CertainOrientation), which, for a consistently oriented mesh (validate.h), also means
// that no interior face has both its tets on one side.
//
// Objective: Escobar, Rodriguez, Montenegro, Montero & Gonzalez-Yuste, "Simultaneous untangling
// and smoothing of tetrahedral meshes" (CMAME 192, 2003): per free vertex, minimize the sum over
// its tets of the modified mean-ratio distortion
//   eta*(x) = |S|_F^2 / (3 h(sigma)^(2/3)),  h(sigma) = (sigma + sqrt(sigma^2 + 4 delta^2)) / 2,
// S the Jacobian of the map from the regular tet, sigma = det S; h is positive and increasing,
// so inverted tets (sigma <= 0) are penalized smoothly instead of being a barrier, and with
// delta -> 0 the objective is the usual mean-ratio smoothing. delta from the star's worst sigma
// (their eq. (9)): delta^2 = eps (eps - sigma_min) when sigma_min < eps, 0 otherwise.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/segmented_mesh.h"

namespace tetflow {

struct UntangleOptions {
  int max_sweeps = 60;  // per stage (interior; interior + interface; + corners)
  // Surface and curve vertices stay within this many local edge lengths of where they were.
  double max_interface_move = 2.0;
  double feature_angle = 70.0;  // degrees, as the pipeline's option (classes away from the tangle)
  std::function<bool()> cancelled;  // polled between sweeps
};

// After every stage (and once before the first): what is left.
struct UntangleProgress {
  // "start", "interface_projection", "interior", "interface", "corners", then "smoothing"
  std::string stage;
  int sweeps = 0;     // sweeps of this stage
  int64_t inverted = 0, degenerate = 0, folded_faces = 0;
  // vertices moved so far, by class (topological: patches, curves and corners from the labels)
  int64_t moved_interior = 0, moved_surface = 0, moved_curve = 0, moved_corners = 0;
  double max_displacement = 0;
};

struct UntangleResult {
  bool untangled = false;
  bool cancelled = false;
  std::vector<UntangleProgress> stages;
  // When not untangled: the first tets still inverted (or of zero volume), for the message.
  std::vector<int32_t> left;
  int64_t left_count = 0;
};

// Moves vertices of `mesh` (consistently oriented, `neighbors` its tet adjacency) in stages,
// each only as long as it makes progress. Classes: the pipeline's (feature_angle) away from the
// tangle, from the labels alone at the vertices of tangled tets. First, the interface vertices
// taken for pushed off their class (the centre of a fold of inverted tets, or clearly off the fit
// of their class) are put back on it, where that lowers the inverted tets around them: a surface
// vertex above its patch ring's centroid on the surface through its patch neighbours (a quadric
// fitted to the patch's 2-ring, or its least-squares plane when flat; a ring that is neither,
// e.g. on a sharp fold, holds the vertex), then slid where the labels' volumes in its star stay
// as they are there; a curve vertex onto the cubic through its four curve neighbours (none near
// a curve's end or sharp bend). Then Escobar's objective: (1) interior vertices only; (2) also
// surface and curve vertices, within max_interface_move local edge lengths of their position:
// a pushed one still clearly off its class onto it, any other only where every label's volume
// in its star stays as it is; (3) only if tets are still inverted, also corners and held
// vertices, freely (counted as moved_corners). Works on the vertices of the non-positive tets and, when a sweep
// stalls, up to 3 rings around them; once untangled, two smoothing sweeps (same objective,
// never making a tet non-positive) over the moved vertices' neighbourhood. Vertices are
// visited in index order (deterministic). `on_stage` is called after every stage. On failure
// the points are as the last stage left them; the caller restores them.
absl::StatusOr<UntangleResult> Untangle(SegmentedMesh& mesh, const TetNeighbors& neighbors,
                                        const UntangleOptions& options,
                                        const std::function<void(const UntangleProgress&)>& on_stage = nullptr);

}  // namespace tetflow
