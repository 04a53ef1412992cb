#include "core/refinement/refinement.h"

#include <algorithm>
#include <chrono>

#include <sys/resource.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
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

int64_t ThreadCpuMicros() {
  rusage u{};
  if (getrusage(RUSAGE_THREAD, &u) != 0) return 0;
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
  vctx.allow_contraction = options.contraction;
  vctx.interface_operations = options.interface_operations;

  int64_t in_use = int64_t(n0);
  // As in the flips' sweep: a tet evaluated in vain is not evaluated again until an operation
  // touches one of its vertices (`vertex_stamp`: the number of the last operation whose cavity
  // had the vertex; `tried_at[t]`: the operation count when t was last evaluated in vain).
  int64_t ops = 0;
  std::vector<int64_t> vertex_stamp(n0, 0);
  std::vector<int64_t> tried_at(m.num_slots(), -1);
  std::vector<int32_t> slots(topology::kMaxCavity);
  auto touched = [&](const int32_t* old_tets, int n_old) {
    ++ops;
    for (int i = 0; i < n_old; ++i)
      for (int32_t v : m.tet(old_tets[i])) vertex_stamp[v] = ops;
  };
  auto fresh = [&](int n_new) {
    if (size_t(m.num_slots()) > tried_at.size()) tried_at.resize(m.num_slots(), -1);
    if (m.points().size() > vertex_stamp.size()) vertex_stamp.resize(m.points().size(), ops);
    for (int i = 0; i < n_new; ++i) tried_at[slots[i]] = -1;
  };
  std::vector<int32_t> order;
  Candidate flip;
  VertexCandidate vc, best_vc;
  topology::EdgeRing ring;
  absl::Status status;
  int64_t attempts = 0;
  // Time spent per kind of evaluation (reported as ms_* counters, for the benchmarks).
  enum Kind { kFlips, kSplit, kContract, kFace, kCavity, kKinds };
  int64_t ns[kKinds] = {};
  using Clock = std::chrono::steady_clock;
  auto clock_at = Clock::now();
  auto lap = [&](Kind k) {
    const auto now = Clock::now();
    ns[k] += std::chrono::duration_cast<std::chrono::nanoseconds>(now - clock_at).count();
    clock_at = now;
  };
  // The sweeps' CPU time (they run on this thread alone): a figure that a busy machine does
  // not inflate the way it does the wall-clock ms_* ones.
  const int64_t cpu0 = ThreadCpuMicros();
  for (int pass = 1; pass <= options.passes && status.ok(); ++pass) {
    counters["passes"] = pass;
    order.clear();
    for (int32_t t = 0; t < m.num_slots(); ++t)
      if (m.alive(t) && m.quality(t) < options.quality_threshold) order.push_back(t);
    std::sort(order.begin(), order.end(), [&](int32_t x, int32_t y) {
      return m.quality(x) < m.quality(y) || (m.quality(x) == m.quality(y) && x < y);
    });
    int64_t done = 0;
    for (int32_t t : order) {
      if (!m.alive(t) || !(m.quality(t) < options.quality_threshold)) continue;
      if ((attempts++ & 31) == 0 && cancelled && cancelled()) {
        status = absl::CancelledError(absl::StrFormat("refinement: cancelled in pass %d", pass));
        break;
      }
      if (tried_at[t] >= 0) {
        const Tet& v = m.tet(t);
        if (vertex_stamp[v[0]] <= tried_at[t] && vertex_stamp[v[1]] <= tried_at[t] &&
            vertex_stamp[v[2]] <= tried_at[t] && vertex_stamp[v[3]] <= tried_at[t]) {
          ++counters["skipped"];
          continue;
        }
      }
      const double q0 = m.quality(t);
      // Vertices are a budget: spent only on tets that miss the targets.
      vctx.allow_insertion = options.insertion && in_use < options.max_vertices &&
                             q0 < options.insertion_threshold;
      clock_at = Clock::now();
      topology::BestOperation(fctx, t, &flip);
      lap(kFlips);
      double best = flip.op != topology::Op::kNone ? flip.min_q : kRefused;
      bool vertex_op = false;
      // Only a candidate above both the best so far and q0 + kMargin can be applied: the
      // evaluators are told so (vctx.bound) and may stop early.
      vctx.bound = std::max(best, q0 + kMargin);
      auto consider = [&](bool ok) {
        if (ok && vc.min_q > best) {
          best = vc.min_q;
          std::swap(best_vc, vc);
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
      for (int k = 0; k < 6; ++k) {
        const auto& e = kTetEdges[k];
        if (len[k] >= mean && topology::WalkEdgeRing(m, t, e[0], e[1], &ring))
          consider(refinement::EvalEdgeSplit(vctx, m, ring, &vc));
        lap(kSplit);
        if (len[k] <= mean) {
          consider(refinement::EvalContraction(vctx, m, t, tv[e[0]], tv[e[1]], &vc));
          consider(refinement::EvalContraction(vctx, m, t, tv[e[1]], tv[e[0]], &vc));
        }
        lap(kContract);
      }
      for (int f = 0; f < 4; ++f) consider(refinement::EvalFaceSplit(vctx, m, t, f, &vc));
      lap(kFace);
      if (options.cavity_insertion) {
        consider(refinement::EvalCavityInsertion(vctx, m, t, -1, &vc));
        for (int f = 0; f < 4; ++f) consider(refinement::EvalCavityInsertion(vctx, m, t, f, &vc));
      }
      lap(kCavity);
      if (!(best > q0 + kMargin)) {
        tried_at[t] = ops;
        continue;
      }
      if (!vertex_op) {
        touched(flip.old_tets.data(), flip.n_old);
        absl::Status s = m.Replace(flip.old_tets.data(), flip.n_old, flip.new_tets.data(),
                                   flip.new_labels.data(), flip.n_new, slots.data(),
                                   flip.uncovered_become_exterior);
        fresh(flip.n_new);
        if (!s.ok()) {
          status = absl::InternalError(absl::StrCat("refinement: ", topology::OpName(flip.op), ": ", s.message()));
          break;
        }
        for (int i = 0; i < flip.n_vol; ++i) budget.Apply(flip.vol_label[i], flip.vol_delta[i]);
        ++counters[topology::OpName(flip.op)];
        ++done;
        continue;
      }
      const VertexCandidate& c = best_vc;
      if (c.op != VertexOp::kContraction) {
        const int32_t nv = m.AddVertex(c.point);
        if (nv != c.vertex) {
          status = absl::InternalError("refinement: the inserted vertex changed index");
          break;
        }
      }
      touched(c.old_tets.data(), int(c.old_tets.size()));
      absl::Status s = m.Replace(c.old_tets.data(), int(c.old_tets.size()), c.new_tets.data(),
                                 c.new_labels.data(), int(c.new_tets.size()), slots.data());
      fresh(int(c.new_tets.size()));
      if (!s.ok()) {
        if (c.op != VertexOp::kContraction) m.RemoveLastVertex();
        status = absl::InternalError(
            absl::StrCat("refinement: ", refinement::VertexOpName(c.op, c.cls), ": ", s.message()));
        break;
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
        if (c.cls == VertexClass::kCurve) {
          iface.curve_edges.erase(EdgeKey(c.split_a, c.split_b));
          iface.curve_edges.insert(EdgeKey(c.split_a, c.vertex));
          iface.curve_edges.insert(EdgeKey(c.vertex, c.split_b));
        }
        ++in_use;
      }
      ++counters[refinement::VertexOpName(c.op, c.cls)];
      ++done;
    }
    if (done == 0) break;
  }
  counters["cpu_ms_sweeps"] = (ThreadCpuMicros() - cpu0) / 1000;
  counters["attempts"] = attempts;
  static const char* kKindName[kKinds] = {"ms_flips", "ms_split", "ms_contract", "ms_face", "ms_cavity"};
  for (int k = 0; k < kKinds; ++k) counters[kKindName[k]] = ns[k] / 1000000;
  // Vertices made and then removed stay in `iface` / `records` until renumbered.
  m.Compact(mesh, neighbors_out);
  RenumberVertices(mesh, iface, records);
  counters["vertices_after"] = int64_t(mesh.points.size());
  if (!status.ok()) return status;
  return report;
}

}  // namespace tetflow
