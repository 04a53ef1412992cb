// The schedule of Improve(): which steps it runs, in order, for given options, and an estimate
// of how far a run is and how long it has left, from the steps reported so far. Progress bars
// and the server's Job.progress use it; Improve() itself does not.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/pipeline/options.h"

namespace tetflow {

struct PlannedStep {
  std::string step;  // the StepReport name
  int iteration = 0;
};

// The steps Improve() reports with `options` when no round stops early (stop_when_stalled) and
// nothing is cancelled: "input", the enabled steps of every outer iteration, in aggressive mode
// "refinement" + "interior_smoothing" + "volume_correction" per aggressive round (the last one
// only where the round spent a third of the volume budget), "polish", "final".
// `staircase_input` is the input report's counter "staircase_input" (patch fairing turns itself
// on for staircase input); `surface_only` its StepReport::surface_only.
std::vector<PlannedStep> PlannedSchedule(const ImproveOptions& options, bool surface_only,
                                         bool staircase_input);

// Fraction done and seconds left of one Improve() run, updated after every step report.
//   remaining = sum over the planned steps not yet run of their expected time: the last time
//               the same step took (earlier round), else the mean of the steps run so far,
//               else the set-up time (the input report's elapsed time);
//   fraction  = elapsed / (elapsed + remaining), never decreasing, 1 at "final".
// An early stop (stop_when_stalled) skips the rest of the rounds: the fraction then jumps.
class ProgressEstimate {
 public:
  explicit ProgressEstimate(const ImproveOptions& options) : options_(options) {}

  void Observe(const std::string& step, int iteration, double step_seconds, double elapsed_seconds,
               const std::map<std::string, int64_t>& counters, bool surface_only);

  double fraction() const { return fraction_; }
  double remaining_seconds() const { return remaining_; }
  // Steps the run is expected to report in all (0 before the input report).
  int planned_steps() const { return int(planned_.size()); }
  // Planned steps reported so far.
  int steps_done() const { return pos_ + 1; }

 private:
  ImproveOptions options_;
  std::vector<PlannedStep> planned_;
  int pos_ = -1;  // index in planned_ of the last step reported
  double setup_seconds_ = 0;
  double run_seconds_ = 0;  // sum of the step times after the input
  int run_steps_ = 0;
  std::map<std::string, double> last_seconds_;  // per step name
  double fraction_ = 0, remaining_ = 0;
};

}  // namespace tetflow
