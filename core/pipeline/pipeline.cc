// Improve(): the paper's order (§3: curves, patches, interior, topology) for a number of outer
// iterations, reporting after every step.
#include "core/pipeline/pipeline.h"
#include "core/pipeline/untangle_step.h"

#include "core/mesh/file_triangles.h"

#include <omp.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <map>
#include <optional>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/geometry/move_guard.h"
#include "core/geometry/steps.h"
#include "core/geometry/triangle_figures.h"
#include "core/interfaces/interface_structure.h"
#include "core/interfaces/staircase.h"
#include "core/mesh/adjacency.h"
#include "core/quality/cancellable_stats.h"
#include "core/quality/tet_quality.h"
#include "core/refinement/refinement.h"
#include "core/topology/flip_measure.h"
#include "core/topology/topology.h"

namespace tetflow {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Aggressive mode's progress: how many tets miss the targets (topology::TargetsMeasure < 1),
// the lowest targets measure, the lowest min(Q, S) (topology::DihedralScore: default mode's
// polish measure, which still tells meshes apart where both meet the targets), and the lowest
// of each target's own term (TargetsMeasure's three: Q / 0.3, sin of the min dihedral / sin 25
// deg, sin of the max dihedral / sin 140 deg).
struct TargetsFigure {
  int64_t missing = 0;
  double worst = 1e300;
  double worst_balanced = 1e300;
  std::array<double, 3> worst_term = {1e300, 1e300, 1e300};
};
TargetsFigure MeasureTargets(const SegmentedMesh& m) {
  const int64_t n = int64_t(m.tets.size());
  int64_t missing = 0;
  double worst = 1e300, balanced = 1e300, q_term = 1e300, min_term = 1e300, max_term = 1e300;
#pragma omp parallel for schedule(static) reduction(+ : missing) \
    reduction(min : worst, balanced, q_term, min_term, max_term)
  for (int64_t t = 0; t < n; ++t) {
    const Tet& v = m.tets[t];
    const Vec3 &a = m.points[v[0]], &b = m.points[v[1]], &c = m.points[v[2]], &d = m.points[v[3]];
    const double q = TetQ(m, size_t(t));
    // TargetsMeasure is the least of the three terms, 0 where they cannot be measured.
    std::array<double, 3> term = {q / topology::kTargetQ, 0.0, 0.0};
    const bool measured = topology::TargetsTerms(a, b, c, d, q, &term);
    const double x = measured ? std::min({term[0], term[1], term[2]}) : 0.0;
    missing += x < 1.0;
    worst = std::min(worst, x);
    balanced = std::min(balanced, q > 0 ? topology::DihedralScore(a, b, c, d, q) : q);
    q_term = std::min(q_term, term[0]);
    min_term = std::min(min_term, term[1]);
    max_term = std::min(max_term, term[2]);
  }
  return {missing, worst, balanced, {q_term, min_term, max_term}};
}

// Whether mesh figure `a` is below `b` for aggressive mode: the three targets' worst terms
// (each capped at 1: above it the target is met), lowest first, compared in turn; where the
// lowest are the same within kSameTerm (as where an input wedge pins the smallest angle in both)
// the next lowest decide, and so on. Where all are, a lower worst min(Q, S); where equal, more
// tets missing the targets. (The lowest alone lets a mesh pinned at a wedge lose Q and the max
// angle elsewhere.)
bool BelowForTargets(const TargetsFigure& a, const TargetsFigure& b) {
  constexpr double kSameTerm = 1e-3;  // measure units: 0.03 deg at 10 deg, 0.0003 of Q
  std::array<double, 3> ta = a.worst_term, tb = b.worst_term;
  for (double& x : ta) x = std::min(x, 1.0);
  for (double& x : tb) x = std::min(x, 1.0);
  std::sort(ta.begin(), ta.end());
  std::sort(tb.begin(), tb.end());
  for (int i = 0; i < 3; ++i)
    if (std::abs(ta[i] - tb[i]) > kSameTerm) return ta[i] < tb[i];
  if (a.worst_balanced != b.worst_balanced) return a.worst_balanced < b.worst_balanced;
  return a.missing > b.missing;
}

void TriangleFigures(const SegmentedMesh& m, const std::vector<Tri>& tris, StepReport* r) {
  TriangleFigureSet f = MeasureTriangleFigures(m.points, tris);
  r->triangle_angle_histogram = std::move(f.angle_histogram);
  if (tris.empty()) return;
  r->triangle_q_min = f.q_min;
  r->triangle_q_avg = f.q_avg;
  r->triangle_angle_min = f.angle_min;
  r->triangle_angle_max = f.angle_max;
}

}  // namespace

