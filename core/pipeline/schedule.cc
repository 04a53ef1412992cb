#include "core/pipeline/schedule.h"

#include <algorithm>

namespace tetflow {

// Mirrors the conditions of Improve()'s loop (core/pipeline/pipeline.cc); the schedule test
// compares this list with the steps Improve() reports.
std::vector<PlannedStep> PlannedSchedule(const ImproveOptions& o, bool surface_only,
                                         bool staircase_input) {
  std::vector<PlannedStep> s;
  s.push_back({"input", 0});
  const bool patch_fairing = o.patch_fairing || (!surface_only && staircase_input);
  const bool topology = !surface_only && o.topology && o.topology_passes > 0;
  const bool aggressive = o.mode == "aggressive" && !surface_only && o.topology;
  const bool curve_fairing = o.curve_fairing && (!aggressive || staircase_input);
  for (int it = 1; it <= o.outer_iterations; ++it) {
    if (curve_fairing && o.curve_fairing_iterations > 0) s.push_back({"curve_fairing", it});
    if (o.curve_regularization && o.curve_regularization_iterations > 0)
      s.push_back({"curve_regularization", it});
    if (patch_fairing && o.patch_fairing_iterations > 0) s.push_back({"patch_fairing", it});
    if (o.patch_regularization && o.patch_regularization_iterations > 0)
      s.push_back({"patch_regularization", it});
    if (!surface_only && o.interior_smoothing && o.interior_iterations > 0)
      s.push_back({"interior_smoothing", it});
    if (topology) s.push_back({"topology", it});
  }
  int last = o.outer_iterations;
  // Aggressive mode: rounds of refinement, each followed by the max-min step and the volume
  // correction (which a round that spent under a third of the volume budget skips).
  if (aggressive)
    for (int r = 1; r <= o.aggressive_rounds; ++r) {
      ++last;
      s.push_back({"refinement", last});
      if (o.interior_smoothing && o.interior_iterations > 0) s.push_back({"interior_smoothing", last});
      s.push_back({"volume_correction", last});
    }
  if (!surface_only && o.polish && o.topology && o.interior_smoothing) s.push_back({"polish", std::max(1, last)});
  if (!surface_only && o.final_volume_correction) s.push_back({"volume_correction", std::max(1, last)});
  s.push_back({"final", std::max(1, last)});
  return s;
}

void ProgressEstimate::Observe(const std::string& step, int iteration, double step_seconds,
                               double elapsed_seconds, const std::map<std::string, int64_t>& counters,
                               bool surface_only) {
  if (step == "input" || planned_.empty()) {
    auto it = counters.find("staircase_input");
    planned_ = PlannedSchedule(options_, surface_only, it != counters.end() && it->second != 0);
    pos_ = 0;
    setup_seconds_ = elapsed_seconds;
  }
  if (step == "final") {
    pos_ = int(planned_.size()) - 1;
    fraction_ = 1;
    remaining_ = 0;
    return;
  }
  if (step != "input") {
    // The next planned step of that name and round. After rounds cut short (stop_when_stalled)
    // the steps that follow them come with smaller round numbers than planned: then the next
    // planned step of that name in a later round.
    int found = -1;
    for (int i = pos_ + 1; i < int(planned_.size()) && found < 0; ++i)
      if (planned_[i].step == step && planned_[i].iteration == iteration) found = i;
    for (int i = pos_ + 1; i < int(planned_.size()) && found < 0; ++i)
      if (planned_[i].step == step && planned_[i].iteration >= iteration) found = i;
    if (found >= 0) pos_ = found;
    last_seconds_[step] = step_seconds;
    run_seconds_ += step_seconds;
    ++run_steps_;
  }
  const double fallback = run_steps_ > 0 ? run_seconds_ / run_steps_ : setup_seconds_;
  double remaining = 0;
  for (int i = pos_ + 1; i < int(planned_.size()); ++i) {
    if (planned_[i].step == "final") continue;  // statistics only
    auto it = last_seconds_.find(planned_[i].step);
    remaining += it != last_seconds_.end() ? it->second : fallback;
  }
  remaining_ = remaining;
  const double total = elapsed_seconds + remaining;
  const double f = total > 0 ? elapsed_seconds / total : 0;
  fraction_ = std::min(0.999, std::max(fraction_, f));
}

}  // namespace tetflow
