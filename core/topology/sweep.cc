#include "core/topology/sweep.h"

#include "absl/strings/str_format.h"
#include "core/topology/edge_ring.h"
#include "core/topology/operations.h"

namespace tetflow::topology {

void BestOperation(const FlipContext& ctx, int32_t t, Candidate* best) {
  const MutableMesh& m = *ctx.mesh;
  best->op = Op::kNone;
  best->min_q = kRefused;
  Candidate c;
  auto consider = [&](bool ok) {
    if (ok && c.min_q > best->min_q) *best = c;
  };
  for (int f = 0; f < 4; ++f) consider(EvalFlip23(ctx, t, f, &c));
  EdgeRing ring;
  for (const auto& e : kTetEdges) {
    if (!WalkEdgeRing(m, t, e[0], e[1], &ring)) continue;
    if (ring.closed) {
      int32_t label;
      if (RingSingleLabel(m, ring, &label)) {
        if (ring.nt == 3) consider(EvalFlip32(ctx, ring, &c));
        else if (ring.nt == 4) consider(EvalFlip44(ctx, ring, &c));
        else consider(EvalEdgeRemoval(ctx, ring, &c));
      } else {
        consider(EvalInterfaceEdgeRemoval(ctx, ring, &c));
      }
    } else if (ring.nt == 2) {
      consider(EvalFlip22(ctx, ring, &c));
    } else {
      consider(EvalBoundaryEdgeRemoval(ctx, ring, &c));
    }
  }
}

absl::Status RunSweeps(MutableMesh& m, FlipContext& ctx, VolumeBudget& budget,
                       const SweepOptions& options, const std::function<bool()>& cancelled,
                       std::map<std::string, int64_t>& counters) {
  ctx.mesh = &m;
  ctx.budget = &budget;
  int64_t attempts = 0;
  Candidate best;
  for (Op op : {Op::kFlip23, Op::kFlip32, Op::kFlip44, Op::kFlip22, Op::kEdgeRemoval,
                Op::kInterfaceEdgeRemoval, Op::kBoundaryEdgeRemoval})
    counters[OpName(op)] += 0;
  counters["passes"] = 0;
  for (int pass = 1; pass <= options.passes; ++pass) {
    int64_t done = 0;
    const int32_t n = m.num_slots();
    for (int32_t t = 0; t < n; ++t) {
      if (!m.alive(t) || !(m.quality(t) < options.quality_threshold)) continue;
      if ((attempts++ & 63) == 0 && cancelled && cancelled()) {
        counters["attempts"] += attempts;
        return absl::CancelledError(
            absl::StrFormat("topology: cancelled in pass %d at tet slot %d", pass, t));
      }
      BestOperation(ctx, t, &best);
      if (best.op == Op::kNone || !(best.min_q > m.quality(t))) continue;
      absl::Status s = m.Replace(best.old_tets.data(), best.n_old, best.new_tets.data(),
                                 best.new_labels.data(), best.n_new);
      if (!s.ok())
        return absl::InternalError(absl::StrFormat("topology: %s at tet slot %d in pass %d: %s",
                                                   OpName(best.op), t, pass, s.message()));
      for (int i = 0; i < best.n_vol; ++i) budget.Apply(best.vol_label[i], best.vol_delta[i]);
      ++counters[OpName(best.op)];
      ++done;
    }
    counters["passes"] = pass;
    if (done == 0) break;
  }
  counters["attempts"] += attempts;
  return absl::OkStatus();
}

}  // namespace tetflow::topology
