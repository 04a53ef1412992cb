// JobManager with an injected runner: states, event order, queue bound, cancellation, time
// limit, recovery after a crash, shutdown.
#include "server/job_manager.h"

#include <atomic>
#include <chrono>
#include <filesystem>
#include <thread>

#include <gtest/gtest.h>

#include "server/sqlite_job_store.h"
#include "server_test_util.h"
#include "support/test_support.h"
#include "support/wait.h"

namespace tetflow::server {
namespace {

using testing::NewJob;

using namespace std::chrono_literals;
using testing::FinishesWithin;
using testing::WaitFor;

// Emits `steps` step events, `pause` apart, polling cancellation meanwhile. `stopped` counts the
// runs that ended because cancelled() said so (not by running out of steps).
JobRunner FakeRunner(int steps, std::chrono::milliseconds pause, std::atomic<int>* started = nullptr,
                     std::atomic<int>* stopped = nullptr) {
  return [=](v1::Job& job, const StepSink& on_step, const CancelledFn& cancelled,
             std::string* result) -> absl::Status {
    if (started) ++*started;
    for (int i = 0; i < steps; ++i) {
      const auto until = std::chrono::steady_clock::now() + pause;
      while (std::chrono::steady_clock::now() < until) {
        if (cancelled()) {
          if (stopped) ++*stopped;
          return absl::CancelledError("stopped");
        }
        std::this_thread::sleep_for(5ms);
      }
      v1::StepEvent e;
      e.set_step(i == 0 ? "input" : "interior_smoothing");
      e.set_iteration(i);
      e.mutable_stats()->set_tets(100 + i);
      on_step(e);
    }
    job.mutable_final_stats()->set_tets(1234);
    *result = "result of " + job.job_id();
    return absl::OkStatus();
  };
}

struct Fixture {
  explicit Fixture(JobRunner runner, JobManagerOptions o = {}, std::string dir = testing::TempDir())
      : dir(dir) {
    o.log = false;
    store = *SqliteJobStore::Open(dir);
    mgr = std::make_unique<JobManager>(store.get(), std::move(runner), o);
    EXPECT_TRUE(mgr->Start().ok());
  }
  // The job once it is in state `want`; a failure naming the job and both states at the deadline.
  v1::Job WaitState(const std::string& id, v1::JobState want) {
    v1::Job j;
    EXPECT_TRUE(WaitFor(
        [&] {
          j = store->GetJob(id)->job;
          return j.state() == want;
        },
        "job " + id + " to reach state " + v1::JobState_Name(want)))
        << "last state " << v1::JobState_Name(j.state());
    return j;
  }
  std::string dir;
  std::unique_ptr<SqliteJobStore> store;
  std::unique_ptr<JobManager> mgr;
};

TEST(JobManager, RunsAJobWithOrderedDenseEvents) {
  Fixture f(FakeRunner(4, 10ms));
  bool created;
  auto j = f.mgr->Submit(NewJob("a"), &created);
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_TRUE(created);
  v1::Job done = f.WaitState("a", v1::SUCCEEDED);
  ASSERT_EQ(done.state(), v1::SUCCEEDED);
  EXPECT_EQ(done.final_stats().tets(), 1234);
  EXPECT_EQ(done.initial_stats().tets(), 100);  // from the "input" step
  EXPECT_EQ(done.attempts(), 1);
  EXPECT_TRUE(done.has_end_time());
  EXPECT_EQ(*f.store->GetBlob("a", "result"), "result of a");
  auto ev = *f.store->ReadEvents("a", 0, 100);
  // QUEUED, RUNNING, 4 steps, SUCCEEDED.
  ASSERT_EQ(ev.size(), 7u);
  for (size_t i = 0; i < ev.size(); ++i) EXPECT_EQ(ev[i].sequence(), int64_t(i + 1));
  EXPECT_EQ(ev[0].state_change().state(), v1::QUEUED);
  EXPECT_EQ(ev[1].state_change().state(), v1::RUNNING);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(ev[2 + i].step().stats().tets(), 100 + i);
  EXPECT_EQ(ev[6].state_change().state(), v1::SUCCEEDED);
  EXPECT_EQ(done.last_sequence(), 7);
}

TEST(JobManager, SameRequestIdIsOneJob) {
  Fixture f(FakeRunner(1, 1ms));
  bool c1, c2;
  auto a = f.mgr->Submit(NewJob("a", "req"), &c1);
  auto b = f.mgr->Submit(NewJob("b", "req"), &c2);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_TRUE(c1);
  EXPECT_FALSE(c2);
  EXPECT_EQ(b->job.job_id(), "a");
}

TEST(JobManager, QueueFullIsResourceExhausted) {
  JobManagerOptions o;
  o.max_running = 1;
  o.max_queued = 2;
  std::atomic<int> started{0};
  Fixture f(FakeRunner(1, 2000ms, &started), o);
  bool created;
  ASSERT_TRUE(f.mgr->Submit(NewJob("run"), &created).ok());
  ASSERT_TRUE(WaitFor([&] { return started.load() > 0; }, "the runner to start"));  // "run" left the queue
  ASSERT_TRUE(f.mgr->Submit(NewJob("q1"), &created).ok());
  ASSERT_TRUE(f.mgr->Submit(NewJob("q2"), &created).ok());
  EXPECT_TRUE(absl::IsResourceExhausted(f.mgr->CheckAccepting()));
  auto full = f.mgr->Submit(NewJob("q3"), &created);
  EXPECT_TRUE(absl::IsResourceExhausted(full.status())) << full.status();
  EXPECT_TRUE(absl::IsNotFound(f.store->GetJob("q3").status()));
  // Cancelling a queued job frees its place.
  auto c = f.mgr->Cancel("q1");
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->job.state(), v1::CANCELLED);
  EXPECT_TRUE(f.mgr->CheckAccepting().ok());
  f.mgr->Cancel("run").IgnoreError();
  f.mgr->Cancel("q2").IgnoreError();
}

// The cancellation reaches the runner through its cancelled() poll (how fast depends on the
// engine's poll rate, which the pipeline tests cover; no wall-clock bound here).
TEST(JobManager, CancelOfARunningJobReachesTheRunner) {
  std::atomic<int> started{0}, stopped{0};
  Fixture f(FakeRunner(1000, 50ms, &started, &stopped));  // 50 s if never stopped
  bool created;
  ASSERT_TRUE(f.mgr->Submit(NewJob("long"), &created).ok());
  ASSERT_TRUE(WaitFor([&] { return started.load() > 0; }, "the runner to start"));
  ASSERT_TRUE(f.mgr->Cancel("long").ok());
  v1::Job j = f.WaitState("long", v1::CANCELLED);
  EXPECT_EQ(j.state(), v1::CANCELLED);
  EXPECT_EQ(stopped.load(), 1);
  EXPECT_EQ(j.error().code(), int(absl::StatusCode::kCancelled));
  EXPECT_TRUE(absl::IsNotFound(f.store->GetBlob("long", "result").status()));
}

TEST(JobManager, TimeLimitFailsTheJob) {
  JobManagerOptions o;
  o.time_limit_seconds = 0.2;
  Fixture f(FakeRunner(1000, 20ms), o);
  bool created;
  ASSERT_TRUE(f.mgr->Submit(NewJob("slow"), &created).ok());
  v1::Job j = f.WaitState("slow", v1::FAILED);
  EXPECT_EQ(j.state(), v1::FAILED);
  EXPECT_EQ(j.error().code(), int(absl::StatusCode::kDeadlineExceeded));
  EXPECT_NE(j.error().message().find("time limit"), std::string::npos) << j.error().message();
}

TEST(JobManager, RunnerErrorFailsTheJobWithItsMessage) {
  Fixture f([](v1::Job&, const StepSink&, const CancelledFn&, std::string*) {
    return absl::InvalidArgumentError("mesh.mesh:12: broken");
  });
  bool created;
  ASSERT_TRUE(f.mgr->Submit(NewJob("bad"), &created).ok());
  v1::Job j = f.WaitState("bad", v1::FAILED);
  EXPECT_EQ(j.error().code(), int(absl::StatusCode::kInvalidArgument));
  EXPECT_EQ(j.error().message(), "mesh.mesh:12: broken");
}

TEST(JobManager, WaitForEventWakesOnNewEvents) {
  std::atomic<int> started{0};
  Fixture f(FakeRunner(3, 100ms, &started));
  bool created;
  ASSERT_TRUE(f.mgr->Submit(NewJob("w"), &created).ok());
  int64_t seen = 0;
  int wakeups = 0;
  const auto until = absl::Now() + absl::Seconds(60);  // a deadline for a lost wake-up, not a speed bound
  while (absl::Now() < until) {
    auto ev = *f.store->ReadEvents("w", seen, 100);
    for (auto& e : ev) {
      EXPECT_EQ(e.sequence(), seen + 1);
      seen = e.sequence();
    }
    if (!ev.empty() && ev.back().has_state_change() && IsTerminal(ev.back().state_change().state())) break;
    if (f.mgr->WaitForEvent("w", seen, absl::Now() + absl::Seconds(5))) ++wakeups;
  }
  EXPECT_EQ(seen, 6);  // QUEUED RUNNING 3 steps SUCCEEDED
  EXPECT_GE(wakeups, 1);
}

// A watcher that read the job as running from the store, then calls WaitForEvent after the job
// ended, must be told to read again: a wait for events of a job that has no more would never end
// (a Python client's wait() hung on a cancelled job so).
TEST(JobManager, WaitForEventOnAJobThatEndedMeanwhileTellsTheCallerToReadAgain) {
  Fixture f(FakeRunner(1, 1ms));
  bool created;
  ASSERT_TRUE(f.mgr->Submit(NewJob("done"), &created).ok());
  f.WaitState("done", v1::SUCCEEDED);
  // As the watcher saw it: the RUNNING event (sequence 2) was the last one.
  EXPECT_TRUE(f.mgr->WaitForEvent("done", 2, absl::Now() + absl::Seconds(60)));
  ASSERT_TRUE(f.mgr->Delete("done").ok());
  EXPECT_TRUE(f.mgr->WaitForEvent("done", 2, absl::Now() + absl::Seconds(60)));
}

TEST(JobManager, RecoversInterruptedJobsAfterACrash) {
  const std::string dir = testing::TempDir();
  {
    // What a killed process leaves behind: one job RUNNING, one QUEUED, one SUCCEEDED.
    auto store = *SqliteJobStore::Open(dir);
    bool created;
    for (auto [id, st] : {std::pair{"r", v1::RUNNING}, {"q", v1::QUEUED}, {"s", v1::SUCCEEDED}}) {
      StoredJob j = NewJob(id);
      j.job.set_state(st);
      ASSERT_TRUE(store->CreateJob(j, &created).ok());
    }
  }
  {
    Fixture f(FakeRunner(1, 1ms), {}, dir);
    EXPECT_EQ(f.WaitState("r", v1::SUCCEEDED).state(), v1::SUCCEEDED);
    EXPECT_EQ(f.WaitState("q", v1::SUCCEEDED).state(), v1::SUCCEEDED);
    EXPECT_EQ(f.store->GetJob("s")->job.state(), v1::SUCCEEDED);
    auto ev = *f.store->ReadEvents("r", 0, 100);
    ASSERT_FALSE(ev.empty());
    EXPECT_EQ(ev[0].state_change().state(), v1::QUEUED);
    EXPECT_NE(ev[0].state_change().reason().find("interrupted"), std::string::npos);
  }
  const std::string dir2 = testing::TempDir();
  {
    auto store = *SqliteJobStore::Open(dir2);
    bool created;
    StoredJob j = NewJob("r");
    j.job.set_state(v1::RUNNING);
    ASSERT_TRUE(store->CreateJob(j, &created).ok());
  }
  JobManagerOptions fail;
  fail.requeue_interrupted = false;
  Fixture g(FakeRunner(1, 1ms), fail, dir2);
  v1::Job r = g.store->GetJob("r")->job;
  EXPECT_EQ(r.state(), v1::FAILED);
  EXPECT_EQ(r.error().message(), "interrupted");
}

TEST(JobManager, ShutdownRequeuesWhatDidNotFinishInTheGracePeriod) {
  const std::string dir = testing::TempDir();
  std::atomic<int> started{0}, stopped{0};
  {
    Fixture f(FakeRunner(1000, 50ms, &started, &stopped), {}, dir);  // 50 s if never stopped
    bool created;
    ASSERT_TRUE(f.mgr->Submit(NewJob("long"), &created).ok());
    ASSERT_TRUE(WaitFor([&] { return started.load() > 0; }, "the runner to start"));
    FinishesWithin([&] { f.mgr->Shutdown(absl::Milliseconds(200)); return 0; },
                   "Shutdown() with a 200 ms grace period to return");
    EXPECT_EQ(stopped.load(), 1);  // stopped through the cancellation poll, not run to its end
    EXPECT_EQ(f.store->GetJob("long")->job.state(), v1::QUEUED);
    bool c;
    EXPECT_TRUE(absl::IsUnavailable(f.mgr->Submit(NewJob("late"), &c).status()));
  }
  Fixture again(FakeRunner(2, 1ms), {}, dir);  // the next start runs it
  v1::Job j = again.WaitState("long", v1::SUCCEEDED);
  EXPECT_EQ(j.state(), v1::SUCCEEDED);
  EXPECT_EQ(j.attempts(), 2);
}

TEST(JobManager, DeleteOfARunningJobRemovesEverything) {
  std::atomic<int> started{0};
  Fixture f(FakeRunner(1000, 20ms, &started));
  bool created;
  ASSERT_TRUE(f.mgr->Submit(NewJob("d"), &created).ok());
  ASSERT_TRUE(WaitFor([&] { return started.load() > 0; }, "the runner to start"));
  ASSERT_TRUE(f.store->PutBlob("d", "input", "x").ok());
  ASSERT_TRUE(f.mgr->Delete("d").ok());
  EXPECT_TRUE(WaitFor([&] { return f.mgr->running() == 0; }, "the deleted job's runner to stop"));
  EXPECT_TRUE(absl::IsNotFound(f.store->GetJob("d").status()));
  EXPECT_TRUE(f.store->ReadEvents("d", 0, 10)->empty());
  EXPECT_FALSE(std::filesystem::exists(f.dir + "/blobs/d"));
}

}  // namespace
}  // namespace tetflow::server
