#include "core/topology/topology.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "absl/strings/str_format.h"
#include "core/topology/legality.h"
#include "core/topology/mutable_mesh.h"
#include "core/topology/sweep.h"

namespace tetflow {

absl::StatusOr<TopologyReport> ImproveTopology(SegmentedMesh& mesh,
                                               const InterfaceStructure& iface,
                                               const TopologyOptions& options,
                                               const std::function<bool()>& cancelled,
                                               TetNeighbors* neighbors_out,
                                               const TetNeighbors* neighbors_in) {
  if (!(options.quality_threshold > 0 && options.quality_threshold <= 1))
    return absl::InvalidArgumentError(absl::StrFormat(
        "topology: quality_threshold %g out of range (0, 1]", options.quality_threshold));
  if (options.passes < 0)
    return absl::InvalidArgumentError(
        absl::StrFormat("topology: passes %d must be >= 0", options.passes));
  if (!(options.coplanar_angle_deg >= 0 && options.coplanar_angle_deg <= 30))
    return absl::InvalidArgumentError(absl::StrFormat(
        "topology: coplanar_angle_deg %g out of range [0, 30]", options.coplanar_angle_deg));
  if (!(options.surface_threshold >= 0 && options.surface_threshold <= 1))
    return absl::InvalidArgumentError(absl::StrFormat(
        "topology: surface_threshold %g out of range [0, 1]", options.surface_threshold));
  if (!(options.thin_wedge_angle_deg >= 0 && options.thin_wedge_angle_deg <= 45))
    return absl::InvalidArgumentError(absl::StrFormat(
        "topology: thin_wedge_angle_deg %g out of range [0, 45]", options.thin_wedge_angle_deg));
  if (!(options.thin_wedge_gap >= 0 && options.thin_wedge_gap <= 0.5))
    return absl::InvalidArgumentError(absl::StrFormat(
        "topology: thin_wedge_gap %g out of range [0, 0.5]", options.thin_wedge_gap));
  if (!(options.flip_and_smooth_threshold >= 0 && options.flip_and_smooth_threshold <= 1))
    return absl::InvalidArgumentError(absl::StrFormat(
        "topology: flip_and_smooth_threshold %g out of range [0, 1]",
        options.flip_and_smooth_threshold));
  if (!(options.max_volume_change >= 0 && options.max_volume_change <= 0.1))
    return absl::InvalidArgumentError(absl::StrFormat(
        "topology: max_volume_change %g out of range [0, 0.1]", options.max_volume_change));
  if (!iface.vertex_class.empty() && iface.vertex_class.size() != mesh.points.size())
    return absl::InvalidArgumentError(absl::StrFormat(
        "topology: interface structure has %d vertex classes for a mesh of %d vertices "
        "(built for another mesh?)",
        iface.vertex_class.size(), mesh.points.size()));
  // The first tet with a vertex out of range (a minimum: the same at any thread count).
  const int64_t nt = int64_t(mesh.tets.size());
  const uint32_t np = uint32_t(mesh.points.size());
  int64_t first_bad = nt;
#pragma omp parallel for schedule(static) reduction(min : first_bad) if (nt > 16384)
  for (int64_t t = 0; t < nt; ++t)
    for (int32_t v : mesh.tets[t])
      if (uint32_t(v) >= np) first_bad = std::min(first_bad, t);
  if (first_bad < nt)
    for (int32_t v : mesh.tets[first_bad])
      if (v < 0 || static_cast<size_t>(v) >= mesh.points.size())
        return absl::InvalidArgumentError(absl::StrFormat(
            "topology: tet %d has vertex %d out of range [0, %d)", first_bad, v, mesh.points.size()));

  TopologyReport report;
  report.counters["tets_before"] = static_cast<int64_t>(mesh.tets.size());
  using Clock = std::chrono::steady_clock;
  auto ms = [](Clock::time_point a) {
    return static_cast<int64_t>(
        std::chrono::duration<double, std::milli>(Clock::now() - a).count());
  };
  auto t0 = Clock::now();
  auto built = topology::MutableMesh::Build(
      mesh, options.dihedral_measure ? topology::FlipMeasure::kQDihedral : topology::FlipMeasure::kQ,
      cancelled, neighbors_in);
  if (!built.ok()) return built.status();
  topology::MutableMesh& m = *built;
  if (options.flip_and_smooth_threshold > 0) m.EnableVertexMoves(&mesh.points);
  report.counters["ms_build"] = ms(t0);
  t0 = Clock::now();

  topology::FlipContext ctx = topology::MakeFlipContext(m, iface, options);
  topology::VolumeBudget budget;
  budget.Init(m, options.max_volume_change);

  topology::SweepOptions so;
  so.quality_threshold = options.quality_threshold;
  so.passes = options.passes;
  so.worst_first = options.worst_first;
  so.flip_and_smooth_threshold = options.flip_and_smooth_threshold;
  so.threads = options.threads;
  so.reuse_evaluations = options.reuse_evaluations;
  absl::Status s = topology::RunSweeps(m, ctx, budget, so, cancelled, report.counters,
                                       &report.touched_vertices);
  report.counters["ms_sweeps"] = ms(t0);
  t0 = Clock::now();
  // Whatever happened, the mesh written back is valid: every applied flip was complete.
  m.Compact(mesh, neighbors_out);
  report.counters["ms_compact"] = ms(t0);
  report.counters["tets_after"] = static_cast<int64_t>(mesh.tets.size());
  // One look-up per run of equal labels.
  for (size_t t = 0; t < mesh.labels.size(); ++t)
    if (t == 0 || mesh.labels[t] != mesh.labels[t - 1])
      if (!report.volume_change.count(mesh.labels[t])) report.volume_change[mesh.labels[t]] = budget.net_change(mesh.labels[t]);
  if (!s.ok()) return s;
  return report;
}

}  // namespace tetflow