nlohmann::json StepReportToJson(const StepReport& r, bool with_histograms) {
  nlohmann::json j;
  j["step"] = r.step;
  j["iteration"] = r.iteration;
  j["elapsed_seconds"] = r.elapsed_seconds;
  j["step_seconds"] = r.step_seconds;
  j["stats"] = StatsToJson(r.stats, with_histograms);
  nlohmann::json drift = nlohmann::json::object();
  for (auto [l, d] : r.volume_drift) drift[absl::StrCat(l)] = d;
  j["volume_drift"] = drift;
  j["max_volume_drift"] = r.max_volume_drift;
  j["max_displacement"] = r.max_displacement;
  j["max_interface_distance_over_h"] = r.max_interface_distance;
  j["counters"] = r.counters;
  j["surface_only"] = r.surface_only;
  j["triangle_q_min"] = r.triangle_q_min;
  j["triangle_q_avg"] = r.triangle_q_avg;
  j["triangle_angle_min"] = r.triangle_angle_min;
  j["triangle_angle_max"] = r.triangle_angle_max;
  if (with_histograms) j["triangle_angle_histogram"] = r.triangle_angle_histogram;
  return j;
}

std::string StepReportOneLine(const StepReport& r) {
  std::string head = absl::StrFormat("[%2d] %-22s %7.2fs ", r.iteration, r.step, r.step_seconds);
  if (r.surface_only)
    return absl::StrCat(head, absl::StrFormat("tri Q min %.4f avg %.4f  angles %.2f..%.2f  ",
                                              r.triangle_q_min, r.triangle_q_avg, r.triangle_angle_min,
                                              r.triangle_angle_max),
                        absl::StrFormat("disp %.3g  iface dist %.3fh", r.max_displacement,
                                        r.max_interface_distance));
  return absl::StrCat(head, StatsOneLine(r.stats),
                      absl::StrFormat("  dV %.2e  disp %.3g  iface dist %.3fh", r.max_volume_drift,
                                      r.max_displacement, r.max_interface_distance));
}

// The highest dihedral floor (degrees): the min dihedral angle of aggressive mode's targets.
constexpr double kDihedralFloorCap = 25.0;
// The highest Q floor: the min Q of aggressive mode's targets plus a margin of 0.05.
constexpr double kQFloorCap = 0.35;

