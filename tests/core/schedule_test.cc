// PlannedSchedule() against the steps Improve() really reports, for several option sets, and the
// progress estimate over a real run: never decreasing, 1 and 0 s left at "final".
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "core/mesh/example_meshes.h"
#include "core/pipeline/options.h"
#include "core/pipeline/pipeline.h"
#include "core/pipeline/schedule.h"

namespace tetflow {
namespace {

std::vector<std::string> Names(const std::vector<PlannedStep>& s) {
  std::vector<std::string> out;
  for (const PlannedStep& p : s) out.push_back(p.step + "@" + std::to_string(p.iteration));
  return out;
}

struct RunLog {
  std::vector<std::string> reported;
  bool staircase = false, surface_only = false;
  std::vector<double> fractions, remaining;
};

RunLog RunImprove(SegmentedMesh m, const ImproveOptions& o) {
  RunLog r;
  ProgressEstimate est(o);
  auto done = Improve(m, o, [&](const StepReport& s) {
    r.reported.push_back(s.step + "@" + std::to_string(s.iteration));
    if (s.step == "input") {
      auto it = s.counters.find("staircase_input");
      r.staircase = it != s.counters.end() && it->second != 0;
      r.surface_only = s.surface_only;
    }
    est.Observe(s.step, s.iteration, s.step_seconds, s.elapsed_seconds, s.counters, s.surface_only);
    r.fractions.push_back(est.fraction());
    r.remaining.push_back(est.remaining_seconds());
  });
  EXPECT_TRUE(done.ok()) << done.status();
  return r;
}

SegmentedMesh Phantom() {
  PhantomOptions p;
  p.n = 6;
  p.jitter = 0.2;
  return MakeVoxelPhantom(p);
}

TEST(PlannedSchedule, EqualsTheStepsImproveReports) {
  struct Case {
    const char* what;
    std::vector<std::pair<std::string, std::string>> set;
  };
  const std::vector<Case> cases = {
      {"defaults, 2 rounds", {{"outer_iterations", "2"}}},
      {"no topology (no polish)", {{"outer_iterations", "2"}, {"topology", "false"}}},
      {"patch fairing on, no curve steps",
       {{"outer_iterations", "1"}, {"patch_fairing", "true"}, {"curve_fairing", "false"},
        {"curve_regularization", "false"}}},
      {"no staircase detection, no interior", {{"outer_iterations", "2"}, {"staircase_detection", "false"},
                                               {"interior_smoothing", "false"}}},
      {"polish off, 3 rounds", {{"outer_iterations", "3"}, {"polish", "false"}}},
      {"aggressive, 1 + 2 rounds", {{"outer_iterations", "1"}, {"mode", "aggressive"}, {"aggressive_rounds", "2"}}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    ImproveOptions o;
    o.stop_when_stalled = false;
    o.threads = 1;
    for (const auto& [k, v] : c.set) ASSERT_TRUE(SetOption(o, k, v).ok()) << k;
    RunLog r = RunImprove(Phantom(), o);
    const std::vector<std::string> planned = Names(PlannedSchedule(o, r.surface_only, r.staircase));
    if (o.mode != "aggressive") {
      EXPECT_EQ(planned, r.reported);
      continue;
    }
    // Aggressive rounds skip their volume correction when they spent little of the budget: the
    // reported steps are the planned ones in order, with at most those left out.
    size_t k = 0;
    for (const std::string& p : planned) {
      if (k < r.reported.size() && r.reported[k] == p) {
        ++k;
        continue;
      }
      const int round = std::stoi(p.substr(p.find('@') + 1));
      EXPECT_TRUE(p.rfind("volume_correction@", 0) == 0 && round > o.outer_iterations)
          << "planned " << p << " was not reported";
    }
    EXPECT_EQ(k, r.reported.size()) << "reported steps the plan does not have";
  }
}

TEST(PlannedSchedule, StaircaseInputAddsPatchFairing) {
  ImproveOptions o;
  o.outer_iterations = 1;
  auto with = Names(PlannedSchedule(o, false, true));
  auto without = Names(PlannedSchedule(o, false, false));
  EXPECT_EQ(with.size(), without.size() + 1);
  EXPECT_NE(std::find(with.begin(), with.end(), "patch_fairing@1"), with.end());
  EXPECT_EQ(std::find(without.begin(), without.end(), "patch_fairing@1"), without.end());
}

TEST(ProgressEstimate, RisesToOneAtFinalWithNothingLeft) {
  ImproveOptions o;
  o.outer_iterations = 2;
  o.stop_when_stalled = false;
  o.threads = 1;
  RunLog r = RunImprove(Phantom(), o);
  ASSERT_GE(r.fractions.size(), 4u);
  for (size_t i = 1; i < r.fractions.size(); ++i) EXPECT_GE(r.fractions[i], r.fractions[i - 1]) << i;
  for (size_t i = 0; i + 1 < r.fractions.size(); ++i) EXPECT_LT(r.fractions[i], 1.0) << r.reported[i];
  // Time is left before every step but the last one ahead of "final" (statistics only).
  for (size_t i = 0; i + 2 < r.fractions.size(); ++i) EXPECT_GT(r.remaining[i], 0.0) << r.reported[i];
  EXPECT_EQ(r.fractions.back(), 1.0);
  EXPECT_EQ(r.remaining.back(), 0.0);
}

TEST(ProgressEstimate, AnEarlyStopSkipsTheRestOfTheRounds) {
  ImproveOptions o;
  o.outer_iterations = 3;
  ProgressEstimate est(o);
  est.Observe("input", 0, 0, 1.0, {}, false);
  const int planned = est.planned_steps();
  est.Observe("curve_fairing", 1, 1.0, 2.0, {}, false);
  EXPECT_EQ(est.steps_done(), 2);
  const double left_in_round_1 = est.remaining_seconds();
  EXPECT_GT(left_in_round_1, 0);
  // Stalled after round 1: the engine goes on with the polish and the final volume correction,
  // numbered as round 1.
  est.Observe("polish", 1, 1.0, 3.0, {}, false);
  EXPECT_EQ(est.steps_done(), planned - 2);
  EXPECT_LT(est.remaining_seconds(), left_in_round_1);
  est.Observe("volume_correction", 1, 0.1, 3.1, {}, false);
  EXPECT_EQ(est.steps_done(), planned - 1);
  est.Observe("final", 3, 0, 3.0, {}, false);
  EXPECT_EQ(est.fraction(), 1.0);
}

}  // namespace
}  // namespace tetflow
