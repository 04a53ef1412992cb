// PostgresJobStore against a real PostgreSQL started by the test: the JobStore contract (as for
// SQLite), chunked meshes, the schema version, and the shared queue's claim / lease calls.
#include "server/postgres_job_store.h"

#include <map>
#include <mutex>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "postgres_test_server.h"
#include "server_test_util.h"
#include "support/wait.h"

namespace tetflow::server {
namespace {

using testing::MakeJob;
using testing::StepEvent;

using testing::PostgresTest;

// Stores event `seq` with `state` (as the job manager does), which frees or keeps the lease.
absl::Status Append(JobStore& s, StoredJob& j, v1::JobState state) {
  j.job.set_state(state);
  j.job.set_last_sequence(j.job.last_sequence() + 1);
  v1::JobEvent e;
  e.set_job_id(j.job.job_id());
  e.set_sequence(j.job.last_sequence());
  e.mutable_state_change()->set_state(state);
  return s.AppendEvent(e, &j);
}

// Stores SUCCEEDED (event and record) and makes `staged` the job's result, as a server that
// finished a run does.
absl::Status Publish(JobStore& s, StoredJob j, const std::string& staged) {
  j.job.set_state(v1::SUCCEEDED);
  j.job.set_last_sequence(j.job.last_sequence() + 1);
  v1::JobEvent e;
  e.set_job_id(j.job.job_id());
  e.set_sequence(j.job.last_sequence());
  e.mutable_state_change()->set_state(v1::SUCCEEDED);
  return s.AppendEventAndPublish(e, j, staged, "result");
}

class PostgresJobStoreTest : public PostgresTest {
 protected:
  std::unique_ptr<PostgresJobStore> Open() {
    auto s = PostgresJobStore::Open(Conninfo());
    EXPECT_TRUE(s.ok()) << s.status();
    return s.ok() ? *std::move(s) : nullptr;
  }
};

TEST_F(PostgresJobStoreTest, CreateGetUpdateAndIdempotencyKey) {
  auto store = Open();
  ASSERT_NE(store, nullptr);
  bool created = false;
  auto a = store->CreateJob(MakeJob("a", "alice", "r1"), &created);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_TRUE(created);
  // Same owner + request id, through another connection (another server): the existing job.
  auto other_server = Open();
  auto again = other_server->CreateJob(MakeJob("b", "alice", "r1"), &created);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_FALSE(created);
  EXPECT_EQ(again->job.job_id(), "a");
  EXPECT_TRUE(absl::IsNotFound(store->GetJob("b").status()));
  auto other = store->CreateJob(MakeJob("c", "bob", "r1"), &created);
  ASSERT_TRUE(other.ok());
  EXPECT_TRUE(created);
  EXPECT_EQ(store->FindByRequestId("bob", "r1")->job.job_id(), "c");
  EXPECT_TRUE(absl::IsNotFound(store->FindByRequestId("carol", "r1").status()));
  // The same job id again (no request id) is refused, not overwritten.
  EXPECT_TRUE(absl::IsAlreadyExists(store->CreateJob(MakeJob("c", "bob"), &created).status()));

  StoredJob upd = *a;
  upd.job.set_state(v1::RUNNING);
  upd.job.set_attempts(1);
  ASSERT_TRUE(store->UpdateJob(upd).ok());
  auto got = other_server->GetJob("a");
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->job.state(), v1::RUNNING);
  EXPECT_EQ(got->owner, "alice");
  EXPECT_EQ(got->job.options().at("outer_iterations"), "1");
  EXPECT_TRUE(absl::IsNotFound(store->UpdateJob(MakeJob("zz", "x"))));
}

TEST_F(PostgresJobStoreTest, EventsAreDenseAndAStaleWriterIsRefused) {
  auto store = Open();
  ASSERT_NE(store, nullptr);
  bool created;
  StoredJob j = *store->CreateJob(MakeJob("j1", ""), &created);
  for (int s = 1; s <= 10; ++s) {
    j.job.set_last_sequence(s);
    ASSERT_TRUE(store->AppendEvent(StepEvent("j1", s, absl::StrCat("step", s)), &j).ok());
  }
  // A writer whose copy is stale (another server stored event 5 already) gets ABORTED, and the
  // record is untouched.
  StoredJob bad = j;
  bad.job.set_last_sequence(99);
  EXPECT_TRUE(absl::IsAborted(store->AppendEvent(StepEvent("j1", 5, "dup"), &bad)));
  EXPECT_EQ(store->GetJob("j1")->job.last_sequence(), 10);
  EXPECT_TRUE(absl::IsNotFound(store->AppendEvent(StepEvent("nope", 1, "x"), nullptr)));
  store.reset();
  store = Open();  // what a restart sees
  auto ev = store->ReadEvents("j1", 3, 4);
  ASSERT_TRUE(ev.ok()) << ev.status();
  ASSERT_EQ(ev->size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ((*ev)[i].sequence(), 4 + i);
    EXPECT_EQ((*ev)[i].step().step(), absl::StrCat("step", 4 + i));
  }
  EXPECT_EQ(store->ReadEvents("j1", 10, 100)->size(), 0u);
  ASSERT_TRUE(store->PutBlob("j1", "input", "x").ok());
  ASSERT_TRUE(store->DeleteJob("j1").ok());
  EXPECT_TRUE(absl::IsNotFound(store->GetJob("j1").status()));
  EXPECT_EQ(store->ReadEvents("j1", 0, 100)->size(), 0u);
  EXPECT_TRUE(absl::IsNotFound(store->GetBlob("j1", "input").status()));
}

TEST_F(PostgresJobStoreTest, ListPagesByOwnerAndState) {
  auto store = Open();
  ASSERT_NE(store, nullptr);
  bool created;
  for (int i = 0; i < 7; ++i) {
    StoredJob j = MakeJob(absl::StrCat("j", i), i % 2 ? "odd" : "even");
    j.job.set_state(i < 4 ? v1::QUEUED : v1::SUCCEEDED);
    ASSERT_TRUE(store->CreateJob(j, &created).ok());
  }
  auto p1 = store->ListJobs(std::string("even"), {}, "", 3);
  ASSERT_TRUE(p1.ok()) << p1.status();
  ASSERT_EQ(p1->jobs.size(), 3u);
  EXPECT_EQ(p1->jobs[0].job.job_id(), "j0");
  EXPECT_EQ(p1->jobs[2].job.job_id(), "j4");
  ASSERT_FALSE(p1->next_page_token.empty());
  auto p2 = store->ListJobs(std::string("even"), {}, p1->next_page_token, 3);
  ASSERT_TRUE(p2.ok()) << p2.status();
  ASSERT_EQ(p2->jobs.size(), 1u);
  EXPECT_EQ(p2->jobs[0].job.job_id(), "j6");
  EXPECT_TRUE(p2->next_page_token.empty());
  // Another tenant's token does not resume this tenant's list.
  EXPECT_TRUE(absl::IsInvalidArgument(store->ListJobs(std::string("odd"), {}, p1->next_page_token, 3).status()));
  auto done = store->ListJobs(std::string("odd"), {v1::SUCCEEDED}, "", 10);
  ASSERT_EQ(done->jobs.size(), 1u);
  EXPECT_EQ(done->jobs[0].job.job_id(), "j5");
  EXPECT_EQ(store->ListJobs(std::nullopt, {v1::QUEUED, v1::RUNNING}, "", 10)->jobs.size(), 4u);
  EXPECT_EQ(*store->CountQueued(), 4);
  EXPECT_TRUE(absl::IsInvalidArgument(store->ListJobs(std::nullopt, {}, "x", 3).status()));
  auto usage = store->Usage("even");
  ASSERT_TRUE(usage.ok()) << usage.status();
  EXPECT_EQ(usage->jobs, 4);
  EXPECT_EQ(usage->active, 2);
}

TEST_F(PostgresJobStoreTest, MeshesAreChunkedAndWholeOrAbsent) {
  auto store = Open();
  ASSERT_NE(store, nullptr);
  bool created;
  ASSERT_TRUE(store->CreateJob(MakeJob("m", "t"), &created).ok());
  // Three and a half chunks of every byte value, NULs included.
  std::string big(PostgresJobStore::kChunkBytes * 7 / 2, '\0');
  for (size_t i = 0; i < big.size(); ++i) big[i] = char((i * 131) % 256);
  ASSERT_TRUE(store->PutBlob("m", "input", big).ok());
  std::string rows;
  ASSERT_TRUE(server_->Psql(db_, "SELECT count(*) FROM blobs WHERE job_id = 'm' AND name = 'input'", &rows));
  EXPECT_EQ(rows, "4");
  EXPECT_EQ(*store->GetBlob("m", "input"), big);
  EXPECT_EQ(store->Usage("t")->bytes, int64_t(big.size()));
  // Read chunk by chunk: four pieces of at most a chunk, in order.
  std::vector<size_t> pieces;
  std::string joined;
  ASSERT_TRUE(store
                  ->ReadBlob("m", "input",
                             [&](absl::string_view p) {
                               pieces.push_back(p.size());
                               joined.append(p.data(), p.size());
                               return absl::OkStatus();
                             })
                  .ok());
  const size_t c = PostgresJobStore::kChunkBytes;
  EXPECT_EQ(pieces, (std::vector<size_t>{c, c, c, c / 2}));
  EXPECT_TRUE(joined == big);
  // A reader that stops after the first piece gets its own error, and the connection is left
  // usable (the rest of the rows was drained).
  int calls = 0;
  absl::Status stopped = store->ReadBlob("m", "input", [&](absl::string_view) {
    ++calls;
    return absl::CancelledError("client went away");
  });
  EXPECT_TRUE(absl::IsCancelled(stopped)) << stopped;
  EXPECT_EQ(calls, 1);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(store->GetBlob("m", "input")->size(), big.size());
  EXPECT_TRUE(absl::IsNotFound(store->ReadBlob("m", "nothing", [](absl::string_view) { return absl::OkStatus(); })));
  // Replaced by a shorter one: no chunk of the old one is left.
  ASSERT_TRUE(store->PutBlob("m", "input", "short").ok());
  EXPECT_EQ(*store->GetBlob("m", "input"), "short");
  ASSERT_TRUE(store->PutBlob("m", "result", "").ok());  // empty, but present
  EXPECT_EQ(*store->GetBlob("m", "result"), "");
  ASSERT_TRUE(store->DeleteBlob("m", "input").ok());
  ASSERT_TRUE(store->DeleteBlob("m", "input").ok());  // OK when absent
  EXPECT_TRUE(absl::IsNotFound(store->GetBlob("m", "input").status()));
  EXPECT_TRUE(absl::IsInvalidArgument(store->PutBlob("../x", "input", "a")));
  // An orphan (input stored, no job row) is kept while it is recent: another server may be
  // between the two writes of a submit.
  ASSERT_TRUE(store->PutBlob("orphan", "input", "o").ok());
  EXPECT_EQ(*store->RemoveUnreferencedBlobs(), 0);
  ASSERT_TRUE(server_->Psql(db_, "UPDATE blobs SET created = now() - interval '2 hours'"));
  EXPECT_EQ(*store->RemoveUnreferencedBlobs(), 1);
  EXPECT_TRUE(absl::IsNotFound(store->GetBlob("orphan", "input").status()));
  EXPECT_EQ(*store->GetBlob("m", "result"), "");
}

TEST_F(PostgresJobStoreTest, SchemaHasAVersionAndANewerOneIsRefused) {
  {
    auto store = Open();
    ASSERT_NE(store, nullptr);
    EXPECT_EQ(*store->SchemaVersion(), PostgresJobStore::kSchemaVersion);
  }
  // Servers starting together create the schema once.
  std::vector<std::thread> t;
  std::atomic<int> ok{0};
  for (int i = 0; i < 3; ++i) t.emplace_back([&] { ok += PostgresJobStore::Open(Conninfo()).ok(); });
  for (auto& x : t) x.join();
  EXPECT_EQ(ok.load(), 3);
  std::string n;
  ASSERT_TRUE(server_->Psql(db_, "SELECT count(*) FROM tetflow_schema", &n));
  EXPECT_EQ(n, "1");
  ASSERT_TRUE(server_->Psql(db_, "UPDATE tetflow_schema SET version = 99"));
  auto s = PostgresJobStore::Open(Conninfo());
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(absl::IsFailedPrecondition(s.status())) << s.status();
  EXPECT_NE(s.status().message().find("99"), std::string::npos) << s.status();
  // A database that is not there: UNAVAILABLE naming the problem, not a hang.
  auto none = PostgresJobStore::Open(server_->Conninfo("no_such_db"));
  ASSERT_FALSE(none.ok());
  EXPECT_TRUE(absl::IsUnavailable(none.status())) << none.status();
  EXPECT_NE(none.status().message().find("no_such_db"), std::string::npos) << none.status();
}

// What a subscription delivered, for the test to wait on.
struct Changes {
  std::mutex mu;
  std::vector<StoreChange> seen;
  int looks = 0;  // "look again" changes (the listening connection is back)
  bool Has(const std::string& id, int64_t seq, v1::JobState state = v1::JOB_STATE_UNSPECIFIED) {
    std::lock_guard<std::mutex> lock(mu);
    for (const StoreChange& c : seen)
      if (c.job_id == id && c.sequence == seq && (state == v1::JOB_STATE_UNSPECIFIED || c.state == state)) return true;
    return false;
  }
  int Looks() {
    std::lock_guard<std::mutex> lock(mu);
    return looks;
  }
};

TEST_F(PostgresJobStoreTest, ReconnectsAfterTheDatabaseRestarts) {
  auto store = Open();
  ASSERT_NE(store, nullptr);
  // Another server's writes are notified to this store's subscriber: events (with or without
  // the record), and deletes.
  Changes changes;
  auto sub = store->SubscribeChanges([&](const StoreChange& c) {
    std::lock_guard<std::mutex> lock(changes.mu);
    if (c.job_id.empty()) ++changes.looks;
    else changes.seen.push_back(c);
  });
  ASSERT_NE(sub, nullptr);
  ASSERT_TRUE(testing::WaitFor([&] { return changes.Looks() >= 1; }, "the subscription to listen"));
  auto other = Open();
  ASSERT_NE(other, nullptr);
  bool created;
  StoredJob n = *other->CreateJob(MakeJob("n", ""), &created);
  ASSERT_TRUE(Append(*other, n, v1::QUEUED).ok());
  ASSERT_TRUE(other->AppendEvent(StepEvent("n", 2, "input"), nullptr).ok());
  ASSERT_TRUE(testing::WaitFor([&] { return changes.Has("n", 1, v1::QUEUED) && changes.Has("n", 2); },
                               "another server's events to be notified"));
  ASSERT_TRUE(other->DeleteJob("n").ok());
  ASSERT_TRUE(testing::WaitFor([&] { return changes.Has("n", StoreChange::kDeleted); }, "a delete to be notified"));
  // A refused (stale) write is not notified: nothing was stored.
  ASSERT_TRUE(store->CreateJob(MakeJob("before", ""), &created).ok());
  StoredJob before = *store->GetJob("before");
  ASSERT_TRUE(Append(*store, before, v1::QUEUED).ok());
  StoredJob stale = before;
  stale.job.set_last_sequence(0);
  EXPECT_TRUE(absl::IsAborted(Append(*other, stale, v1::CANCELLED)));
  ASSERT_TRUE(testing::WaitFor([&] { return changes.Has("before", 1, v1::QUEUED); }, "the submit to be notified"));
  EXPECT_FALSE(changes.Has("before", 1, v1::CANCELLED));
  ASSERT_TRUE(server_->Restart());
  // A call on a connection the restart cut fails UNAVAILABLE (not a hang, not a crash); the
  // connection is re-established for the next one.
  int failures = 0;
  absl::StatusOr<StoredJob> got = absl::UnknownError("not tried");
  for (int i = 0; i < 10 && !got.ok(); ++i) {
    got = store->GetJob("before");
    if (!got.ok()) {
      ++failures;
      EXPECT_TRUE(absl::IsUnavailable(got.status())) << got.status();
    }
  }
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_LE(failures, 4);  // at most once per pooled connection
  EXPECT_TRUE(store->CreateJob(MakeJob("after", ""), &created).ok());
  EXPECT_EQ(store->ListJobs(std::nullopt, {}, "", 10)->jobs.size(), 2u);
  // The listening connection comes back by itself, says so (watchers look again), and
  // notifies the writes after the restart.
  ASSERT_TRUE(testing::WaitFor([&] { return changes.Looks() >= 2; }, "the subscription to listen again"));
  StoredJob after = *store->GetJob("after");
  for (int i = 0; i < 10 && !Append(*other, after, v1::QUEUED).ok(); ++i) after = *store->GetJob("after");
  ASSERT_TRUE(testing::WaitFor([&] { return changes.Has("after", 1, v1::QUEUED); },
                               "a write after the restart to be notified"));
  sub.reset();  // ends (joins) its thread
}

TEST_F(PostgresJobStoreTest, ClaimsTakeTheOldestFreeJobOnceUnderALease) {
  auto a = Open(), b = Open();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  bool created;
  std::vector<StoredJob> jobs;
  for (int i = 0; i < 3; ++i) {
    jobs.push_back(*a->CreateJob(MakeJob(absl::StrCat("q", i), ""), &created));
    // Not claimable before its submit event is stored.
    if (i == 0) {
      EXPECT_EQ(*b->ClaimNext("B", absl::Seconds(30)), "");
    }
    ASSERT_TRUE(Append(*a, jobs.back(), v1::QUEUED).ok());
  }
  EXPECT_EQ(*a->ClaimNext("A", absl::Seconds(30)), "q0");
  EXPECT_EQ(*b->ClaimNext("B", absl::Seconds(30)), "q1");
  // Claimed but still QUEUED (its claimer is about to store RUNNING): not claimed again.
  EXPECT_EQ(*b->ClaimNext("B", absl::Seconds(30)), "q2");
  EXPECT_EQ(*a->ClaimNext("A", absl::Seconds(30)), "");
  StoredJob q0 = *a->GetJob("q0");
  ASSERT_TRUE(Append(*a, q0, v1::RUNNING).ok());
  auto held = a->RenewLeases("A", absl::Seconds(30));
  ASSERT_TRUE(held.ok()) << held.status();
  ASSERT_EQ(held->size(), 1u);
  EXPECT_EQ((*held)[0].job_id, "q0");
  EXPECT_FALSE((*held)[0].cancel_requested);
  ASSERT_TRUE(b->RequestCancel("q0").ok());
  EXPECT_TRUE((*a->RenewLeases("A", absl::Seconds(30)))[0].cancel_requested);
  EXPECT_TRUE(b->ExpiredLeases()->empty());

  // A lease that is not renewed expires: the RUNNING job is reported, a claimed QUEUED one is
  // claimable again.
  StoredJob q1 = *b->GetJob("q1");
  ASSERT_TRUE(Append(*b, q1, v1::RUNNING).ok());
  ASSERT_TRUE(b->RenewLeases("B", absl::Milliseconds(1)).ok());
  std::vector<std::string> expired;
  ASSERT_TRUE(testing::WaitFor(
      [&] {
        expired = *a->ExpiredLeases();
        return !expired.empty();
      },
      "q1's lease to expire"));
  EXPECT_EQ(expired, std::vector<std::string>{"q1"});
  EXPECT_EQ(*a->ClaimNext("A", absl::Seconds(30)), "q2");
  // Re-queueing it (what another server does) frees the lease: its old holder no longer
  // holds it, and its stale copy can no longer write the job.
  StoredJob requeue = *a->GetJob("q1");
  ASSERT_TRUE(Append(*a, requeue, v1::QUEUED).ok());
  EXPECT_TRUE(b->RenewLeases("B", absl::Seconds(30))->empty());
  EXPECT_TRUE(absl::IsAborted(Append(*b, q1, v1::SUCCEEDED)));
  EXPECT_EQ(*b->ClaimNext("B", absl::Seconds(30)), "q1");

  // Result fencing. The attempt that took over (attempt 2) stores its result with its outcome;
  // the stalled run of attempt 1 (its copy stale) wakes up and tries the same: refused, and
  // attempt 2's result is kept.
  StoredJob second = *b->GetJob("q1");
  ASSERT_TRUE(Append(*b, second, v1::RUNNING).ok());
  ASSERT_TRUE(b->PutBlob("q1", "result-attempt2", "new").ok());
  // Nothing staged under that name: refused, and nothing of the outcome stored.
  EXPECT_TRUE(absl::IsFailedPrecondition(Publish(*b, second, "result-attempt9")));
  EXPECT_EQ(b->GetJob("q1")->job.state(), v1::RUNNING);
  second = *b->GetJob("q1");
  ASSERT_TRUE(Publish(*b, second, "result-attempt2").ok());
  EXPECT_EQ(*a->GetBlob("q1", "result"), "new");
  EXPECT_TRUE(absl::IsNotFound(a->GetBlob("q1", "result-attempt2").status()));
  EXPECT_EQ(a->GetJob("q1")->job.state(), v1::SUCCEEDED);
  StoredJob stale = *a->GetJob("q1");
  stale.job.set_state(v1::RUNNING);
  stale.job.set_last_sequence(2);  // what attempt 1 last stored
  ASSERT_TRUE(b->PutBlob("q1", "result-attempt1", "old").ok());
  EXPECT_TRUE(absl::IsAborted(Publish(*b, stale, "result-attempt1")));
  EXPECT_EQ(*a->GetBlob("q1", "result"), "new");
  EXPECT_EQ(a->GetJob("q1")->job.state(), v1::SUCCEEDED);
}

TEST_F(PostgresJobStoreTest, ConcurrentClaimersNeverShareAJob) {
  auto setup = Open();
  ASSERT_NE(setup, nullptr);
  bool created;
  constexpr int kJobs = 40;
  for (int i = 0; i < kJobs; ++i) {
    StoredJob j = *setup->CreateJob(MakeJob(absl::StrCat("c", i), ""), &created);
    ASSERT_TRUE(Append(*setup, j, v1::QUEUED).ok());
  }
  std::mutex mu;
  std::multiset<std::string> claimed;
  std::vector<std::thread> t;
  for (int w = 0; w < 4; ++w)
    t.emplace_back([&, w] {
      auto s = PostgresJobStore::Open(Conninfo());
      if (!s.ok()) return;
      for (;;) {
        auto id = (*s)->ClaimNext(absl::StrCat("w", w), absl::Seconds(60));
        if (!id.ok() || id->empty()) return;
        std::lock_guard<std::mutex> lock(mu);
        claimed.insert(*id);
      }
    });
  for (auto& x : t) x.join();
  EXPECT_EQ(claimed.size(), size_t(kJobs));
  EXPECT_EQ(std::set<std::string>(claimed.begin(), claimed.end()).size(), size_t(kJobs));
}

}  // namespace
}  // namespace tetflow::server
