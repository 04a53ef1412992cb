// The one engine entry point: improve a segmented mesh in place, reporting after every step.
// The CLI's local `improve`, the server's jobs and the tests all call Improve().
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/mesh/segmented_mesh.h"
#include "core/pipeline/options.h"
#include "core/quality/stats.h"

namespace tetflow {

// What the callback receives after every step.
struct StepReport {
  std::string step;        // "input", "curve_fairing", "curve_regularization", "patch_fairing",
                           // "patch_regularization", "interior_smoothing", "topology", "final"
  int iteration = 0;       // outer iteration, 1-based (0 for "input")
  double elapsed_seconds = 0;  // since Improve() started
  double step_seconds = 0;     // this step alone
  QualityStats stats;          // the Foundation's record, after the step
  std::map<int32_t, double> volume_drift;  // per label: (V - V_input) / V_input
  double max_volume_drift = 0;             // max |drift| over labels
  double max_displacement = 0;             // largest vertex move in this step
  std::map<std::string, int64_t> counters; // e.g. {"flip23", 12}, {"moved", 3400}
  // Largest distance of an interface (surface or curve) vertex from the input interface (its
  // original patch / curve), in input mean edge lengths. One-sided, vertex-based; meshq's
  // Hausdorff figure is the two-sided, triangle-sampled one.
  double max_interface_distance = 0;
  // Surface-only meshes (and, for tet meshes, the interface triangles): triangle quality
  // 4 sqrt(3) A / sum e^2 and planar angles in degrees, histogram of 180 one-degree bins.
  double triangle_q_min = 0, triangle_q_avg = 0;
  double triangle_angle_min = 0, triangle_angle_max = 0;
  std::vector<int64_t> triangle_angle_histogram;
  bool surface_only = false;
};

// JSON of a report (stats via StatsToJson, without the dihedral histogram unless asked).
nlohmann::json StepReportToJson(const StepReport& r, bool with_histograms = false);
// One human line.
std::string StepReportOneLine(const StepReport& r);

using StepCallback = std::function<void(const StepReport&)>;
// Polled at least once a second while the engine works; returning true stops it with
// absl::CancelledError, leaving `mesh` valid (no inverted tet) but partly improved.
using CancelCheck = std::function<bool()>;

struct ImproveResult {
  QualityStats initial;
  QualityStats final;
  int steps = 0;
  int iterations = 0;
};

// Same input and options give the same output, bit for bit, whatever options.threads is.
absl::StatusOr<ImproveResult> Improve(SegmentedMesh& mesh, const ImproveOptions& options,
                                      const StepCallback& on_step = nullptr,
                                      const CancelCheck& cancelled = nullptr);

}  // namespace tetflow
