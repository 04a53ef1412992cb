#include "core/topology/sweep.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/parallel/first_exception.h"
#include "core/parallel/gainful_threads.h"
#include "core/quality/dihedral_floor.h"
#include "core/topology/edge_ring.h"
#include "core/topology/flip_and_smooth.h"
#include "core/topology/operations.h"
#include "core/topology/vertex_star.h"

namespace tetflow::topology {

FlipContext MakeFlipContext(const MutableMesh& m, const InterfaceStructure& iface,
                            const TopologyOptions& options) {
  FlipContext ctx;
  ctx.mesh = &m;
  ctx.iface = &iface;
  ctx.cos_coplanar = std::cos(options.coplanar_angle_deg * M_PI / 180.0);
  ctx.cos_thin_wedge = std::cos(options.thin_wedge_angle_deg * M_PI / 180.0);
  ctx.thin_wedge_gap = options.thin_wedge_gap;
  ctx.edge_removal = options.edge_removal;
  ctx.multi_face_removal = options.multi_face_removal;
  ctx.interface_flips = options.interface_flips;
  ctx.surface_threshold = options.surface_threshold;
  ctx.dihedral_floor_cos = options.dihedral_floor_cos;
  return ctx;
}

void BestOperation(const FlipContext& ctx_in, int32_t t, Candidate* best,
                   std::vector<Candidate>* all, bool lifts_only) {
  const MutableMesh& m = *ctx_in.mesh;
  // Operations that move an interface spend the per-label volume budget: only for tets below
  // the surface threshold, so that it goes to the tets the targets judge.
  FlipContext ctx = ctx_in;
  if (!(m.quality(t) < ctx.surface_threshold)) ctx.interface_flips = false;
  // With `lifts_only` and without `all`, only a candidate that beats t and the best so far
  // matters: the evaluators may cut the others short (FlipContext::worth). The one chosen is
  // the same whenever it lifts t, and when none lifts, none does with `worth` either.
  const bool cut = lifts_only && !all;
  ctx.worth = cut ? m.quality(t) : kRefused;
  best->op = Op::kNone;
  best->min_q = kRefused;
  Candidate c;
  if (all) all->clear();
  // The dihedral floor: the new tets' smallest angle against min(the old tets' smallest, floor).
  auto above_floor = [&] {
    if (!(ctx.dihedral_floor_cos <= 1)) return true;
    auto corners = [&](const Tet& t) {
      return std::array<Vec3, 4>{m.points()[t[0]], m.points()[t[1]], m.points()[t[2]], m.points()[t[3]]};
    };
    double allowed = ctx.dihedral_floor_cos;
    for (int i = 0; i < c.n_old; ++i) allowed = std::max(allowed, SmallestDihedralCos(corners(m.tet(c.old_tets[i]))));
    for (int i = 0; i < c.n_new; ++i)
      if (SmallestDihedralCos(corners(c.new_tets[i])) > allowed) return false;
    return true;
  };
  auto consider = [&](bool ok) {
    ok = ok && above_floor();
    if (ok && all) all->push_back(c);
    if (ok && c.min_q > best->min_q) {
      *best = c;
      if (cut) ctx.worth = std::max(ctx.worth, c.min_q);
    }
    c.uncovered_become_exterior = false;
    c.n_vol = 0;
  };
  c.uncovered_become_exterior = false;
  for (int f = 0; f < 4; ++f) consider(EvalFlip23(ctx, t, f, &c));
  for (int f = 0; f < 4; ++f) consider(EvalMultiFaceRemoval(ctx, t, f, &c));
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
    } else if (ring.nt == 1) {
      consider(EvalBoundarySliverRemoval(ctx, ring, &c));
    } else if (ring.nt == 2) {
      consider(EvalFlip22(ctx, ring, &c));
    } else {
      consider(EvalBoundaryEdgeRemoval(ctx, ring, &c));
    }
  }
}

