// The geometric steps of the paper (§3.1-3.5), each working on a GeomContext. Each returns the
// largest vertex displacement of the step and counters (vertices moved, moves rejected, ...).
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "core/geometry/move_guard.h"
#include "core/geometry/tet_measure.h"

namespace tetflow {

struct StepOutcome {
  double max_displacement = 0;
  std::map<std::string, int64_t> counters;
  bool cancelled = false;
};

// §3.1, eqs. (2)-(5): averaged curvature flow on every curve, corners fixed. `step` is tau in
// units of the curve's mean edge length squared.
StepOutcome CurveFairing(GeomContext& ctx, int iterations, double step);

// §3.2, eqs. (6)-(8): tangential L2-gradient flow of the edge-length energy, tangent from the
// quadratic through three neighbours, global h = L/n or local h_i (Remark 2); vertices are
// projected back onto the original curve polyline.
StepOutcome CurveRegularization(GeomContext& ctx, int iterations, double step, bool local_h);

// §3.3, eq. (14): averaged mean curvature flow per patch, discrete mean curvature normal with
// the mixed area of Fig. 4; volume kept by a per-patch correction along the volume gradient.
StepOutcome PatchFairing(GeomContext& ctx, int iterations, double step);

// §3.4, eqs. (15)-(16): tangential flows evening edge lengths (global h or local h_i), tangent
// plane from a quadratic fitting surface; vertices projected back onto the original patch.
StepOutcome PatchRegularization(GeomContext& ctx, int iterations, double step, bool local_h);

// Gives every label its `target` volume back (tet meshes): each patch p shifts its free surface
// vertices by mu_p g_i (g_i the volume gradient (1/6) sum N_t at vertex i), which moves volume
// mu_p sum |g_i|^2 from lo to hi; the mu_p are the minimum-norm solution of the label balance.
// Returns the number of correction moves refused by the guard.
// `acceptance`: kRelaxed for the small moves between fairing iterations; kFloor where the worst
// tets must not get worse (the last step of the pipeline).
int64_t LabelVolumeCorrection(GeomContext& ctx, const std::map<int32_t, double>& target, int rounds,
                              Acceptance acceptance = Acceptance::kRelaxed);

struct InteriorOptions {
  int iterations = 4;               // sweeps over the active vertices
  std::string objective = "worst";  // "paper" | "worst" | "paper+worst"
  std::string measure = "q";        // "q" (eq. (1)) | "dihedral" | "q+dihedral" | "targets" | "q-capped" (see TetMeasure)
  bool move_interface = true;       // also slide surface/curve vertices within their class
  double target_quality = 0.6;      // vertices whose worst incident measure is above it are left alone
};
// §3.5, eq. (17) and its gradient, or the max-min quality objective (Freitag & Ollivier-Gooch).
// Only vertices whose star changed since they were last tried are visited (the context keeps
// what the previous call left settled); the result does not depend on ctx.threads.
StepOutcome InteriorSmoothing(GeomContext& ctx, const InteriorOptions& options);

// Largest |x - x0| over vertices.
double MaxDisplacement(const std::vector<Vec3>& before, const std::vector<Vec3>& after);

}  // namespace tetflow
