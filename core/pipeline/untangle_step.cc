#include "core/pipeline/untangle_step.h"

#include <chrono>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "core/geometry/untangle.h"
#include "core/mesh/adjacency.h"
#include "core/mesh/validate.h"
#include "core/quality/stats.h"

namespace tetflow {

absl::Status UntangleStep(SegmentedMesh& mesh, const ImproveOptions& options,
                          const StepCallback& on_step, const CancelCheck& cancelled) {
  if (mesh.tets.empty() || mesh.labels.size() != mesh.tets.size()) return absl::OkStatus();
  const TangleReport quick = CountInverted(mesh);
  if (!options.untangle) {
    if (quick.inverted == 0) return absl::OkStatus();
    TangleReport full = quick;
    if (auto nb = BuildTetNeighbors(mesh); nb.ok()) full = FindTangle(mesh, *nb);
    return absl::InvalidArgumentError(DescribeTangle(mesh, full));
  }
  const auto t_start = std::chrono::steady_clock::now();
  FaceMatchError fe;
  auto nb = BuildTetNeighbors(mesh, &fe);
  if (!nb.ok())
    return absl::InvalidArgumentError(absl::StrCat(
        nb.status().message(), " (the mesh is not conforming: every face must bound at most two tets)"));
  size_t flipped = 0;
  if (absl::Status s = OrientConsistently(mesh, *nb, &flipped); !s.ok()) return s;
  const TangleReport tangle = FindTangle(mesh, *nb);
  if (!tangle.tangled() && tangle.degenerate == 0) return absl::OkStatus();
  // Untangling repairs local folds: vertices pushed through their stars. A mesh with more than
  // a quarter of its tets inverted or flat (flattened, or a slab of it mirrored) is folded as a
  // whole: there is no untangled neighbourhood to restore it from, and the sweeps would run for
  // minutes before failing.
  if (const int64_t nonpositive = tangle.inverted + tangle.degenerate;
      nonpositive * 4 > int64_t(mesh.tets.size())) {
    std::vector<std::string> first;
    for (int32_t t : tangle.first_inverted)
      first.push_back(absl::StrFormat("tet %d (label %d)", t + 1, mesh.labels[t]));
    return absl::InvalidArgumentError(absl::StrFormat(
        "cannot untangle: %d of %d tets (%.0f %%) are inverted (%d) or flat (%d); untangling "
        "repairs local folds (at most a quarter of the tets), this mesh is folded or flattened as "
        "a whole%s%s; the mesh is left unchanged",
        nonpositive, mesh.tets.size(), 100.0 * double(nonpositive) / double(mesh.tets.size()),
        tangle.inverted, tangle.degenerate, first.empty() ? "" : "; the first inverted: ",
        absl::StrJoin(first, ", ")));
  }

  const std::vector<Vec3> input = mesh.points;
  auto last = t_start;
  auto report = [&](const UntangleProgress& p) {
    if (!on_step) return;
    const auto now = std::chrono::steady_clock::now();
    StepReport r;
    r.step = p.stage == "corners" ? "untangle_corners" : "untangle";
    r.iteration = 0;
    r.elapsed_seconds = std::chrono::duration<double>(now - t_start).count();
    r.step_seconds = std::chrono::duration<double>(now - last).count();
    last = now;
    r.stats = ComputeStats(mesh, &*nb);
    r.max_displacement = p.max_displacement;
    r.counters["stage_" + p.stage] = 1;
    r.counters["sweeps"] = p.sweeps;
    r.counters["inverted"] = p.inverted;
    r.counters["folded_faces"] = p.folded_faces;
    r.counters["degenerate"] = p.degenerate;
    r.counters["moved_interior"] = p.moved_interior;
    r.counters["moved_surface"] = p.moved_surface;
    r.counters["moved_curve"] = p.moved_curve;
    r.counters["moved_corners"] = p.moved_corners;
    if (p.stage == "start") r.counters["reoriented"] = int64_t(flipped);
    r.triangle_angle_histogram.assign(180, 0);
    on_step(r);
  };
  UntangleOptions uo;
  uo.cancelled = cancelled;
  uo.feature_angle = options.feature_angle;
  auto res = Untangle(mesh, *nb, uo, report);
  if (!res.ok()) {
    mesh.points = input;
    return res.status();
  }
  if (res->cancelled) {
    mesh.points = input;
    // Cancelled like any other step (a server job ends CANCELLED); the mesh is the tangled input,
    // so a caller that keeps a cancelled job's mesh must check it (CountInverted) before writing.
    return absl::CancelledError(
        "Improve: cancelled while untangling; the mesh is left as it was (tangled), so there is "
        "nothing to write");
  }
  if (!res->untangled) {
    std::vector<std::string> parts;
    for (int32_t t : res->left) {
      const Tet& q = mesh.tets[t];
      const Vec3 c = 0.25 * (input[q[0]] + input[q[1]] + input[q[2]] + input[q[3]]);
      parts.push_back(absl::StrFormat("tet %d (label %d, vertices %d %d %d %d, near %.6g %.6g %.6g)",
                                      t + 1, mesh.labels[t], q[0] + 1, q[1] + 1, q[2] + 1, q[3] + 1,
                                      c.x(), c.y(), c.z()));
    }
    mesh.points = input;
    return absl::InvalidArgumentError(absl::StrFormat(
        "could not untangle the mesh (%d tets inverted or flat at the start): %d are still "
        "inverted or flat after moving interior, surface, curve and corner vertices: %s%s; the "
        "mesh is left unchanged",
        tangle.inverted + tangle.degenerate, res->left_count, absl::StrJoin(parts, ", "),
        res->left_count > int64_t(parts.size()) ? ", ..." : ""));
  }
  return absl::OkStatus();
}

}  // namespace tetflow
