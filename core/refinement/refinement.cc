#include "core/refinement/refinement.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <omp.h>

#include <sys/resource.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/parallel/first_exception.h"
#include "core/parallel/gainful_threads.h"
#include "core/quality/tet_quality.h"
#include "core/refinement/vertex_operation.h"
#include "core/topology/edge_ring.h"
#include "core/topology/legality.h"
#include "core/topology/mutable_mesh.h"
#include "core/topology/sweep.h"

namespace tetflow {
namespace {

using refinement::VertexCandidate;
using refinement::VertexOp;
using topology::Candidate;
using topology::kRefused;
using topology::MutableMesh;

// An operation must raise the bad tet's measure by this much (measure units), so that it
// never trades the tet for an equally bad one.
constexpr double kMargin = 1e-4;

// Wedge division's costly search (about 50 max-min placements a tet) for at most this many
// tets a round, the worst first: the pass is for the mesh's extremes, and on large meshes most
// candidates are far from them.
constexpr size_t kMaxWedgeCandidates = 1024;

int64_t CpuMicros() {
  rusage u{};
  if (getrusage(RUSAGE_SELF, &u) != 0) return 0;
  return int64_t(u.ru_utime.tv_sec + u.ru_stime.tv_sec) * 1000000 + u.ru_utime.tv_usec +
         u.ru_stime.tv_usec;
}

// Drops the vertices no tet uses (removed by contractions), keeping the order of the others.
void RenumberVertices(SegmentedMesh& mesh, InterfaceStructure& iface, VertexRecords& rec) {
  const size_t n = mesh.points.size();
  std::vector<int32_t> map(n, -1);
  for (const Tet& t : mesh.tets)
    for (int32_t v : t) map[v] = 0;
  int32_t next = 0;
  for (size_t v = 0; v < n; ++v)
    if (map[v] == 0) map[v] = next++;
  if (size_t(next) == n) return;
  auto compact = [&](auto& a) {
    for (size_t v = 0; v < n; ++v)
      if (map[v] >= 0) a[map[v]] = a[v];
    a.resize(next);
  };
  compact(mesh.points);
  compact(rec.cls);
  compact(rec.patch);
  compact(rec.curve);
  compact(rec.hint);
  compact(iface.vertex_class);
  for (Tet& t : mesh.tets)
    for (int32_t& v : t) v = map[v];
  decltype(iface.curve_edges) edges;
  for (uint64_t e : iface.curve_edges) {
    const int32_t a = map[int32_t(e >> 32)], b = map[int32_t(e & 0xffffffffu)];
    if (a >= 0 && b >= 0) edges.insert(EdgeKey(a, b));
  }
  iface.curve_edges = std::move(edges);
  // File triangles on removed vertices cannot follow; the writer then derives the interface.
  bool stale = false;
  for (Tri& t : mesh.triangles)
    for (int32_t& v : t) {
      v = v >= 0 && size_t(v) < n ? map[v] : -1;
      stale = stale || v < 0;
    }
  if (stale) {
    mesh.triangles.clear();
    mesh.triangle_labels.clear();
  }
}

// Time spent per kind of evaluation (reported as ms_* counters, for the benchmarks).
enum Kind { kFlips, kSplit, kContract, kFace, kCavity, kKinds };

// One bad tet's best operation, found against the mesh as it was when it was evaluated.
// (Aligned, like Evaluator: the threads write their own, never one cache line.)
struct alignas(64) Evaluation {
  bool allow_insertion = false;
  bool vertex_op = false;  // the best is `vc`, else `flip` (when best > q0 + kMargin)
  double best = kRefused;
  Candidate flip;
  VertexCandidate vc;
};

// What one thread needs to evaluate bad tets, and its working copies.
struct alignas(64) Evaluator {
  refinement::VertexOpContext vctx;  // its bound and allow_insertion are set per tet
  topology::EdgeRing ring;
  refinement::StarCache stars[4];  // of the bad tet's vertices, for their contractions
  Candidate flip;
  VertexCandidate best, scratch;
  int64_t ns[kKinds] = {};
};

// Evaluates every operation on bad tet t: the flips first, then the vertex operations, each
// told the bound it must beat (the best so far and q0 + kMargin).
void EvaluateTet(MutableMesh& m, const topology::FlipContext& fctx, const RefineOptions& options,
                 bool allow, int32_t t, Evaluator& ev,
                 Evaluation* e) {
  using Clock = std::chrono::steady_clock;
  auto clock_at = Clock::now();
  auto lap = [&](Kind k) {
    const auto now = Clock::now();
    ev.ns[k] += std::chrono::duration_cast<std::chrono::nanoseconds>(now - clock_at).count();
    clock_at = now;
  };
  refinement::VertexOpContext& vctx = ev.vctx;
  const double q0 = m.quality(t);
  e->allow_insertion = allow;
  // Vertices are a budget: spent only on tets that miss the targets.
  vctx.allow_insertion = allow && q0 < options.insertion_threshold;
  topology::BestOperation(fctx, t, &ev.flip);
  lap(kFlips);
  double best = ev.flip.op != topology::Op::kNone ? ev.flip.min_q : kRefused;
  bool vertex_op = false;
  vctx.bound = std::max(best, q0 + kMargin);
  VertexCandidate& vc = ev.scratch;
  auto consider = [&](bool ok) {
    if (ok && vc.min_q > best) {
      best = vc.min_q;
      std::swap(ev.best, vc);
      vertex_op = true;
      vctx.bound = std::max(best, q0 + kMargin);
    }
  };
  const Tet tv = m.tet(t);
  // Long edges are split, short ones contracted (the other way round rarely helps).
  double len[6], mean = 0;
  for (int k = 0; k < 6; ++k) {
    len[k] = (m.points()[tv[kTetEdges[k][0]]] - m.points()[tv[kTetEdges[k][1]]]).norm();
    mean += len[k] / 6;
  }
  // Each vertex's star is walked once for its contractions.
  for (refinement::StarCache& sc : ev.stars) sc.state = 0;
  auto contract = [&](int from, int to) {
    consider(refinement::EvalContraction(vctx, m, t, tv[from], tv[to], &vc, &ev.stars[from]));
  };
  for (int k = 0; k < 6; ++k) {
    const auto& ed = kTetEdges[k];
    if (len[k] >= mean && topology::WalkEdgeRing(m, t, ed[0], ed[1], &ev.ring))
      consider(refinement::EvalEdgeSplit(vctx, m, ev.ring, &vc));
    lap(kSplit);
    if (len[k] <= mean) {
      contract(ed[0], ed[1]);
      contract(ed[1], ed[0]);
    }
    lap(kContract);
  }
  // An interior face's split is the cavity of its two tets with the vertex at its max-min
  // position, which the cavity insertion from that face also tries (and grows further), so it
  // rarely wins and costs evaluation time. Interface faces are split here only: their cavity
  // keeps the vertex at the centroid.
  for (int f = 0; f < 4; ++f) {
    const int32_t u = m.neighbor(t, f);
    if (options.cavity_insertion && u != kNoTet && m.label(u) == m.label(t)) continue;
    consider(refinement::EvalFaceSplit(vctx, m, t, f, &vc));
  }
  lap(kFace);
  if (options.cavity_insertion) {
    consider(refinement::EvalCavityInsertion(vctx, m, t, -1, &vc));
    for (int f = 0; f < 4; ++f) consider(refinement::EvalCavityInsertion(vctx, m, t, f, &vc));
  }
  lap(kCavity);
  e->best = best;
  e->vertex_op = vertex_op;
  if (!(best > q0 + kMargin)) return;
  if (vertex_op) std::swap(e->vc, ev.best);
  else e->flip = ev.flip;
}

}  // namespace

absl::StatusOr<RefineReport> RefineMesh(SegmentedMesh& mesh, InterfaceStructure& iface,
                                        VertexRecords& records, const NearInputPatch& near_input,
                                        const RefineOptions& options,
                                        const std::function<bool()>& cancelled,
                                        TetNeighbors* neighbors_out) {
  const size_t n0 = mesh.points.size();
  if (iface.vertex_class.size() != n0 || records.cls.size() != n0 || records.patch.size() != n0 ||
      records.curve.size() != n0 || records.hint.size() != n0)
    return absl::InvalidArgumentError(absl::StrFormat(
        "refinement: vertex records for %d of %d vertices", records.cls.size(), n0));
  RefineReport report;
  auto& counters = report.counters;
  counters["vertices_before"] = int64_t(n0);
  auto built = MutableMesh::Build(mesh, topology::FlipMeasure::kTargets, cancelled);
  if (!built.ok()) return built.status();
  MutableMesh& m = *built;
  m.EnableVertexMoves(&mesh.points);

  TopologyOptions to = options.flips;
  to.surface_threshold = options.quality_threshold;
  topology::FlipContext fctx = topology::MakeFlipContext(m, iface, to);
  topology::VolumeBudget budget;
  budget.Init(m, to.max_volume_change);
  fctx.budget = &budget;

  refinement::VertexOpContext vctx;
  vctx.flips = &fctx;
  vctx.classes = &iface.vertex_class;
  vctx.near_input = near_input;
  vctx.curve_between = options.curve_between;
  vctx.allow_contraction = options.contraction;
  vctx.interface_operations = options.interface_operations;

  int64_t in_use = int64_t(n0);
  // As in the flips' sweep: a tet evaluated in vain is not evaluated again until an operation
  // touches one of its vertices (`vertex_stamp`: the number of the last operation whose cavity
  // had the vertex; `tried_at[t]`: the operation count as of which t was evaluated in vain).
  // `slot_stamp[s]`: the last operation that removed or made the tet in slot s.
  int64_t ops = 0;
  std::vector<int64_t> vertex_stamp(n0, 0);
  std::vector<int64_t> tried_at(m.num_slots(), -1);
  std::vector<int64_t> slot_stamp(m.num_slots(), 0);
  std::vector<int32_t> slots(topology::kMaxCavity);
  auto touched = [&](const int32_t* old_tets, int n_old) {
    ++ops;
    for (int i = 0; i < n_old; ++i) {
      slot_stamp[old_tets[i]] = ops;
      for (int32_t v : m.tet(old_tets[i])) vertex_stamp[v] = ops;
    }
  };
  auto fresh = [&](int n_new) {
    if (size_t(m.num_slots()) > tried_at.size()) tried_at.resize(m.num_slots(), -1);
    if (size_t(m.num_slots()) > slot_stamp.size()) slot_stamp.resize(m.num_slots(), 0);
    if (m.points().size() > vertex_stamp.size()) vertex_stamp.resize(m.points().size(), ops);
    for (int i = 0; i < n_new; ++i) tried_at[slots[i]] = -1, slot_stamp[slots[i]] = ops;
  };
  auto skippable = [&](int32_t t) {
    if (tried_at[t] < 0) return false;
    const Tet& v = m.tet(t);
    return vertex_stamp[v[0]] <= tried_at[t] && vertex_stamp[v[1]] <= tried_at[t] &&
           vertex_stamp[v[2]] <= tried_at[t] && vertex_stamp[v[3]] <= tried_at[t];
  };
  // Whether none of t's vertices changed after operation `ops0` (an evaluation then that found
  // nothing is what one now would find, as far as the skip above is concerned).
  auto unchanged_since = [&](int32_t t, int64_t ops0) {
    const Tet& v = m.tet(t);
    return vertex_stamp[v[0]] <= ops0 && vertex_stamp[v[1]] <= ops0 &&
           vertex_stamp[v[2]] <= ops0 && vertex_stamp[v[3]] <= ops0;
  };
  // Whether the tets an evaluation made as of operation `ops0` would replace are still there
  // unchanged (then the operation is still legal and still raises the bad tet: its new tets
  // fill the same cavity, and the labels across its faces are kept by every operation), and
  // the volume budget still allows it.
  auto still_applies = [&](const Evaluation& e, int64_t ops0) {
    auto same = [&](const int32_t* old_tets, int n) {
      if (n <= 0) return false;
      for (int i = 0; i < n; ++i)
        if (!m.alive(old_tets[i]) || slot_stamp[old_tets[i]] > ops0) return false;
      return true;
    };
    if (!e.vertex_op) {
      const Candidate& f = e.flip;
      if (!same(f.old_tets.data(), f.n_old)) return false;
      for (int k = 0; k < f.n_vol; ++k)
        if (!budget.Allows(f.vol_label[k], f.vol_delta[k])) return false;
      return true;
    }
    if (!same(e.vc.old_tets.data(), int(e.vc.old_tets.size()))) return false;
    for (auto [l, dv] : e.vc.volume_delta)
      if (!budget.Allows(l, dv)) return false;
    return true;
  };

  // Applies a vertex operation (evaluated against the mesh as it is, if `evaluated_now`; else in
  // a batch, naming its thread's trial slot) and keeps the vertex records and curve edges.
  auto apply_vertex_op = [&](VertexCandidate& c, bool evaluated_now) -> absl::Status {
    if (c.op != VertexOp::kContraction) {
      // An evaluation in a batch named its thread's trial slot: the vertex is the next one.
      const int32_t nv = m.AddVertex(c.point);
      if (nv < 0 || (evaluated_now && c.vertex != nv))
        return absl::InternalError("refinement: the inserted vertex changed index");
      if (c.vertex != nv) {
        for (Tet& nt : c.new_tets)
          for (int32_t& x : nt)
            if (x == c.vertex) x = nv;
        c.vertex = nv;
      }
    }
    touched(c.old_tets.data(), int(c.old_tets.size()));
    absl::Status s = m.Replace(c.old_tets.data(), int(c.old_tets.size()), c.new_tets.data(),
                               c.new_labels.data(), int(c.new_tets.size()), slots.data());
    fresh(int(c.new_tets.size()));
    if (!s.ok()) {
      if (c.op != VertexOp::kContraction) m.RemoveLastVertex();
      return absl::InternalError(
          absl::StrCat("refinement: ", refinement::VertexOpName(c.op, c.cls), ": ", s.message()));
    }
    if (c.op == VertexOp::kContraction) {
      // v's curve edges go to the target; the contracted edge is gone.
      if (c.cls == VertexClass::kCurve) {
        std::vector<uint64_t> moved;
        for (const Tet& nt : c.new_tets)
          for (int32_t x : nt)
            if (x != c.target && iface.is_curve_edge(c.vertex, x)) moved.push_back(EdgeKey(x, c.target));
        for (const Tet& ot : c.new_tets)
          for (int32_t x : ot) iface.curve_edges.erase(EdgeKey(c.vertex, x));
        iface.curve_edges.erase(EdgeKey(c.vertex, c.target));
        for (uint64_t k : moved) iface.curve_edges.insert(k);
      }
      for (auto [l, dv] : c.volume_delta) budget.Apply(l, dv);
      --in_use;
    } else {
      iface.vertex_class.push_back(c.cls);
      records.PushCopyOf(c.parent, c.cls);
      if (c.parent < 0 && c.curve >= 0) records.curve.back() = c.curve, records.hint.back() = c.curve_hint;
      if (c.parent < 0 && c.patch >= 0) records.patch.back() = c.patch, records.hint.back() = c.patch_hint;
      // (An insertion off its split edge, on the input patch, moves the interface.)
      for (auto [l, dv] : c.volume_delta) budget.Apply(l, dv);
      if (c.cls == VertexClass::kCurve) {
        iface.curve_edges.erase(EdgeKey(c.split_a, c.split_b));
        iface.curve_edges.insert(EdgeKey(c.split_a, c.vertex));
        iface.curve_edges.insert(EdgeKey(c.vertex, c.split_b));
      }
      ++in_use;
    }
    ++counters[refinement::VertexOpName(c.op, c.cls)];
    return absl::OkStatus();
  };

  // Bad tets are taken in batches of kBatch, in the serial order. The batch's tets are first
  // evaluated side by side against the mesh as it is; then, one at a time in the order, an
  // evaluation is applied if what it replaces is still there unchanged, and redone otherwise
  // (as it is when a tet's own vertices changed before its turn and it had found nothing).
  // The batches do not depend on the thread count, so neither does the result. Large batches:
  // every batch waits for its slowest thread, and on a busy machine that is one descheduled
  // for a time slice (on poly52_medium at load 5, batches of 64 took 2x the CPU of serial
  // evaluation, of 2048 1.1x); about 1 in 10 evaluations is redone at this size.
  constexpr size_t kBatch = 2048;
  const int threads = std::max(1, options.threads > 0 ? options.threads : omp_get_max_threads());
  std::vector<Evaluator> evaluators(threads);
  GainfulThreads who(threads);  // who evaluates a batch (GainfulThreads: only who, not what)
  // Runs eval(evaluator, k) for k in [0, n) side by side on the threads `who` gives, each thread
  // with its own evaluator and its own trial vertex in a slot past the mesh's vertices (8 apart:
  // not on one cache line). An exception (std::bad_alloc) is rethrown here once the slots are
  // taken back, as the evaluations throw it when run at their turn.
  auto side_by_side = [&](size_t n, const auto& eval) {
    const size_t np = mesh.points.size();
    mesh.points.resize(np + 8 * threads, Vec3::Zero());
    FirstException ex;
    who.BlockStarts();
    double cpu = 0;  // the threads' own CPU seconds in the loop (not their wait at its end)
#pragma omp parallel num_threads(who.threads()) reduction(+ : cpu)
    {
      const double cpu0 = ThreadCpuSeconds();
      Evaluator& ev = evaluators[omp_get_thread_num()];
      ev.vctx.trial = int32_t(np) + 8 * omp_get_thread_num();
      ev.vctx.trial_points = &mesh.points;
#pragma omp for schedule(dynamic, 1) nowait
      for (size_t k = 0; k < n; ++k) ex.Run([&] { eval(ev, k); });
      ev.vctx.trial = -1;
      cpu += ThreadCpuSeconds() - cpu0;
    }
    mesh.points.resize(np);
    who.BlockEnded(cpu);
    ex.RethrowIfAny();
  };
  for (Evaluator& ev : evaluators) ev.vctx = vctx;
  std::vector<Evaluation> ahead(kBatch);
  std::vector<uint8_t> has_ahead(kBatch, 0);
  std::vector<int32_t> todo;
  Evaluation now;
  std::vector<int32_t> order;
  absl::Status status;
  int64_t attempts = 0;
  // The sweeps' CPU time (every thread's): a figure that a busy machine does not inflate the
  // way it does the wall-clock ms_* ones.
  const int64_t cpu0 = CpuMicros();
  for (int pass = 1; pass <= options.passes && status.ok(); ++pass) {
    counters["passes"] = pass;
    order.clear();
    for (int32_t t = 0; t < m.num_slots(); ++t)
      if (m.alive(t) && m.quality(t) < options.quality_threshold) order.push_back(t);
    std::sort(order.begin(), order.end(), [&](int32_t x, int32_t y) {
      return m.quality(x) < m.quality(y) || (m.quality(x) == m.quality(y) && x < y);
    });
    int64_t done = 0;
    for (size_t b0 = 0; b0 < order.size() && status.ok(); b0 += kBatch) {
      const size_t b1 = std::min(order.size(), b0 + kBatch);
      const int64_t ops0 = ops;
      todo.clear();
      for (size_t i = b0; i < b1; ++i) {
        const int32_t t = order[i];
        has_ahead[i - b0] = 0;
        if (m.alive(t) && m.quality(t) < options.quality_threshold && !skippable(t))
          todo.push_back(int32_t(i - b0));
      }
      {
        const bool allow = options.insertion && in_use < options.max_vertices;
        side_by_side(todo.size(), [&](Evaluator& ev, size_t k) {
          const int32_t i = todo[k];
          EvaluateTet(m, fctx, options, allow, order[b0 + i], ev, &ahead[i]);
          has_ahead[i] = 1;
        });
      }
      for (size_t i = b0; i < b1; ++i) {
        const int32_t t = order[i];
        if (!m.alive(t) || !(m.quality(t) < options.quality_threshold)) continue;
        if ((attempts++ & 31) == 0 && cancelled && cancelled()) {
          status = absl::CancelledError(absl::StrFormat("refinement: cancelled in pass %d", pass));
          break;
        }
        if (skippable(t)) {
          ++counters["skipped"];
          continue;
        }
        const double q0 = m.quality(t);
        const bool allow = options.insertion && in_use < options.max_vertices;
        // (An evaluation of the tet that was in this slot at the batch's start, if any.)
        Evaluation* e = has_ahead[i - b0] && slot_stamp[t] <= ops0 ? &ahead[i - b0] : nullptr;
        int64_t as_of = ops0;
        if (e != nullptr && e->allow_insertion == allow) {
          const bool found = e->best > q0 + kMargin;
          if (found ? !still_applies(*e, ops0) : !unchanged_since(t, ops0)) e = nullptr;
        } else {
          e = nullptr;
        }
        if (e == nullptr) {
          EvaluateTet(m, fctx, options, allow, t, evaluators[0], &now);
          e = &now;
          as_of = ops;
          ++counters["evaluated_again"];
        }
        if (!(e->best > q0 + kMargin)) {
          tried_at[t] = as_of;
          continue;
        }
        if (!e->vertex_op) {
          const Candidate& flip = e->flip;
          touched(flip.old_tets.data(), flip.n_old);
          absl::Status s = m.Replace(flip.old_tets.data(), flip.n_old, flip.new_tets.data(),
                                     flip.new_labels.data(), flip.n_new, slots.data(),
                                     flip.uncovered_become_exterior);
          fresh(flip.n_new);
          if (!s.ok()) {
            status = absl::InternalError(absl::StrCat("refinement: ", topology::OpName(flip.op), ": ", s.message()));
            break;
          }
          for (int k = 0; k < flip.n_vol; ++k) budget.Apply(flip.vol_label[k], flip.vol_delta[k]);
          ++counters[topology::OpName(flip.op)];
          ++done;
          continue;
        }
        status = apply_vertex_op(e->vc, e == &now);
        if (!status.ok()) break;
        ++done;
      }
    }
    if (done == 0) break;
  }
  // Wedge division for the tets the passes left over 140 deg or under Q 0.3 (its costly cavity
  // search only for them), worst first. As in the sweep: in batches, evaluated side by side
  // against the mesh as the batch starts, then applied one at a time in the order, each only if
  // the tets it replaces are still there unchanged (evaluated again at its turn otherwise, and
  // when it found nothing and one of the tet's vertices changed), so the result does not depend
  // on the thread count.
  if (status.ok() && options.wedge_division && options.insertion) {
    const double max_angle = 140.0 * M_PI / 180.0;
    auto misses = [&](int32_t t) {
      if (!m.alive(t) || !(m.quality(t) < options.insertion_threshold)) return false;
      const Tet& v = m.tet(t);
      const auto& p = m.points();
      return LiuJoeQ(p[v[0]], p[v[1]], p[v[2]], p[v[3]]) < topology::kTargetQ ||
             DihedralMinMax(p[v[0]], p[v[1]], p[v[2]], p[v[3]]).max > max_angle;
    };
    order.clear();
    for (int32_t t = 0; t < m.num_slots(); ++t)
      if (misses(t)) order.push_back(t);
    std::sort(order.begin(), order.end(), [&](int32_t x, int32_t y) {
      return m.quality(x) < m.quality(y) || (m.quality(x) == m.quality(y) && x < y);
    });
    counters["wedge_candidates"] = int64_t(order.size());
    if (order.size() > kMaxWedgeCandidates) order.resize(kMaxWedgeCandidates);
    const auto wedge_t0 = std::chrono::steady_clock::now();
    std::vector<VertexCandidate> found(std::min(order.size(), kBatch));
    std::vector<uint8_t> has_found(found.size(), 0);
    VertexCandidate again;
    auto evaluate = [&](refinement::VertexOpContext& ctx, int32_t t, VertexCandidate* c) {
      ctx.allow_insertion = true;
      ctx.bound = m.quality(t) + kMargin;
      return refinement::EvalWedgeDivision(ctx, m, t, kMargin, c);
    };
    refinement::InputPatches patches = options.patches;
    // (Read while the batch is evaluated; the records grow only when operations are applied.)
    patches.of_vertex = [&records](int32_t v, int32_t* hint) {
      *hint = records.hint[v];
      return records.cls[v] == VertexClass::kSurface ? records.patch[v] : -1;
    };
    for (Evaluator& ev : evaluators) ev.vctx.patches = patches;
    bool full = false;
    for (size_t b0 = 0; b0 < order.size() && status.ok() && !full; b0 += kBatch) {
      const size_t b1 = std::min(order.size(), b0 + kBatch);
      const int64_t ops0 = ops;
      side_by_side(b1 - b0, [&](Evaluator& ev, size_t k) {
        const int32_t t = order[b0 + k];
        has_found[k] = misses(t) && evaluate(ev.vctx, t, &found[k]);
      });
      for (size_t i = b0; i < b1; ++i) {
        const int32_t t = order[i];
        if (in_use >= options.max_vertices) {
          full = true;
          break;
        }
        if ((attempts++ & 31) == 0 && cancelled && cancelled()) {
          status = absl::CancelledError("refinement: cancelled in wedge division");
          break;
        }
        if (!misses(t)) continue;  // replaced, or its slot reused, by an earlier division
        VertexCandidate* c = nullptr;
        bool now_evaluated = false;
        if (slot_stamp[t] <= ops0 && has_found[i - b0]) {
          c = &found[i - b0];
          for (int32_t x : c->old_tets)
            if (!m.alive(x) || slot_stamp[x] > ops0) c = nullptr;
          if (c != nullptr)
            for (auto [l, dv] : c->volume_delta)
              if (!budget.Allows(l, dv)) c = nullptr;
        } else if (slot_stamp[t] <= ops0 && unchanged_since(t, ops0)) {
          continue;  // found nothing, and nothing of it changed since
        }
        if (c == nullptr) {
          ++counters["wedge_evaluated_again"];
          if (!evaluate(evaluators[0].vctx, t, &again)) continue;
          c = &again;
          now_evaluated = true;
        }
        status = apply_vertex_op(*c, now_evaluated);
        if (!status.ok()) break;
        ++counters["wedge_divisions"];
      }
    }
    counters["ms_wedge"] = std::chrono::duration_cast<std::chrono::milliseconds>(
                               std::chrono::steady_clock::now() - wedge_t0)
                               .count();
  }
  counters["cpu_ms_sweeps"] = (CpuMicros() - cpu0) / 1000;
  counters["attempts"] = attempts;
  // Summed over the threads.
  static const char* kKindName[kKinds] = {"ms_flips", "ms_split", "ms_contract", "ms_face", "ms_cavity"};
  for (int k = 0; k < kKinds; ++k) {
    int64_t total = 0;
    for (const Evaluator& ev : evaluators) total += ev.ns[k];
    counters[kKindName[k]] = total / 1000000;
  }
  // Vertices made and then removed stay in `iface` / `records` until renumbered.
  m.Compact(mesh, neighbors_out);
  RenumberVertices(mesh, iface, records);
  counters["vertices_after"] = int64_t(mesh.points.size());
  if (!status.ok()) return status;
  return report;
}

}  // namespace tetflow