namespace {

// Bad tets evaluated together on a frozen mesh: at least kMinEvalBlock (to share among
// threads), and about kEvalBlocksPerPass blocks per pass at most. A larger block has more of its
// evaluations invalidated by the operations applied before their turn, and those are redone by
// the one thread that applies them (serial work); past 64 blocks per pass few more are saved.
// Each block ends in a barrier, where a thread the scheduler has put aside on a busy machine
// holds up the others: GainfulThreads (core/parallel/gainful_threads.h) then leaves the blocks
// to one thread.
constexpr size_t kMinEvalBlock = 256;
constexpr size_t kEvalBlocksPerPass = 64;
// One bad tet's evaluation on the mesh as it was at its block's start (BestOperation's result)
// and what it depended on besides: the stamps of its vertices and of the apexes of its face
// neighbours, and the budget's answers.
struct Evaluation {
  bool done = false;
  Candidate best;
  std::vector<FlipContext::BudgetQuery> budget;
  // In the composite passes, for a tet below the composite threshold that `best` does not
  // lift: every candidate (`all`), the composite BestFlipAndSmooth found among them (`found`,
  // `smoothed`), and the vertices whose stars it walked (`stars`).
  bool composite = false;
  bool found = false;
  SmoothedCandidate smoothed;
  std::vector<Candidate> all;
  std::vector<int32_t> stars;
};

// Whether `e`, made when the operation count was `at`, is what BestOperation(t) would give now.
// Every operation an evaluation of t considers removes a face or an edge of t, and every tet it
// reads contains a vertex of t or (multi-face removal: the far half of the sandwich) the apex of
// the neighbour across one of t's faces; an applied operation stamps every vertex of the tets it
// removed and a vertex move every vertex of its star, so if none of these vertices was stamped
// after `at`, every tet read is as it was. The volume budget is the one other input.
bool StillValid(const MutableMesh& m, int32_t t, const Evaluation& e, int64_t at,
                const std::vector<int64_t>& vertex_stamp, const VolumeBudget& budget) {
  const Tet& v = m.tet(t);
  for (int i = 0; i < 4; ++i)
    if (vertex_stamp[v[i]] > at) return false;
  for (int f = 0; f < 4; ++f) {
    const int32_t u = m.neighbor(t, f);
    if (u == kNoTet) continue;
    for (int32_t w : m.tet(u))
      if (vertex_stamp[w] > at) return false;
  }
  for (const auto& q : e.budget)
    if (budget.Allows(q.label, q.delta) != q.allowed) return false;
  return true;
}

// Whether e's composite, valid as a plain evaluation (StillValid), is still what
// BestFlipAndSmooth would give. Besides what StillValid covers (the candidates; the positions
// of their vertices, each of which is in an old tet around t, so that its move stamps t's
// vertices), it read the stars of `stars`: an operation removing a tet of v's star stamps v,
// and a move of v or of a vertex sharing a tet with v stamps v.
bool CompositeStillValid(const Evaluation& e, int64_t at, const std::vector<int64_t>& vertex_stamp) {
  for (int32_t v : e.stars)
    if (vertex_stamp[v] > at) return false;
  return true;
}

// With t's vertices unstamped since `at` (skip() checked them): whether the apexes of its face
// neighbours are too, i.e. (StillValid) every tet an evaluation of t reads is as it was at `at`.
bool ApexesUnchanged(const MutableMesh& m, int32_t t, int64_t at,
                     const std::vector<int64_t>& vertex_stamp) {
  for (int f = 0; f < 4; ++f) {
    const int32_t u = m.neighbor(t, f);
    if (u == kNoTet) continue;
    for (int32_t w : m.tet(u))
      if (vertex_stamp[w] > at) return false;
  }
  return true;
}

// A composite must raise the bad tet's measure by this much (measure units).
constexpr double kCompositeMargin = 1e-4;

// Applies the operation of `sc`, then moves its vertex; stamps every vertex whose
// neighbourhood changed with `op_number` and resets the evaluation of the changed tets.
absl::Status ApplySmoothed(MutableMesh& m, const SmoothedCandidate& sc, int64_t op_number,
                           std::vector<int64_t>& vertex_stamp, std::vector<int64_t>& tried_at,
                           std::vector<int32_t>& star) {
  const Candidate& c = sc.op;
  for (int i = 0; i < c.n_old; ++i)
    for (int32_t v : m.tet(c.old_tets[i])) vertex_stamp[v] = op_number;
  std::array<int32_t, kMaxNew> slots;
  absl::Status s = m.Replace(c.old_tets.data(), c.n_old, c.new_tets.data(), c.new_labels.data(),
                             c.n_new, slots.data(), c.uncovered_become_exterior);
  if (!s.ok()) return s;
  if (static_cast<size_t>(m.num_slots()) > tried_at.size()) tried_at.resize(m.num_slots(), -1);
  for (int i = 0; i < c.n_new; ++i) tried_at[slots[i]] = -1;
  int32_t seed = kNoTet;
  for (int i = 0; i < c.n_new && seed == kNoTet; ++i)
    if (std::find(c.new_tets[i].begin(), c.new_tets[i].end(), sc.vertex) != c.new_tets[i].end())
      seed = slots[i];
  if (seed == kNoTet || !VertexStar(m, seed, sc.vertex, kMaxStar + kMaxNew, &star))
    return absl::InternalError(absl::StrFormat("the star of vertex %d is lost", sc.vertex));
  m.MoveVertex(sc.vertex, sc.pos, star.data(), static_cast<int>(star.size()));
  for (int32_t t : star) {
    tried_at[t] = -1;
    for (int32_t v : m.tet(t)) vertex_stamp[v] = op_number;
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status RunSweeps(MutableMesh& m, FlipContext& ctx, VolumeBudget& budget,
                       const SweepOptions& options, const std::function<bool()>& cancelled,
                       std::map<std::string, int64_t>& counters, std::vector<char>* touched) {
  ctx.mesh = &m;
  ctx.budget = &budget;
  int64_t attempts = 0, skipped = 0;
  Candidate best;
  for (Op op : {Op::kFlip23, Op::kFlip32, Op::kFlip44, Op::kFlip22, Op::kEdgeRemoval,
                Op::kInterfaceEdgeRemoval, Op::kBoundaryEdgeRemoval, Op::kInterfaceSliverRemoval,
                Op::kBoundarySliverRemoval, Op::kMultiFaceRemoval})
    counters[OpName(op)] += 0;
  counters["passes"] = 0;
  // Every operation a tet can take part in removes one of its faces or edges, so it involves
  // only tets containing two or more of its vertices, and vertices never move: a tet whose
  // evaluation found nothing need not be evaluated again until a later operation touches one
  // of its vertices. `vertex_stamp` is the number of the last operation whose cavity had the
  // vertex; `tried_at[t]` the operation count when t was last evaluated in vain (-1: never).
  // (The volume budget is the one other input; it only shrinks towards refusing, except when
  // opposite wedges cancel, which this ignores.)
  int64_t ops = 0;
  std::vector<int64_t> vertex_stamp(m.points().size(), 0);
  std::vector<int64_t> tried_at(m.num_slots(), -1);
  std::array<int32_t, kMaxNew> slots;
  std::vector<int32_t> order;
  std::vector<char> recheck;  // kept evaluated-in-vain across the start of the composite passes
  std::vector<std::vector<int32_t>> part_order;
  std::vector<Candidate> all;
  std::vector<int32_t> star;
  SmoothedCandidate smoothed;
  const int threads = options.threads > 0 ? options.threads : omp_get_max_threads();
  GainfulThreads who(threads);  // who evaluates a block (core/parallel/gainful_threads.h)
  std::vector<Evaluation> evals;
  int64_t reused = 0, redone = 0, composites_reused = 0, composites_redone = 0;
  int64_t parallel_trials = 0;  // vertex placements of the composites evaluated in parallel
  // Operations applied, by Op (counters once at the end: no keyed look-up per commit).
  std::array<int64_t, int(Op::kMultiFaceRemoval) + 1> applied{};
  // Wall seconds in the parallel evaluation of the blocks, and in their commits (one thread).
  using Clock = std::chrono::steady_clock;
  auto Seconds = [](Clock::time_point a) { return std::chrono::duration<double>(Clock::now() - a).count(); };
  double evaluate_s = 0, commit_s = 0;
  auto flush = [&] {
    for (size_t k = 1; k < applied.size(); ++k) counters[OpName(Op(k))] += applied[k];
    applied.fill(0);
    counters["ms_evaluate"] += int64_t(evaluate_s * 1e3);
    counters["ms_commit"] += int64_t(commit_s * 1e3);
    evaluate_s = commit_s = 0;
  };
  // Composites (costly) only once the single operations have done what they can: after the
  // plain passes end (nothing done, or the pass limit), up to `passes` more passes with them.
  const bool with_composites = options.flip_and_smooth_threshold > 0;
  bool composite_phase = false;
  int composite_passes = 0;
  for (int pass = 1; pass <= options.passes || (composite_phase && composite_passes < options.passes);
       ++pass) {
    if (composite_phase) ++composite_passes;
    int64_t done = 0;
    // This pass's bad tets, worst first (ties by slot): the worst tet gets the first choice
    // of the operations around it.
    // (Each thread lists a contiguous range of slots; the lists are joined in slot order.)
    {
      const int32_t ns = m.num_slots();
      const int parts = ns > 65536 ? who.threads() : 1;
      part_order.resize(parts);
      FirstException ex;  // the lists allocate
#pragma omp parallel for schedule(static, 1) num_threads(parts)
      for (int k = 0; k < parts; ++k) ex.Run([&] {
        std::vector<int32_t>& l = part_order[k];
        l.clear();
        const int32_t end = int32_t(int64_t(ns) * (k + 1) / parts);
        for (int32_t t = int32_t(int64_t(ns) * k / parts); t < end; ++t)
          if (m.alive(t) && m.quality(t) < options.quality_threshold) l.push_back(t);
      });
      ex.RethrowIfAny();
      order.clear();
      for (int k = 0; k < parts; ++k) order.insert(order.end(), part_order[k].begin(), part_order[k].end());
    }
    if (options.worst_first)
      std::sort(order.begin(), order.end(), [&](int32_t x, int32_t y) {
        return m.quality(x) < m.quality(y) || (m.quality(x) == m.quality(y) && x < y);
      });
    // Whether t is evaluated now, or skipped: dead, no longer bad, or evaluated in vain and
    // nothing changed at its vertices since.
    auto skip = [&](int32_t t) {
      if (!m.alive(t) || !(m.quality(t) < options.quality_threshold)) return 1;
      if (tried_at[t] >= 0) {
        const Tet& v = m.tet(t);
        if (vertex_stamp[v[0]] <= tried_at[t] && vertex_stamp[v[1]] <= tried_at[t] &&
            vertex_stamp[v[2]] <= tried_at[t] && vertex_stamp[v[3]] <= tried_at[t])
          return 2;
      }
      return 0;
    };
    const size_t block = std::max(kMinEvalBlock, (order.size() + kEvalBlocksPerPass - 1) / kEvalBlocksPerPass);
    if (evals.size() < block) evals.resize(block);
    for (size_t b0 = 0; b0 < order.size(); b0 += block) {
      const size_t b1 = std::min(order.size(), b0 + block);
      const int64_t block_ops = ops;
      {
        FirstException ex;  // the budget logs allocate
        who.BlockStarts();
        const auto eval0 = Clock::now();
        double cpu = 0;  // the threads' own CPU seconds in the loop (not their wait at its end)
#pragma omp parallel num_threads(who.threads()) reduction(+ : cpu)
        {
          const double cpu0 = ThreadCpuSeconds();
#pragma omp for schedule(dynamic, 4) nowait
          for (size_t i = b0; i < b1; ++i) ex.Run([&] {
            Evaluation& e = evals[i - b0];
            e.done = false;
            e.composite = false;
            const int32_t t = order[i];
            if (!options.reuse_evaluations || skip(t) != 0) return;
            e.budget.clear();
            FlipContext c = ctx;
            c.budget_log = &e.budget;
            BestOperation(c, t, &e.best, nullptr, /*lifts_only=*/true);
            e.done = true;
            // The composite the commit would look for (below), here in parallel.
            if (composite_phase && m.quality(t) < options.flip_and_smooth_threshold &&
                !(e.best.op != Op::kNone && e.best.min_q > m.quality(t))) {
              Candidate unused;
              BestOperation(c, t, &unused, &e.all);
              e.smoothed.min_q = kRefused;
              e.smoothed.trials = 0;
              e.stars.clear();
              e.found = BestFlipAndSmooth(c, e.all, m.quality(t) + kCompositeMargin, &e.smoothed, &e.stars);
              e.composite = true;
            }
          });
          cpu += ThreadCpuSeconds() - cpu0;
        }
        ex.RethrowIfAny();
        // Only who evaluates changes, not what.
        who.BlockEnded(cpu);
        evaluate_s += Seconds(eval0);
        for (size_t i = b0; i < b1; ++i)
          if (evals[i - b0].done && evals[i - b0].composite) parallel_trials += evals[i - b0].smoothed.trials;
      }
      const auto commit0 = Clock::now();
      for (size_t i = b0; i < b1; ++i) {
        const int32_t t = order[i];
        if (const int k = skip(t); k != 0) {
          if (k == 2 && composite_passes == 1 && size_t(t) < recheck.size() && recheck[t]) {
            // Kept from the plain passes (below): as evaluated again, in vain, now, when nothing
            // it read changed since; else evaluated.
            recheck[t] = 0;
            if (ApexesUnchanged(m, t, tried_at[t], vertex_stamp)) {
              tried_at[t] = ops;
              ++skipped;
              continue;
            }
          } else {
            skipped += k == 2;
            continue;
          }
        }
        // (Every 16 bad tets once composites are tried: each may cost some ms.)
        if ((attempts++ & (composite_phase ? 15 : 63)) == 0 && cancelled && cancelled()) {
          flush();
          counters["attempts"] += attempts;
          counters["skipped"] += skipped;
          return absl::CancelledError(
              absl::StrFormat("topology: cancelled in pass %d at tet slot %d", pass, t));
        }
        const bool composite = composite_phase && m.quality(t) < options.flip_and_smooth_threshold;
        Evaluation& e = evals[i - b0];
        const bool valid = e.done && StillValid(m, t, e, block_ops, vertex_stamp, budget);
        if (valid) {
          best = e.best;
          ++reused;
        } else {
          BestOperation(ctx, t, &best, nullptr, /*lifts_only=*/true);
          ++redone;
        }
        const bool lifts = best.op != Op::kNone && best.min_q > m.quality(t);
        if (!lifts) {
          // No single operation lifts t: an operation followed by moving one of its interior
          // vertices may (flip_and_smooth.h); it must beat t by a margin, so that it never
          // trades the tet for an equally bad one.
          bool found = false;
          if (composite && valid && e.composite && CompositeStillValid(e, block_ops, vertex_stamp)) {
            found = e.found;
            if (found) {
              smoothed.op = e.smoothed.op;
              smoothed.vertex = e.smoothed.vertex;
              smoothed.pos = e.smoothed.pos;
              smoothed.min_q = e.smoothed.min_q;
            }
            ++composites_reused;
          } else if (composite) {
            // The composites need every candidate (the same evaluation, with the list kept).
            BestOperation(ctx, t, &best, &all);
            smoothed.min_q = kRefused;  // (trials accumulate)
            found = BestFlipAndSmooth(ctx, all, m.quality(t) + kCompositeMargin, &smoothed);
            ++composites_redone;
          }
          if (!found) {
            tried_at[t] = ops;
            continue;
          }
          absl::Status s = ApplySmoothed(m, smoothed, ++ops, vertex_stamp, tried_at, star);
          if (!s.ok())
            return absl::InternalError(absl::StrFormat("topology: %s+smooth at tet slot %d in pass %d: %s",
                                                       OpName(smoothed.op.op), t, pass, s.message()));
          for (int i = 0; i < smoothed.op.n_vol; ++i)
            budget.Apply(smoothed.op.vol_label[i], smoothed.op.vol_delta[i]);
          ++counters[absl::StrCat(OpName(smoothed.op.op), "+smooth")];
          ++done;
          continue;
        }
        ++ops;
        for (int i = 0; i < best.n_old; ++i)
          for (int32_t v : m.tet(best.old_tets[i])) vertex_stamp[v] = ops;
        absl::Status s = m.Replace(best.old_tets.data(), best.n_old, best.new_tets.data(),
                                   best.new_labels.data(), best.n_new, slots.data(),
                                   best.uncovered_become_exterior);
        if (!s.ok())
          return absl::InternalError(absl::StrFormat("topology: %s at tet slot %d in pass %d: %s",
                                                     OpName(best.op), t, pass, s.message()));
        if (static_cast<size_t>(m.num_slots()) > tried_at.size()) tried_at.resize(m.num_slots(), -1);
        for (int i = 0; i < best.n_new; ++i) tried_at[slots[i]] = -1;
        for (int i = 0; i < best.n_vol; ++i) budget.Apply(best.vol_label[i], best.vol_delta[i]);
        ++applied[int(best.op)];
        ++done;
      }
      commit_s += Seconds(commit0);
    }
    counters["passes"] = pass;
    const bool plain_over = !composite_phase && (done == 0 || pass >= options.passes);
    if (plain_over && with_composites) {
      composite_phase = true;  // every bad tet gets evaluated again, with composites
      // ... except those at or above both the composite and the surface threshold: only the
      // plain operations are tried for them, and none of those asks the volume budget, so one
      // evaluated in vain is in vain again while nothing it read changes (checked at its turn
      // in the first composite pass, where it would be evaluated: ApexesUnchanged).
      const double keep = std::max(options.flip_and_smooth_threshold, ctx.surface_threshold);
      recheck.assign(m.num_slots(), 0);
      for (int32_t t = 0; t < m.num_slots(); ++t) {
        if (options.reuse_evaluations && tried_at[t] >= 0 && m.alive(t) && m.quality(t) >= keep) recheck[t] = 1;
        else tried_at[t] = -1;
      }
      continue;
    }
    if (done == 0) break;
  }
  flush();
  counters["attempts"] += attempts;
  counters["skipped"] += skipped;
  counters["smooth_trials"] += smoothed.trials + parallel_trials;
  if (touched) {
    touched->assign(vertex_stamp.size(), 0);
    for (size_t v = 0; v < vertex_stamp.size(); ++v) (*touched)[v] = vertex_stamp[v] > 0;
  }
  counters["evaluations_reused"] += reused;
  counters["evaluations_redone"] += redone;
  counters["composites_reused"] += composites_reused;
  counters["composites_redone"] += composites_redone;
  return absl::OkStatus();
}

}  // namespace tetflow::topology