absl::StatusOr<ImproveResult> Improve(SegmentedMesh& mesh, const ImproveOptions& options,
                                      const StepCallback& on_step, const CancelCheck& cancelled) {
  if (absl::Status s = ValidateImproveOptions(options); !s.ok()) return s;
  const auto t_start = Clock::now();
  const bool surface_only = mesh.is_surface_only();
  if (!surface_only && mesh.tets.empty())
    return absl::InvalidArgumentError("Improve: the mesh has neither tetrahedra nor triangles");
  if (!surface_only && mesh.labels.size() != mesh.tets.size())
    return absl::InvalidArgumentError(absl::StrCat("Improve: ", mesh.labels.size(), " labels for ",
                                                   mesh.tets.size(), " tets"));
  // Tangled input: refused, or untangled first with options.untangle (core/pipeline/untangle_step.h).
  if (absl::Status s = UntangleStep(mesh, options, on_step, cancelled); !s.ok()) return s;

  const int threads = options.threads > 0 ? options.threads : omp_get_max_threads();
  // Every parallel loop of the engine uses `threads`, also those that do not name it (statistics,
  // adjacency): this thread's default for the call, put back on return.
  struct ThreadDefault {
    int saved = omp_get_max_threads();
    explicit ThreadDefault(int n) { omp_set_num_threads(n); }
    ~ThreadDefault() { omp_set_num_threads(saved); }
  } thread_default(threads);
  // Surface-only meshes: no move may lower a vertex's worst triangle (floor 1); the triangles are
  // the mesh there, not the boundary of tets that the interior step repairs.
  // Cancellation: polled in the set-up (between its phases and within its long loops), between
  // colours of every sweep (well under a second each) and between steps; once it answered true,
  // it stays true.
  bool was_cancelled = false;
  const std::function<bool()> poll = [&]() {
    if (!was_cancelled && cancelled && cancelled()) was_cancelled = true;
    return was_cancelled;
  };
  TetNeighbors neighbors;
  auto made = MakeGeomContext(mesh, options.feature_angle, 0, surface_only ? 1.0 : options.quality_floor,
                              threads, poll, surface_only ? nullptr : &neighbors);
  if (!made.ok()) {
    if (was_cancelled) return absl::CancelledError("Improve: cancelled while setting up; the mesh is unchanged");
    return made.status();
  }
  GeomContext ctx = std::move(*made);
  ctx.mesh = &mesh;
  ctx.cancelled = poll;
  // Per vertex, its class in the input (new vertices of aggressive mode: what they were made as).
  std::vector<VertexClass> input_class = ctx.iface.vertex_class;
  // The input's patches (ctx.original numbers its patches as these), for aggressive mode.
  const std::vector<InterfaceStructure::Patch> input_patches = ctx.iface.patches;
  // And its smallest material wedge, where under 25.5 deg: there no mesh that keeps the curve
  // reaches the 25 deg target, and aggressive mode's last steps aim at 0.5 deg under it.
  const double input_wedge = options.mode == "aggressive" && !surface_only
                                 ? SmallestMaterialWedge(mesh, neighbors, 25.5)
                                 : 180.0;

  ImproveResult result;
  auto initial = ComputeStats(mesh, surface_only ? nullptr : &neighbors, poll);
  if (!initial.ok()) return absl::CancelledError("Improve: cancelled while setting up; the mesh is unchanged");
  QualityStats stats = *std::move(initial);
  result.initial = stats;
  // The moves' dihedral floor (options.keep_min_dihedral): the input's smallest dihedral angle,
  // at most kDihedralFloorCap (a perfect voxel grid's 45 deg would leave fairing no room); under
  // 1 deg the Q guard refuses such tets already.
  if (!surface_only && options.keep_min_dihedral && stats.dihedral_min >= 1.0)
    ctx.dihedral_floor_cos = std::cos(std::min(stats.dihedral_min, kDihedralFloorCap) * M_PI / 180.0);
  // Likewise Q: an input whose worst tet is above the floor keeps it (at most kQFloorCap).
  if (!surface_only && options.keep_min_dihedral)
    ctx.q_floor = std::max(ctx.q_floor, std::min(stats.q_min, kQFloorCap));
  // h: the input mean edge length (tet edges; interface edges for surface-only meshes).
  if (surface_only) {
    double sum = 0;
    for (const Tri& t : ctx.iface.triangles)
      for (int k = 0; k < 3; ++k) sum += (mesh.points[t[k]] - mesh.points[t[(k + 1) % 3]]).norm();
    ctx.h = ctx.iface.triangles.empty() ? 1 : sum / (3.0 * double(ctx.iface.triangles.size()));
  } else {
    ctx.h = stats.edge_length_mean > 0 ? stats.edge_length_mean : 1;
  }
  // Vertices are kept within 0.36 of the allowed distance: vertices also slide along the patch,
  // and on curved parts (poly52's rounded cube edges) the chords between slid vertices add about
  // as much again to the triangle-sampled Hausdorff distance that judges the interfaces, and the
  // topology step's thin-wedge flips add their gap on top. With 0.4 (exactly 0.4 x 0.3 h = 0.12 h
  // per vertex) meshq measured 0.28 h on poly52_small and once 0.30008 h, past the 0.3 h bound;
  // 0.36 (0.108 h) measured 0.24 h there and 0.21 h on poly52_medium: a 20 % margin for inputs
  // we have not seen. (`check-improve` on the corpus: 6 of 8 files pass with 0.36, 5 with 0.4.)
  ctx.max_distance = 0.36 * options.max_interface_distance * ctx.h;
  const std::map<int32_t, double> input_volume = LabelVolumeMap(mesh);
  // The largest relative change of a label's volume against the input, |V - V0| / |V0|.
  auto max_drift = [&]() {
    const auto vol = LabelVolumeMap(mesh);
    double worst = 0;
    for (auto [l, v0] : input_volume)
      if (v0 != 0) worst = std::max(worst, std::abs(vol.at(l) - v0) / std::abs(v0));
    return worst;
  };
  const std::vector<Vec3> input_points = mesh.points;

  // Each vertex's distance is kept with the position it was measured at: a step moves few
  // vertices, and the projection onto the input is the dear part of a report. Cleared where the
  // vertices' records change (aggressive mode's refinement).
  std::vector<double> distance_of;
  std::vector<Vec3> distance_at;
  auto interface_distance = [&]() {
    const int64_t n = int64_t(mesh.points.size());
    if (int64_t(distance_of.size()) != n) {
      distance_of.assign(n, -1);
      distance_at.assign(n, Vec3::Zero());
    }
    double worst = 0;  // a maximum: the same whatever the thread count
#pragma omp parallel for schedule(dynamic, 512) num_threads(threads) reduction(max : worst)
    for (int64_t v = 0; v < n; ++v) {
      const VertexClass c = input_class[v];
      if (c != VertexClass::kSurface && c != VertexClass::kCurve) continue;
      if (distance_of[v] < 0 || distance_at[v] != mesh.points[v]) {
        int32_t hint = ctx.hint[v];
        const Vec3 q = c == VertexClass::kSurface
                           ? ctx.original.ClosestOnPatch(ctx.orig_patch[v], mesh.points[v], &hint)
                           : ctx.original.ClosestOnCurve(ctx.orig_curve[v], mesh.points[v], &hint);
        distance_of[v] = (q - mesh.points[v]).norm();
        distance_at[v] = mesh.points[v];
      }
      worst = std::max(worst, distance_of[v]);
    }
    return worst / ctx.h;
  };

  auto report = [&](const std::string& step, int iteration, double step_seconds, const StepOutcome* o) {
    StepReport r;
    r.step = step;
    r.iteration = iteration;
    r.step_seconds = step_seconds;
    r.surface_only = surface_only;
    r.stats = stats;
    if (!surface_only) {
      const auto vol = LabelVolumeMap(mesh);
      for (auto [l, v0] : input_volume) {
        auto it = vol.find(l);
        const double v = it == vol.end() ? 0 : it->second;
        const double d = v0 != 0 ? (v - v0) / std::abs(v0) : 0;
        r.volume_drift[l] = d;
        r.max_volume_drift = std::max(r.max_volume_drift, std::abs(d));
      }
    }
    if (o) {
      r.max_displacement = o->max_displacement;
      r.counters = o->counters;
    } else if (step == "final") {
      r.max_displacement = MaxDisplacement(input_points, mesh.points);
    }
    r.max_interface_distance = interface_distance();
    TriangleFigures(mesh, ctx.iface.triangles, &r);
    r.elapsed_seconds = Seconds(t_start, Clock::now());
    ++result.steps;
    if (on_step) on_step(r);
  };

  // Staircase input (a labeled voxel grid split into tets) gets patch fairing even when it is off.
  StepOutcome input_outcome;
  bool patch_fairing = options.patch_fairing;
  bool staircase = false;
  if (!surface_only) {
    const StaircaseMeasure stair = MeasureStaircase(mesh.points, ctx.iface);
    input_outcome.counters["interface_patch_edges"] = stair.patch_edges;
    input_outcome.counters["interface_folded_edges"] = stair.folded_edges;
    staircase = options.staircase_detection && stair.fraction() >= kStaircaseFraction;
    input_outcome.counters["staircase_input"] = staircase;
    patch_fairing = patch_fairing || staircase;
  }
  report("input", 0, 0, &input_outcome);

  // Runs one geometric step; reverts it when it would take a label's volume past the budget.
  auto run_step = [&](const std::string& name, int iteration, const std::function<StepOutcome()>& fn) -> bool {
    if (ctx.cancelled()) return false;
    const auto t0 = Clock::now();
    const std::vector<Vec3> before = mesh.points;
    StepOutcome o = fn();
    if (!surface_only) {
      if (max_drift() > 0.9 * options.max_volume_change) {
        mesh.points = before;
        o.counters["reverted_for_volume"] = 1;
        o.max_displacement = 0;
      }
    }
    stats = ComputeStats(mesh, surface_only ? nullptr : &neighbors);
    report(name, iteration, Seconds(t0, Clock::now()), &o);
    return !o.cancelled && !ctx.cancelled();
  };

  // Every label's volume back to the input's: surface vertices shifted along the volume gradient,
  // within the interface bound, each move accepted as `acceptance` says.
  auto correct_volumes = [&](int iteration, Acceptance acceptance) {
    return run_step("volume_correction", iteration, [&] {
      StepOutcome vo;
      const std::vector<Vec3> before = mesh.points;
      vo.counters["moves_refused"] = LabelVolumeCorrection(ctx, input_volume, 5, acceptance);
      vo.max_displacement = MaxDisplacement(before, mesh.points);
      return vo;
    });
  };

  InteriorOptions io;
  io.iterations = options.interior_iterations;
  io.objective = options.interior_objective;
  io.measure = options.interior_measure;
  io.move_interface = options.interior_move_interface;
  io.target_quality = options.interior_target_quality;

  double prev_qmin = stats.q_min;
  int64_t prev_bad = stats.q_bins[0];
  bool ok = true;
  // Aggressive mode fairs curves only on staircase input: on smooth mesher output the flow
  // narrows the material wedges at curves (gmsh_multi_small: smallest wedge 25.5 -> 24.3 deg),
  // and the wedge bounds the min dihedral that aggressive mode reaches for.
  const bool aggressive = options.mode == "aggressive" && !surface_only && options.topology;
  const bool curve_fairing = options.curve_fairing && (!aggressive || staircase);
  // One round: the geometric steps in the paper's order, then the topology step.
  auto run_round = [&](int it) {
    if (ok && curve_fairing && options.curve_fairing_iterations > 0)
      ok = run_step("curve_fairing", it, [&] {
        return CurveFairing(ctx, options.curve_fairing_iterations, options.curve_fairing_step);
      });
    if (ok && options.curve_regularization && options.curve_regularization_iterations > 0)
      ok = run_step("curve_regularization", it, [&] {
        return CurveRegularization(ctx, options.curve_regularization_iterations,
                                   options.curve_regularization_step, options.local_h);
      });
    if (ok && patch_fairing && options.patch_fairing_iterations > 0)
      ok = run_step("patch_fairing", it, [&] {
        return PatchFairing(ctx, options.patch_fairing_iterations, options.patch_fairing_step);
      });
    if (ok && options.patch_regularization && options.patch_regularization_iterations > 0)
      ok = run_step("patch_regularization", it, [&] {
        return PatchRegularization(ctx, options.patch_regularization_iterations,
                                   options.patch_regularization_step, options.local_h);
      });
    if (ok && !surface_only && options.interior_smoothing && options.interior_iterations > 0)
      ok = run_step("interior_smoothing", it, [&] { return InteriorSmoothing(ctx, io); });
    // §3.6: flips and edge removal (the topology engineer's ImproveTopology), then the interface
    // structure is rebuilt for the new tets. Vertex classes never loosen: a vertex whose class
    // differs from its input class is fixed from then on.
    if (ok && !surface_only && options.topology && options.topology_passes > 0) {
      const auto t0 = Clock::now();
      // The composite operations move interior vertices (flip_and_smooth_threshold).
      const std::vector<Vec3> before_topology = mesh.points;
      TopologyOptions to;
      to.quality_threshold = options.flip_threshold;
      to.passes = options.topology_passes;
      to.flip_and_smooth_threshold = options.flip_and_smooth_threshold;
      to.coplanar_angle_deg = options.coplanar_angle;
      to.edge_removal = options.edge_removal;
      to.interface_flips = options.interface_flips;
      to.threads = options.threads;
      to.dihedral_floor_cos = ctx.dihedral_floor_cos;
      to.max_volume_change = std::max(0.0, 0.9 * options.max_volume_change - max_drift());
      // The topology step hands back the face adjacency of the tets it wrote (no rebuild here:
      // on 3 M tets that is seconds per round).
      auto tr = ImproveTopology(mesh, ctx.iface, to, ctx.cancelled, &neighbors, &neighbors);
      if (!tr.ok()) {
        ok = false;
        return ctx.cancelled() ? absl::OkStatus() : tr.status();
      }
      auto s2 = BuildInterfaceStructure(mesh, neighbors, options.feature_angle, ctx.cancelled);
      if (!s2.ok()) {
        ok = false;
        return ctx.cancelled() ? absl::OkStatus() : s2.status();
      }
      for (size_t v = 0; v < mesh.points.size(); ++v)
        if (s2->vertex_class[v] != input_class[v] || ctx.iface.vertex_class[v] == VertexClass::kFixed)
          s2->vertex_class[v] = VertexClass::kFixed;
      ctx.iface = std::move(*s2);
      if (!ctx.Refresh()) {  // cancelled
        ok = false;
        return absl::OkStatus();
      }
      stats = ComputeStats(mesh, &neighbors);
      StepOutcome o;
      o.counters = tr->counters;
      o.max_displacement = MaxDisplacement(before_topology, mesh.points);
      report("topology", it, Seconds(t0, Clock::now()), &o);
      ok = !ctx.cancelled();
    }
    return absl::OkStatus();
  };
  for (int it = 1; it <= options.outer_iterations && ok; ++it) {
    result.iterations = it;
    if (absl::Status s = run_round(it); !s.ok()) return s;
    if (!ok) break;
    if (options.stop_when_stalled && !surface_only && it > 1) {
      const bool better = stats.q_min > prev_qmin + 1e-4 || stats.q_bins[0] < prev_bad;
      if (!better) break;
    }
    prev_qmin = stats.q_min;
    prev_bad = stats.q_bins[0];
  }
  // Aggressive mode: rounds of vertex insertion and removal with the flips (RefineMesh), each
  // followed by a round of the geometric steps and the topology step on the new mesh.
  const int64_t max_vertices = int64_t(double(mesh.points.size()) * options.max_vertex_growth);
  InteriorOptions aggressive_io = io;
  aggressive_io.objective = "worst";
  aggressive_io.measure = "targets";  // what the refinement ranks by
  aggressive_io.target_quality = options.aggressive_threshold;
  aggressive_io.iterations = 8;
  // A round that raises neither the worst tet's targets measure (by 1e-3) nor lowers the count
  // of tets missing the targets (by 2 %) ends the rounds: the next would find the same.
  TargetsFigure progress;
  // The mesh the default rounds left, kept so that aggressive mode never ends below it: where it
  // already met the targets, the rounds' measure (which counts anything above them as met) may
  // trade its angles for others that just meet them.
  struct DefaultRoundsMesh {
    SegmentedMesh mesh;
    InterfaceStructure iface;
    TetNeighbors neighbors;
    std::vector<VertexClass> input_class;
    std::vector<int32_t> orig_patch, orig_curve, hint;
    QualityStats stats;
  };
  std::optional<DefaultRoundsMesh> default_rounds;
  TargetsFigure default_figure;
  if (aggressive && options.aggressive_rounds > 0) {
    progress = default_figure = MeasureTargets(mesh);
    default_rounds = DefaultRoundsMesh{mesh,           ctx.iface,      neighbors, input_class,
                                       ctx.orig_patch, ctx.orig_curve, ctx.hint,  stats};
  }
  // The input triangles of each label pair, for the refinement's surface splits where no vertex
  // gives the new one its patch (RefineOptions::patches).
  std::map<std::array<int32_t, 2>, std::vector<int32_t>> tris_of_pair;
  if (aggressive)
    for (size_t t = 0; t < ctx.original.triangles().size(); ++t) {
      const InterfaceStructure::Patch& pp = input_patches[ctx.original.triangle_patch()[t]];
      tris_of_pair[{pp.lo, pp.hi}].push_back(int32_t(t));
    }
  for (int r = 1; aggressive && ok && r <= options.aggressive_rounds && !ctx.cancelled(); ++r) {
    const int it = ++result.iterations;
    const auto t0 = Clock::now();
    VertexRecords records{input_class, ctx.orig_patch, ctx.orig_curve, ctx.hint};
    // A point of a new interface triangle or curve edge is near the input where the move guard
    // would accept it (TrianglesStayClose: within 1.5 max_distance of the input patch).
    const double near2 = (1.5 * ctx.max_distance) * (1.5 * ctx.max_distance);
    auto near_input = [&](int32_t v, const Vec3& p) {
      int32_t hint = records.hint[v];
      if (records.cls[v] == VertexClass::kSurface)
        return records.patch[v] >= 0 && ctx.original.PatchWithin(records.patch[v], p, near2, &hint);
      if (records.cls[v] == VertexClass::kCurve && records.curve[v] >= 0)
        return (ctx.original.ClosestOnCurve(records.curve[v], p, &hint) - p).squaredNorm() <= near2;
      return false;
    };
    RefineOptions ro;
    ro.quality_threshold = options.aggressive_threshold;
    ro.max_vertices = max_vertices;
    ro.threads = options.threads;
    ro.flips.coplanar_angle_deg = options.coplanar_angle;
    ro.flips.edge_removal = options.edge_removal;
    ro.flips.interface_flips = options.interface_flips;
    ro.interface_operations = options.interface_flips;
    ro.flips.max_volume_change = std::max(0.0, 0.9 * options.max_volume_change - max_drift());
    // A corner keeps its input point exactly; the curve from one corner to the other is the one
    // whose polyline stays within the same bound of the segment between them (then so does
    // every point of the segment).
    const double near_sq = near2;
    ro.curve_between = [&ctx, near_sq](const Vec3& a, const Vec3& b, int32_t* hint) -> int32_t {
      const OriginalInterface& o = ctx.original;
      const Vec3 mid = 0.5 * (a + b);
      for (size_t c = 0; c < o.num_curves(); ++c) {
        const std::vector<int32_t>& cv = o.curve_vertices(int32_t(c));
        if (o.curve_closed(int32_t(c)) || cv.size() < 2) continue;
        const Vec3 &p0 = o.points()[cv.front()], &p1 = o.points()[cv.back()];
        if (!((p0 == a && p1 == b) || (p0 == b && p1 == a))) continue;
        bool near = true;
        for (int32_t x : cv)
          near = near && (ClosestPointOnSegment(o.points()[x], a, b) - o.points()[x]).squaredNorm() <= near_sq;
        if (!near) continue;
        int32_t best = 0;
        double best_d = 2e300;
        for (size_t s = 0; s + 1 < cv.size(); ++s) {
          const double d = (ClosestPointOnSegment(mid, o.points()[cv[s]], o.points()[cv[s + 1]]) - mid).squaredNorm();
          if (d < best_d) best_d = d, best = int32_t(s);
        }
        *hint = best;
        return int32_t(c);
      }
      return -1;
    };
    // Wedge division's new surface vertices may go onto the input patch, off the split edge.
    const OriginalInterface& orig = ctx.original;
    ro.patches.find = [&orig, &tris_of_pair, near2](int32_t lo, int32_t hi, const Vec3& p, int32_t* hint) {
      auto it = tris_of_pair.find({lo, hi});
      if (it == tris_of_pair.end()) return -1;
      double best = near2;
      int32_t found = -1;
      for (int32_t t : it->second) {
        const Tri& tr = orig.triangles()[t];
        const Vec3 q = ClosestPointOnTriangle(p, orig.points()[tr[0]], orig.points()[tr[1]], orig.points()[tr[2]]);
        if ((q - p).squaredNorm() <= best) best = (q - p).squaredNorm(), found = t;
      }
      if (found < 0) return -1;
      *hint = found;
      return orig.triangle_patch()[found];
    };
    ro.patches.closest = [&orig](int32_t patch, const Vec3& p, int32_t* hint) { return orig.ClosestOnPatch(patch, p, hint); };
    ro.patches.near = [&orig, near2](int32_t patch, const Vec3& p, int32_t* hint) { return orig.PatchWithin(patch, p, near2, hint); };
    InterfaceStructure work = ctx.iface;
    auto rr = RefineMesh(mesh, work, records, near_input, ro, ctx.cancelled, &neighbors);
    if (!rr.ok() && !ctx.cancelled()) return rr.status();
    // The interface of the new mesh; a vertex that is no longer what it was made as is fixed.
    auto s2 = BuildInterfaceStructure(mesh, neighbors, options.feature_angle, ctx.cancelled);
    if (!s2.ok()) {
      if (ctx.cancelled()) break;
      return s2.status();
    }
    for (size_t v = 0; v < mesh.points.size(); ++v)
      if (s2->vertex_class[v] != records.cls[v] || work.vertex_class[v] == VertexClass::kFixed)
        s2->vertex_class[v] = VertexClass::kFixed;
    input_class = std::move(records.cls);
    distance_of.clear();
    ctx.orig_patch = std::move(records.patch);
    ctx.orig_curve = std::move(records.curve);
    ctx.hint = std::move(records.hint);
    ctx.iface = std::move(*s2);
    if (!ctx.Refresh()) break;  // cancelled
    stats = ComputeStats(mesh, &neighbors);
    StepOutcome o;
    if (rr.ok()) o.counters = rr->counters;
    report("refinement", it, Seconds(t0, Clock::now()), &o);
    // The interfaces were faired by the rounds before; fairing again would only move the new
    // vertices off the best places the refinement found. The max-min step on the vertices of
    // the tets that still miss the targets (the polish's settings, aimed higher) follows.
    if (ok && options.interior_smoothing && options.interior_iterations > 0)
      ok = run_step("interior_smoothing", it, [&] { return InteriorSmoothing(ctx, aggressive_io); });
    // Every label's volume back to the input's (surface vertices shifted along the volume
    // gradient, within the interface bound): what the interface operations spent is returned,
    // so the next round has the budget again. Only once a third of the budget is spent: the
    // last step corrects every label anyway, and on 3 M tets a correction costs seconds.
    if (ok && max_drift() > options.max_volume_change / 3) ok = correct_volumes(it, Acceptance::kRelaxed);
    const TargetsFigure now = MeasureTargets(mesh);
    const bool gained = now.worst > progress.worst + 1e-3 ||
                        double(now.missing) < 0.98 * double(progress.missing);
    progress = now;
    if (!gained) break;
  }
  // Back to the default rounds' mesh when the aggressive rounds left a mesh below it.
  bool reverted = false;
  if (default_rounds && ok && !ctx.cancelled()) {
    if (BelowForTargets(MeasureTargets(mesh), default_figure)) {
      mesh = std::move(default_rounds->mesh);
      neighbors = std::move(default_rounds->neighbors);
      input_class = std::move(default_rounds->input_class);
      ctx.iface = std::move(default_rounds->iface);
      ctx.orig_patch = std::move(default_rounds->orig_patch);
      ctx.orig_curve = std::move(default_rounds->orig_curve);
      ctx.hint = std::move(default_rounds->hint);
      stats = default_rounds->stats;
      if (!ctx.Refresh()) return absl::CancelledError("Improve: cancelled; the mesh is valid but partly improved");
      distance_of.clear();  // the vertices' records are the default rounds' again
      reverted = true;
    }
    default_rounds.reset();
  }
  // Aggressive mode's last steps, for the vertices of tets under Q 0.3: the max-min on Q alone
  // and the targets polish in turn, five steps. The targets measure lets a tet's Q fall as far as
  // the worst term of its star, and where an input wedge pins that term Q ends under 0.3 though
  // it could rise; Q alone raises it but may cost the max angle, which the targets polish from
  // there wins back, mostly keeping Q. Where it does not, the middle Q step, its measure capped
  // by the max-angle term (TetMeasure::kQCapped: a tet past 140 deg scores under 1 whatever its
  // Q), closes such tets, and the last Q step starts from there (poly52_small ends 20.59..139.77
  // Q 0.303; with Q alone in all three, 20.35..140.19). The steps move vertices only, so the
  // positions (and the hints and settled flags the moves updated) of the best mesh so far
  // (BelowForTargets) are kept, and put back after the last step where it is not that.
  // The smallest-angle target those steps judge by: 25 deg, or 0.5 deg under the input's smallest
  // material wedge where that is smaller (the min-angle term rescaled to it), so that they may
  // trade angles above that target for Q.
  const double min_target = std::max(1.0, std::min(25.0, input_wedge - 0.5)) * M_PI / 180.0;
  const double min_term_scale = std::sin(25.0 * M_PI / 180.0) / std::sin(min_target);
  auto judged = [&] {
    TargetsFigure f = MeasureTargets(mesh);
    f.worst_term[1] *= min_term_scale;
    return f;
  };
  // A mesh meeting more of the three targets (worst terms at 1) is the better one there; among
  // those meeting as many, BelowForTargets decides.
  auto BelowInPolish = [](const TargetsFigure& a, const TargetsFigure& b) {
    auto met = [](const TargetsFigure& f) {
      return int(f.worst_term[0] >= 1.0) + int(f.worst_term[1] >= 1.0) + int(f.worst_term[2] >= 1.0);
    };
    if (met(a) != met(b)) return met(a) < met(b);
    return BelowForTargets(a, b);
  };
  auto polish_q = [&](const InteriorOptions& po) {
    TargetsFigure best = judged();
    if (!(best.worst_term[0] < 1.0)) return;
    struct Positions {
      std::vector<Vec3> points, interior_snapshot;
      std::vector<int32_t> hint;
      std::vector<char> interior_settled;
      std::string interior_key;
    };
    auto save = [&] {
      return Positions{mesh.points, ctx.interior_snapshot, ctx.hint, ctx.interior_settled, ctx.interior_key};
    };
    Positions kept = save();
    InteriorOptions qo = io;
    qo.objective = "worst";
    qo.measure = "q";
    qo.target_quality = topology::kTargetQ;
    qo.iterations = 8;
    InteriorOptions qc = qo;
    qc.measure = "q-capped";
    qc.target_quality = 1.0;  // the measure is 1 at Q 0.3 and 140 deg
    const InteriorOptions* steps[] = {&qo, &po, &qc, &po, &qo};
    constexpr int kSteps = 5;
    const double q_term = best.worst_term[0];
    bool last = false;
    for (int i = 0; i < kSteps && !last && !ctx.cancelled(); ++i) {
      run_step(steps[i] != &po ? "polish_q" : "polish", result.iterations, [&] {
        StepOutcome s = InteriorSmoothing(ctx, *steps[i]);
        if (ctx.cancelled()) return s;
        const TargetsFigure now = judged();
        const bool better = max_drift() <= 0.9 * options.max_volume_change && BelowInPolish(best, now);
        if (better) best = now, kept = save();
        // Where Q alone does not raise the worst Q (by BelowForTargets' 1e-3; an input wedge
        // can bound it), the steps after it have no gain to keep: done.
        last = i == kSteps - 1 || (i == 0 && !(now.worst_term[0] > q_term + 1e-3));
        if (!better && last) {  // back to the best
          mesh.points = std::move(kept.points);
          ctx.interior_snapshot = std::move(kept.interior_snapshot);
          ctx.hint = std::move(kept.hint);
          ctx.interior_settled = std::move(kept.interior_settled);
          ctx.interior_key = std::move(kept.interior_key);
        }
        s.counters["best_so_far"] = better;
        return s;
      });
    }
  };
  // Polish: the worst tets left after the topology step, judged by what users judge (the smallest
  // and largest dihedral angles as well as Q): the max-min step with the q+dihedral measure, only
  // on the vertices of tets scoring below polish_target (on poly52_medium about 1 s). Not with the
  // geometric steps alone: thousands of poor tets are left there, it takes 3-6 s on poly52_medium
  // and trades Q for angles (min Q 0.0285 -> 0.0264) where the topology step would remove them.
  if (ok && !surface_only && options.polish && options.topology && options.interior_smoothing &&
      !ctx.cancelled()) {
    InteriorOptions po = io;
    po.objective = "worst";
    po.measure = "q+dihedral";
    po.target_quality = options.polish_target;
    if (aggressive && !reverted) {  // the targets of aggressive mode, as the refinement ranks them
      po.measure = "targets";
      po.target_quality = options.aggressive_threshold;
    }
    po.iterations = 8;
    run_step("polish", result.iterations, [&] { return InteriorSmoothing(ctx, po); });
    if (aggressive && !reverted && ok && !ctx.cancelled()) polish_q(po);
  }
  // Last: every label's volume back to the input's. The topology step's interface operations and
  // the sliding of interface vertices spend the volume budget; the patches are shifted back, and
  // no move may lower the worst tet around it below min(its Q, the floor).
  if (ok && !surface_only && options.final_volume_correction && !ctx.cancelled())
    correct_volumes(std::max(1, result.iterations), Acceptance::kFloor);
  if (ctx.cancelled()) return absl::CancelledError("Improve: cancelled; the mesh is valid but partly improved");
  // Where the worst tets are: the classes of the vertices of the 50 worst (diagnostics).
  StepOutcome diag;
  if (!surface_only) {
    std::vector<std::pair<double, int32_t>> q(mesh.tets.size());
    for (size_t t = 0; t < mesh.tets.size(); ++t) q[t] = {TetQ(mesh, t), int32_t(t)};
    const size_t k = std::min<size_t>(50, q.size());
    std::partial_sort(q.begin(), q.begin() + k, q.end());
    static const char* kNames[] = {"interior", "surface", "curve", "fixed"};
    for (size_t i = 0; i < k; ++i) {
      int on_iface = 0;
      for (int32_t v : mesh.tets[q[i].second]) {
        const VertexClass c = ctx.iface.vertex_class[v];
        diag.counters[absl::StrCat("worst50_", kNames[int(c)], "_vertices")]++;
        on_iface += c != VertexClass::kInterior;
      }
      diag.counters[absl::StrCat("worst50_with_", on_iface, "_interface_vertices")]++;
    }
  }
  if (aggressive) diag.counters["aggressive_rounds_reverted"] = reverted;
  // Vertices no step may move: corners, and vertices whose class a topology or refinement step
  // changed (fixed from then on).
  if (!surface_only) {
    int64_t fixed = 0, demoted = 0;
    for (size_t v = 0; v < ctx.iface.vertex_class.size(); ++v)
      if (ctx.iface.vertex_class[v] == VertexClass::kFixed) {
        ++fixed;
        demoted += input_class[v] != VertexClass::kFixed;
      }
    diag.counters["fixed_vertices"] = fixed;
    diag.counters["fixed_vertices_by_steps"] = demoted;
  }
  // (Only while the numbering is the input's.)
  if (input_points.size() == mesh.points.size())
    diag.max_displacement = MaxDisplacement(input_points, mesh.points);
  // Triangles the input file carried follow the flips, so a written file stays consistent.
  if (!surface_only) diag.counters["file_triangles_replaced"] = int64_t(RefreshFileTriangles(mesh));
  report("final", result.iterations, 0, &diag);
  result.final = stats;
  return result;
}

}  // namespace tetflow
