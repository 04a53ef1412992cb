// Algorithm 1 of the paper (face swapping), extended with edge removal: for every tet with
// Q < epsilon, in slot order, evaluate every legal operation that removes one of its faces or
// edges and apply the one whose worst new tet is best, if that beats the tet's Q. Repeated
// until a pass changes nothing or the pass limit; then, with composites on, up to as many
// passes again where a bad tet that no single operation lifts may get a composite
// (flip_and_smooth.h). The bad tets of a pass are evaluated in blocks, in parallel, on the mesh
// as it is at the block's start (in the composite passes with the composite too, for a tet no
// single operation lifts); then, in order and by one thread, each tet's evaluation is used
// if nothing it read has changed since, or redone, and its operation applied. That is what a
// sequential sweep does, and the result does not depend on the thread count.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/topology/legality.h"
#include "core/topology/mutable_mesh.h"
#include "core/topology/topology.h"

namespace tetflow::topology {

struct SweepOptions {
  double quality_threshold = 0.4;
  int passes = 4;
  bool worst_first = false;  // visit a pass's bad tets by increasing Q instead of by slot
                             // (measured on the corpus: no better, so off)
  // Composite operations (flip_and_smooth.h) for bad tets below this measure that no single
  // operation improves, after the plain passes; needs MutableMesh::EnableVertexMoves. 0: off.
  double flip_and_smooth_threshold = 0;
  // Threads for evaluating the bad tets (0: all); the operations are applied by one, in order,
  // so the result does not depend on it.
  int threads = 0;
  // Evaluations (and composites) made in parallel are used at commit, and evaluations in vain
  // of the plain passes carried into the first composite pass, when nothing they read has
  // changed. False: every bad tet is evaluated at its turn, by the committing thread (the
  // reference these must match exactly; for tests).
  bool reuse_evaluations = true;
};

// The legality and ranking settings of `options` for operations on `m` (mesh, interface; the
// volume budget is the caller's).
FlipContext MakeFlipContext(const MutableMesh& m, const InterfaceStructure& iface,
                            const TopologyOptions& options);

// The best legal operation removing a face or an edge of tet t (Algorithm 1 steps a-c);
// c->op == Op::kNone when there is none. `all`, if given, receives every legal candidate.
// `lifts_only` (ignored with `all`): the caller uses the result only when its worst beats t's
// measure, so candidates that cannot are cut short; then *c is exact when it beats t, and
// when nothing does, it is Op::kNone or some candidate no better than t.
void BestOperation(const FlipContext& ctx, int32_t t, Candidate* c,
                   std::vector<Candidate>* all = nullptr, bool lifts_only = false);

// Runs the sweeps on `m`. Counters: one per operation name, "attempts" (bad tets examined),
// "passes". `touched`, if given, receives per vertex 1 when an operation's cavity had it or it
// moved (its star changed), after a run that was not cancelled. `cancelled` is polled every few hundred bad tets; on cancellation the mesh is
// consistent and CancelledError is returned.
absl::Status RunSweeps(MutableMesh& m, FlipContext& ctx, VolumeBudget& budget,
                       const SweepOptions& options, const std::function<bool()>& cancelled,
                       std::map<std::string, int64_t>& counters,
                       std::vector<char>* touched = nullptr);

}  // namespace tetflow::topology
