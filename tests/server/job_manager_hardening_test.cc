// JobManager hardening: an exception in a job fails that job alone; a job interrupted by a
// crash in each of its max_attempts runs is FAILED at the next start instead of re-queued.
#include <atomic>
#include <chrono>
#include <new>
#include <stdexcept>
#include <thread>

#include <gtest/gtest.h>

#include "absl/strings/numbers.h"
#include "server/job_manager.h"
#include "server/sqlite_job_store.h"
#include "support/test_support.h"

namespace tetflow::server {
namespace {

using namespace std::chrono_literals;

StoredJob NewJob(const std::string& id) {
  StoredJob j;
  j.job.set_job_id(id);
  return j;
}

v1::Job WaitTerminal(JobStore& store, const std::string& id) {
  const auto until = std::chrono::steady_clock::now() + 20s;
  v1::Job j;
  while (std::chrono::steady_clock::now() < until) {
    j = store.GetJob(id)->job;
    if (IsTerminal(j.state())) return j;
    std::this_thread::sleep_for(5ms);
  }
  return j;
}

TEST(JobManagerHardening, AnExceptionInAJobFailsThatJobAndTheOthersRun) {
  auto store = *SqliteJobStore::Open(testing::TempDir());
  JobRunner runner = [](v1::Job& job, const StepSink&, const CancelledFn&,
                        std::string* result) -> absl::Status {
    if (job.job_id() == "oom") throw std::bad_alloc();
    if (job.job_id() == "bug") throw std::logic_error("broken invariant");
    *result = "ok";
    return absl::OkStatus();
  };
  JobManagerOptions o;
  o.log = false;
  JobManager mgr(store.get(), runner, o);
  ASSERT_TRUE(mgr.Start().ok());
  bool created;
  for (const char* id : {"oom", "bug", "fine"}) ASSERT_TRUE(mgr.Submit(NewJob(id), &created).ok());
  const v1::Job oom = WaitTerminal(*store, "oom");
  EXPECT_EQ(oom.state(), v1::FAILED);
  EXPECT_EQ(oom.error().code(), int(absl::StatusCode::kResourceExhausted));
  EXPECT_NE(oom.error().message().find("out of memory"), std::string::npos) << oom.error().message();
  const v1::Job bug = WaitTerminal(*store, "bug");
  EXPECT_EQ(bug.state(), v1::FAILED);
  EXPECT_NE(bug.error().message().find("broken invariant"), std::string::npos);
  EXPECT_EQ(WaitTerminal(*store, "fine").state(), v1::SUCCEEDED);
  EXPECT_EQ(*store->GetBlob("fine", "result"), "ok");
}

TEST(JobManagerHardening, AJobInterruptedInEachOfItsAttemptsIsFailedNotRequeued) {
  const std::string dir = testing::TempDir();
  {
    auto store = *SqliteJobStore::Open(dir);
    bool created;
    for (auto [id, attempts] : {std::pair{"third", 3}, {"second", 2}}) {
      StoredJob j = NewJob(id);
      j.job.set_state(v1::RUNNING);
      j.job.set_attempts(attempts);
      ASSERT_TRUE(store->CreateJob(j, &created).ok());
    }
  }
  auto store = *SqliteJobStore::Open(dir);
  std::atomic<int> runs{0};
  JobRunner runner = [&](v1::Job&, const StepSink&, const CancelledFn&, std::string* r) {
    ++runs;
    *r = "ok";
    return absl::OkStatus();
  };
  JobManagerOptions o;
  o.log = false;
  ASSERT_EQ(o.max_attempts, 3);
  JobManager mgr(store.get(), runner, o);
  ASSERT_TRUE(mgr.Start().ok());
  const v1::Job third = WaitTerminal(*store, "third");
  EXPECT_EQ(third.state(), v1::FAILED);
  EXPECT_EQ(third.error().code(), int(absl::StatusCode::kAborted));
  EXPECT_NE(third.error().message().find("max_attempts 3"), std::string::npos) << third.error().message();
  const v1::Job second = WaitTerminal(*store, "second");
  EXPECT_EQ(second.state(), v1::SUCCEEDED);
  EXPECT_EQ(second.attempts(), 3);
  EXPECT_EQ(runs.load(), 1);
}


JobRunner Quick() {
  return [](v1::Job&, const StepSink&, const CancelledFn&, std::string* r) {
    *r = "result";
    return absl::OkStatus();
  };
}

// Runs until cancelled.
JobRunner UntilCancelled() {
  return [](v1::Job&, const StepSink&, const CancelledFn& cancelled, std::string*) {
    while (!cancelled()) std::this_thread::sleep_for(5ms);
    return absl::CancelledError("stopped");
  };
}

StoredJob OwnedJob(const std::string& id, const std::string& owner) {
  StoredJob j = NewJob(id);
  j.owner = owner;
  return j;
}

TEST(JobManagerHardening, TheInputIsDroppedOnceTheJobIsTerminalUnlessKept) {
  for (bool keep : {false, true}) {
    auto store = *SqliteJobStore::Open(testing::TempDir());
    JobManagerOptions o;
    o.log = false;
    o.keep_inputs = keep;
    JobManager mgr(store.get(), Quick(), o);
    ASSERT_TRUE(mgr.Start().ok());
    ASSERT_TRUE(store->PutBlob("a", "input", "mesh").ok());
    bool created;
    ASSERT_TRUE(mgr.Submit(NewJob("a"), &created).ok());
    EXPECT_EQ(WaitTerminal(*store, "a").state(), v1::SUCCEEDED);
    EXPECT_EQ(store->GetBlob("a", "input").ok(), keep) << "keep_inputs " << keep;
    EXPECT_EQ(*store->GetBlob("a", "result"), "result");
  }
}

TEST(JobManagerHardening, TerminalJobsAreDeletedAfterTheRetentionTime) {
  auto store = *SqliteJobStore::Open(testing::TempDir());
  JobManagerOptions o;
  o.log = false;
  o.retain = absl::Milliseconds(300);
  JobManager mgr(store.get(), UntilCancelled(), o);
  ASSERT_TRUE(mgr.Start().ok());
  bool created;
  ASSERT_TRUE(mgr.Submit(NewJob("done"), &created).ok());
  ASSERT_TRUE(mgr.Submit(NewJob("waiting"), &created).ok());  // queued behind it
  ASSERT_TRUE(mgr.Cancel("done").ok());
  EXPECT_EQ(WaitTerminal(*store, "done").state(), v1::CANCELLED);
  const auto until = std::chrono::steady_clock::now() + 10s;
  while (store->GetJob("done").ok() && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(20ms);
  EXPECT_TRUE(absl::IsNotFound(store->GetJob("done").status()));
  // A job that is not terminal is kept however old it is.
  EXPECT_TRUE(store->GetJob("waiting").ok());
  mgr.Shutdown(absl::ZeroDuration());
}

TEST(JobManagerHardening, PerTenantQuotasAreResourceExhaustedNamingTheQuota) {
  auto store = *SqliteJobStore::Open(testing::TempDir());
  JobManagerOptions o;
  o.log = false;
  o.max_queued = 100;
  o.tenant_max_active = 2;
  o.tenant_max_jobs = 3;
  o.tenant_max_bytes = 1000;
  JobManager mgr(store.get(), UntilCancelled(), o);
  ASSERT_TRUE(mgr.Start().ok());
  bool created;
  ASSERT_TRUE(mgr.Submit(OwnedJob("a1", "alice"), &created).ok());
  ASSERT_TRUE(mgr.Submit(OwnedJob("a2", "alice"), &created).ok());
  auto third = mgr.Submit(OwnedJob("a3", "alice"), &created);
  EXPECT_TRUE(absl::IsResourceExhausted(third.status())) << third.status();
  EXPECT_NE(third.status().message().find("quota of 2 queued + running jobs"), std::string::npos)
      << third.status();
  // Another tenant is not affected.
  EXPECT_TRUE(mgr.Submit(OwnedJob("b1", "bob"), &created).ok());
  // Cancelled jobs still count as stored jobs: a submit-and-cancel loop ends at the job quota.
  ASSERT_TRUE(mgr.Cancel("a2").ok());
  EXPECT_EQ(WaitTerminal(*store, "a2").state(), v1::CANCELLED);
  ASSERT_TRUE(mgr.Submit(OwnedJob("a3", "alice"), &created).ok());
  ASSERT_TRUE(mgr.Cancel("a3").ok());
  EXPECT_EQ(WaitTerminal(*store, "a3").state(), v1::CANCELLED);
  auto fourth = mgr.Submit(OwnedJob("a4", "alice"), &created);
  EXPECT_TRUE(absl::IsResourceExhausted(fourth.status()));
  EXPECT_NE(fourth.status().message().find("quota of 3 stored jobs"), std::string::npos) << fourth.status();
  // Bytes: what is stored plus the new input.
  ASSERT_TRUE(store->PutBlob("b1", "input", std::string(600, 'x')).ok());
  auto big = mgr.Submit(OwnedJob("b2", "bob"), &created, 500);
  EXPECT_TRUE(absl::IsResourceExhausted(big.status()));
  EXPECT_NE(big.status().message().find("quota of 1000 stored bytes"), std::string::npos) << big.status();
  EXPECT_TRUE(mgr.Submit(OwnedJob("b2", "bob"), &created, 300).ok());
  mgr.Shutdown(absl::ZeroDuration());
}


TEST(JobStoreHardening, PageTokensAreOpaqueAndOnlyResumeTheirTenantsList) {
  auto store = *SqliteJobStore::Open(testing::TempDir());
  bool created;
  for (const char* id : {"a1", "b1", "a2", "b2", "a3"})
    ASSERT_TRUE(store->CreateJob(OwnedJob(id, id[0] == 'a' ? "alice" : "bob"), &created).ok());
  std::vector<std::string> seen;
  std::string token;
  do {
    auto page = store->ListJobs(std::string("alice"), {}, token, 1);
    ASSERT_TRUE(page.ok()) << page.status();
    for (const StoredJob& j : page->jobs) seen.push_back(j.job.job_id());
    token = page->next_page_token;
    int64_t n;
    EXPECT_FALSE(absl::SimpleAtoi(token, &n)) << "a row number: " << token;
    if (!token.empty()) {
      // Bob cannot resume (or learn anything from) Alice's list.
      EXPECT_TRUE(absl::IsInvalidArgument(store->ListJobs(std::string("bob"), {}, token, 1).status()));
    }
  } while (!token.empty());
  EXPECT_EQ(seen, (std::vector<std::string>{"a1", "a2", "a3"}));
}

}  // namespace
}  // namespace tetflow::server
