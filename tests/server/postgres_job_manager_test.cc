// Several JobManagers (servers) on one PostgreSQL database, with a fake runner: one shared
// queue, each job run once, a job watchable, cancellable and deletable from a server that does
// not run it, and a dead server's job re-queued after its lease as a new attempt.
#include <atomic>
#include <chrono>
#include <map>
#include <mutex>
#include <thread>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "postgres_test_server.h"
#include "server/job_access.h"
#include "server/job_manager.h"
#include "server/postgres_job_store.h"
#include "server_test_util.h"
#include "support/wait.h"

namespace tetflow::server {
namespace {

using testing::NewJob;

using namespace std::chrono_literals;
using testing::FinishesWithin;
using testing::WaitFor;

// Counts, per job id, how many runs started, ended by cancellation, and finished.
struct Runs {
  std::mutex mu;
  std::map<std::string, int> started, stopped, finished;
  std::map<std::string, std::string> server;  // the last server that started it
  int Get(std::map<std::string, int>& m, const std::string& id) {
    std::lock_guard<std::mutex> lock(mu);
    return m[id];
  }
};

// `steps` step events `pause` apart, polling cancellation.
JobRunner FakeRunner(Runs* runs, const std::string& name, int steps, std::chrono::milliseconds pause) {
  return [=](v1::Job& job, const StepSink& on_step, const CancelledFn& cancelled,
             std::string* result) -> absl::Status {
    {
      std::lock_guard<std::mutex> lock(runs->mu);
      ++runs->started[job.job_id()];
      runs->server[job.job_id()] = name;
    }
    for (int i = 0; i < steps; ++i) {
      const auto until = std::chrono::steady_clock::now() + pause;
      while (std::chrono::steady_clock::now() < until) {
        if (cancelled()) {
          std::lock_guard<std::mutex> lock(runs->mu);
          ++runs->stopped[job.job_id()];
          return absl::CancelledError("stopped");
        }
        std::this_thread::sleep_for(2ms);
      }
      v1::StepEvent e;
      e.set_step(i == 0 ? "input" : "interior_smoothing");
      e.set_iteration(i);
      on_step(e);
    }
    *result = "result of " + job.job_id();
    std::lock_guard<std::mutex> lock(runs->mu);
    ++runs->finished[job.job_id()];
    return absl::OkStatus();
  };
}

// One "server": its own connection and job manager.
struct Server {
  std::unique_ptr<PostgresJobStore> store;
  std::unique_ptr<JobManager> mgr;
};

class PostgresJobManagerTest : public testing::PostgresTest {
 protected:
  Server StartServer(const std::string& name, JobRunner runner, JobManagerOptions o = {}) {
    Server s;
    auto st = PostgresJobStore::Open(Conninfo());
    EXPECT_TRUE(st.ok()) << st.status();
    if (!st.ok()) return s;
    s.store = *std::move(st);
    o.log = false;
    o.server_id = name;
    o.lease = lease_;
    o.claim_poll = absl::Milliseconds(20);
    // Watchers of jobs run by another server are woken by the store's notifications alone: the
    // safety-net read never comes within a test.
    o.watch_poll = absl::Minutes(10);
    s.mgr = std::make_unique<JobManager>(s.store.get(), std::move(runner), o);
    EXPECT_TRUE(s.mgr->Start().ok());
    return s;
  }
  v1::Job WaitState(JobStore& store, const std::string& id, v1::JobState want) {
    v1::Job j;
    EXPECT_TRUE(WaitFor(
        [&] {
          auto g = store.GetJob(id);
          if (g.ok()) j = g->job;
          return g.ok() && j.state() == want;
        },
        "job " + id + " to reach state " + v1::JobState_Name(want)))
        << "last state " << v1::JobState_Name(j.state());
    return j;
  }
  // Every event of the job, checked dense from 1.
  std::vector<v1::JobEvent> Events(JobStore& store, const std::string& id) {
    auto ev = store.ReadEvents(id, 0, 100000);
    EXPECT_TRUE(ev.ok()) << ev.status();
    if (!ev.ok()) return {};
    for (size_t i = 0; i < ev->size(); ++i) EXPECT_EQ((*ev)[i].sequence(), int64_t(i) + 1) << id;
    return *ev;
  }
  // What a server that died while running `id` leaves: the job RUNNING (its attempt
  // `earlier` + 1) under a short lease that nobody renews.
  ::testing::AssertionResult LeaveRunning(const std::string& id, int earlier) {
    auto dead = PostgresJobStore::Open(Conninfo());
    if (!dead.ok()) return ::testing::AssertionFailure() << dead.status();
    bool created;
    StoredJob j = NewJob(id);
    j.job.set_attempts(earlier);
    auto c = (*dead)->CreateJob(j, &created);
    if (!c.ok()) return ::testing::AssertionFailure() << c.status();
    j = *c;
    auto append = [&](v1::JobState st) {
      j.job.set_state(st);
      j.job.set_last_sequence(j.job.last_sequence() + 1);
      if (st == v1::RUNNING) j.job.set_attempts(j.job.attempts() + 1);
      v1::JobEvent e;
      e.set_job_id(id);
      e.set_sequence(j.job.last_sequence());
      e.mutable_state_change()->set_state(st);
      return (*dead)->AppendEvent(e, &j);
    };
    if (absl::Status s = append(v1::QUEUED); !s.ok()) return ::testing::AssertionFailure() << s;
    auto claimed = (*dead)->ClaimNext("dead", absl::Milliseconds(300));
    if (!claimed.ok() || *claimed != id) return ::testing::AssertionFailure() << "claim: " << claimed.status();
    if (absl::Status s = append(v1::RUNNING); !s.ok()) return ::testing::AssertionFailure() << s;
    return ::testing::AssertionSuccess();
  }
  absl::Duration lease_ = absl::Seconds(10);
};

TEST_F(PostgresJobManagerTest, TwoServersShareOneQueueAndRunEachJobOnce) {
  Runs runs;
  JobManagerOptions o;
  o.max_running = 2;
  Server a = StartServer("A", FakeRunner(&runs, "A", 3, 20ms), o);
  Server b = StartServer("B", FakeRunner(&runs, "B", 3, 20ms), o);
  ASSERT_TRUE(a.mgr && b.mgr);
  constexpr int kJobs = 16;
  for (int i = 0; i < kJobs; ++i) {
    bool created;
    // All submitted to A: B takes its share from the database.
    ASSERT_TRUE(a.mgr->Submit(NewJob(absl::StrCat("j", i)), &created).ok());
  }
  for (int i = 0; i < kJobs; ++i) {
    const std::string id = absl::StrCat("j", i);
    const v1::Job j = WaitState(*b.store, id, v1::SUCCEEDED);
    EXPECT_EQ(j.attempts(), 1) << id;
    EXPECT_EQ(*b.store->GetBlob(id, "result"), "result of " + id);
    // Published with the outcome from the attempt's own name, which is gone.
    EXPECT_TRUE(absl::IsNotFound(b.store->GetBlob(id, "result-attempt1").status()));
    EXPECT_EQ(runs.Get(runs.started, id), 1) << id;
    const auto ev = Events(*b.store, id);
    ASSERT_EQ(ev.size(), 6u) << id;  // QUEUED, RUNNING, 3 steps, SUCCEEDED
    EXPECT_EQ(ev.back().state_change().state(), v1::SUCCEEDED);
  }
  std::map<std::string, int> per_server;
  for (auto& [id, s] : runs.server) ++per_server[s];
  EXPECT_GT(per_server["B"], 0) << "server B ran none of the jobs submitted to A";
  EXPECT_EQ(per_server["A"] + per_server["B"], kJobs);
  // Idempotent submit across servers: the request id names A's job on B.
  bool created = true;
  auto first = a.mgr->Submit(NewJob("r-a", "req-1"), &created);
  ASSERT_TRUE(first.ok() && created);
  auto second = b.mgr->Submit(NewJob("r-b", "req-1"), &created);
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_FALSE(created);
  EXPECT_EQ(second->job.job_id(), "r-a");
}

TEST_F(PostgresJobManagerTest, WatchCancelAndDeleteFromTheOtherServer) {
  Runs runs;
  // A runs the (long) job; B starts once A has it, so B only answers about it.
  Server a = StartServer("A", FakeRunner(&runs, "A", 100000, 5ms));
  ASSERT_TRUE(a.mgr);
  bool created;
  ASSERT_TRUE(a.mgr->Submit(NewJob("w"), &created).ok());
  WaitState(*a.store, "w", v1::RUNNING);
  Server b = StartServer("B", FakeRunner(&runs, "B", 100000, 5ms));
  ASSERT_TRUE(b.mgr);
  // Watch on B, live, while A runs it: at least a few step events arrive, then the end.
  std::vector<v1::JobEvent> seen;
  std::mutex seen_mu;
  absl::Status watch_end;
  std::thread watcher([&] {
    watch_end = FinishesWithin(
        [&] {
          return FollowJobEvents(
              *b.mgr, "w", 0,
              [&](const v1::JobEvent& e) {
                std::lock_guard<std::mutex> lock(seen_mu);
                seen.push_back(e);
                return true;
              },
              [] { return absl::OkStatus(); });
        },
        "B's watch of the job A runs to end");
  });
  ASSERT_TRUE(WaitFor(
      [&] {
        std::lock_guard<std::mutex> lock(seen_mu);
        return seen.size() >= 5;
      },
      "B's watch to deliver A's step events"));
  auto c = b.mgr->Cancel("w");
  ASSERT_TRUE(c.ok()) << c.status();
  const v1::Job j = WaitState(*b.store, "w", v1::CANCELLED);
  watcher.join();
  EXPECT_TRUE(watch_end.ok()) << watch_end;
  EXPECT_EQ(runs.Get(runs.stopped, "w"), 1);
  EXPECT_EQ(runs.server["w"], "A");
  EXPECT_EQ(j.attempts(), 1);
  {
    std::lock_guard<std::mutex> lock(seen_mu);
    ASSERT_FALSE(seen.empty());
    for (size_t i = 0; i < seen.size(); ++i) EXPECT_EQ(seen[i].sequence(), int64_t(i) + 1);
    EXPECT_EQ(seen.back().state_change().state(), v1::CANCELLED);
    EXPECT_EQ(seen.back().sequence(), j.last_sequence());
  }

  // Delete from B while A runs it: A stops the run and stores nothing more.
  ASSERT_TRUE(a.mgr->Submit(NewJob("d"), &created).ok());
  ASSERT_TRUE(WaitFor([&] { return runs.Get(runs.started, "d") == 1; }, "job d to start"));
  ASSERT_TRUE(b.mgr->Delete("d").ok());
  ASSERT_TRUE(WaitFor([&] { return runs.Get(runs.stopped, "d") == 1; }, "A to stop the deleted job"));
  EXPECT_TRUE(absl::IsNotFound(a.store->GetJob("d").status()));
  EXPECT_TRUE(a.store->ReadEvents("d", 0, 10)->empty());
  EXPECT_TRUE(absl::IsNotFound(a.store->GetBlob("d", "result").status()));
}

TEST_F(PostgresJobManagerTest, ADeadServersJobIsRequeuedAfterItsLeaseAndRunOnce) {
  lease_ = absl::Seconds(1);
  ASSERT_TRUE(LeaveRunning("k", 0));
  Runs runs;
  Server b = StartServer("B", FakeRunner(&runs, "B", 2, 10ms));
  ASSERT_TRUE(b.mgr);
  const v1::Job j = WaitState(*b.store, "k", v1::SUCCEEDED);
  EXPECT_EQ(j.attempts(), 2);
  EXPECT_EQ(runs.Get(runs.started, "k"), 1);
  const auto ev = Events(*b.store, "k");
  bool requeued = false;
  for (const auto& e : ev)
    requeued |= e.has_state_change() && e.state_change().state() == v1::QUEUED &&
                e.state_change().reason().find("lease expired") != std::string::npos;
  EXPECT_TRUE(requeued) << "no 'lease expired' re-queue event";
}

TEST_F(PostgresJobManagerTest, AJobThatKeepsKillingItsServersFailsAtMaxAttempts) {
  lease_ = absl::Seconds(1);
  ASSERT_TRUE(LeaveRunning("x", 2));  // two servers died running it before
  Runs runs;
  Server b = StartServer("B", FakeRunner(&runs, "B", 1, 1ms));
  ASSERT_TRUE(b.mgr);
  const v1::Job j = WaitState(*b.store, "x", v1::FAILED);
  EXPECT_NE(j.error().message().find("max_attempts"), std::string::npos) << j.error().message();
  EXPECT_EQ(runs.Get(runs.started, "x"), 0);
}

TEST_F(PostgresJobManagerTest, ACancelSentToADeadServerStillCancels) {
  lease_ = absl::Seconds(1);
  ASSERT_TRUE(LeaveRunning("c", 0));
  {
    auto other = PostgresJobStore::Open(Conninfo());
    ASSERT_TRUE(other.ok());
    ASSERT_TRUE((*other)->RequestCancel("c").ok());  // what Cancel does for a job run elsewhere
  }
  // The request outlives the re-queue: the next server to take the job cancels it.
  Runs runs;
  Server b = StartServer("B", FakeRunner(&runs, "B", 100000, 5ms));
  ASSERT_TRUE(b.mgr);
  const v1::Job j = WaitState(*b.store, "c", v1::CANCELLED);
  EXPECT_EQ(runs.Get(runs.finished, "c"), 0);
  Events(*b.store, "c");
}

TEST_F(PostgresJobManagerTest, ATenantsQuotaHoldsAcrossServers) {
  Runs runs;
  JobManagerOptions o;
  o.tenant_max_active = 2;
  // Jobs that run until the test ends: every accepted job stays active.
  Server a = StartServer("A", FakeRunner(&runs, "A", 100000, 5ms), o);
  Server b = StartServer("B", FakeRunner(&runs, "B", 100000, 5ms), o);
  ASSERT_TRUE(a.mgr && b.mgr);
  std::atomic<int> accepted{0}, refused{0}, other{0};
  std::vector<std::thread> t;
  for (int i = 0; i < 8; ++i)
    t.emplace_back([&, i] {
      StoredJob j = NewJob(absl::StrCat("q", i));
      j.owner = "tenant";
      bool created;
      auto r = (i % 2 ? b : a).mgr->Submit(j, &created);
      if (r.ok()) ++accepted;
      else if (absl::IsResourceExhausted(r.status())) ++refused;
      else ++other;
    });
  for (auto& x : t) x.join();
  EXPECT_EQ(accepted.load(), 2);
  EXPECT_EQ(refused.load(), 6);
  EXPECT_EQ(other.load(), 0);
  EXPECT_EQ(a.store->Usage("tenant")->active, 2);
}

TEST_F(PostgresJobManagerTest, TheQueueBoundHoldsAcrossServers) {
  Runs runs;
  JobManagerOptions o;
  o.max_queued = 4;
  // Each server's one worker takes a job that runs until the test ends; the rest stay QUEUED.
  std::vector<Server> servers;
  for (const char* name : {"A", "B", "C"}) servers.push_back(StartServer(name, FakeRunner(&runs, name, 100000, 5ms), o));
  for (const Server& s : servers) ASSERT_TRUE(s.mgr);
  JobStore& store = *servers[0].store;
  // Rounds of concurrent submits to the three servers: none may pass the bound, however the
  // submits interleave. Between rounds the queued jobs are cancelled (freeing the queue).
  for (int round = 0; round < 8; ++round) {
    std::atomic<int> accepted{0}, other{0};
    std::vector<std::thread> t;
    for (int i = 0; i < 18; ++i)
      t.emplace_back([&, i] {
        bool created;
        auto r = servers[size_t(i % 3)].mgr->Submit(NewJob(absl::StrCat("b", round, "-", i)), &created);
        if (r.ok()) ++accepted;
        else if (!absl::IsResourceExhausted(r.status())) ++other;
      });
    for (auto& x : t) x.join();
    EXPECT_EQ(other.load(), 0);
    const int64_t queued = *store.CountQueued();
    EXPECT_LE(queued, o.max_queued) << "round " << round << ": " << accepted.load() << " accepted";
    EXPECT_GE(accepted.load(), 1);
    auto page = store.ListJobs(std::nullopt, {v1::QUEUED}, "", 100);
    ASSERT_TRUE(page.ok());
    for (const StoredJob& j : page->jobs) ASSERT_TRUE(servers[0].mgr->Cancel(j.job.job_id()).ok());
  }
}

TEST_F(PostgresJobManagerTest, ShutdownRequeuesForTheOtherServer) {
  Runs runs;
  Server a = StartServer("A", FakeRunner(&runs, "A", 100000, 5ms));
  ASSERT_TRUE(a.mgr);
  bool created;
  ASSERT_TRUE(a.mgr->Submit(NewJob("s"), &created).ok());
  ASSERT_TRUE(WaitFor([&] { return runs.Get(runs.started, "s") == 1; }, "job s to start on A"));
  FinishesWithin([&] { a.mgr->Shutdown(absl::ZeroDuration()); return 0; }, "A's shutdown");
  EXPECT_EQ(a.store->GetJob("s")->job.state(), v1::QUEUED);
  Runs runs_b;
  Server b = StartServer("B", FakeRunner(&runs_b, "B", 2, 5ms));
  ASSERT_TRUE(b.mgr);
  const v1::Job j = WaitState(*b.store, "s", v1::SUCCEEDED);
  EXPECT_EQ(j.attempts(), 2);
  EXPECT_EQ(runs_b.Get(runs_b.finished, "s"), 1);
  Events(*b.store, "s");
}

}  // namespace
}  // namespace tetflow::server
