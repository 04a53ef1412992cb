// SqliteJobStore: records, idempotency keys, events, paging, blobs, and what survives a reopen.
#include "server/sqlite_job_store.h"

#include <filesystem>
#include <map>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"

#include "server_test_util.h"
#include "support/test_support.h"

namespace tetflow::server {
namespace {

using testing::MakeJob;
using testing::StepEvent;

TEST(SqliteJobStore, CreateGetUpdateAndIdempotencyKey) {
  const std::string dir = testing::TempDir();
  auto store = SqliteJobStore::Open(dir);
  ASSERT_TRUE(store.ok()) << store.status();
  bool created = false;
  auto a = (*store)->CreateJob(MakeJob("a", "alice", "r1"), &created);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_TRUE(created);
  // Same owner + request id: the existing job comes back, nothing new is stored.
  auto again = (*store)->CreateJob(MakeJob("b", "alice", "r1"), &created);
  ASSERT_TRUE(again.ok());
  EXPECT_FALSE(created);
  EXPECT_EQ(again->job.job_id(), "a");
  EXPECT_TRUE(absl::IsNotFound((*store)->GetJob("b").status()));
  // Another owner may use the same request id.
  auto other = (*store)->CreateJob(MakeJob("c", "bob", "r1"), &created);
  ASSERT_TRUE(other.ok());
  EXPECT_TRUE(created);
  EXPECT_EQ((*store)->FindByRequestId("bob", "r1")->job.job_id(), "c");
  EXPECT_TRUE(absl::IsNotFound((*store)->FindByRequestId("carol", "r1").status()));

  StoredJob upd = *a;
  upd.job.set_state(v1::RUNNING);
  upd.job.set_attempts(1);
  ASSERT_TRUE((*store)->UpdateJob(upd).ok());
  auto got = (*store)->GetJob("a");
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->job.state(), v1::RUNNING);
  EXPECT_EQ(got->owner, "alice");
  EXPECT_EQ(got->job.options().at("outer_iterations"), "1");
  EXPECT_TRUE(absl::IsNotFound((*store)->UpdateJob(MakeJob("zz", "x"))));
}

TEST(SqliteJobStore, EventsAreOrderedDenseAndSurviveReopen) {
  const std::string dir = testing::TempDir();
  {
    auto store = SqliteJobStore::Open(dir);
    ASSERT_TRUE(store.ok());
    bool created;
    StoredJob j = *(*store)->CreateJob(MakeJob("j1", ""), &created);
    for (int s = 1; s <= 10; ++s) {
      j.job.set_last_sequence(s);
      ASSERT_TRUE((*store)->AppendEvent(StepEvent("j1", s, absl::StrCat("step", s)), &j).ok());
    }
    // A duplicate sequence is refused and leaves the job record untouched.
    StoredJob bad = j;
    bad.job.set_last_sequence(99);
    EXPECT_FALSE((*store)->AppendEvent(StepEvent("j1", 5, "dup"), &bad).ok());
    EXPECT_EQ((*store)->GetJob("j1")->job.last_sequence(), 10);
    ASSERT_TRUE((*store)->PutBlob("j1", "input", std::string("abc\0def", 7)).ok());
  }
  auto store = SqliteJobStore::Open(dir);
  ASSERT_TRUE(store.ok());
  auto ev = (*store)->ReadEvents("j1", 3, 4);
  ASSERT_TRUE(ev.ok());
  ASSERT_EQ(ev->size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ((*ev)[i].sequence(), 4 + i);
    EXPECT_EQ((*ev)[i].step().step(), absl::StrCat("step", 4 + i));
  }
  EXPECT_EQ((*store)->ReadEvents("j1", 10, 100)->size(), 0u);
  EXPECT_EQ(*(*store)->GetBlob("j1", "input"), std::string("abc\0def", 7));
  EXPECT_FALSE(std::filesystem::exists(dir + "/blobs/j1/input.tmp"));

  ASSERT_TRUE((*store)->DeleteJob("j1").ok());
  EXPECT_TRUE(absl::IsNotFound((*store)->GetJob("j1").status()));
  EXPECT_EQ((*store)->ReadEvents("j1", 0, 100)->size(), 0u);
  EXPECT_TRUE(absl::IsNotFound((*store)->GetBlob("j1", "input").status()));
}

TEST(SqliteJobStore, ListPagesByOwnerAndState) {
  auto store = SqliteJobStore::Open(testing::TempDir());
  ASSERT_TRUE(store.ok());
  bool created;
  for (int i = 0; i < 7; ++i) {
    StoredJob j = MakeJob(absl::StrCat("j", i), i % 2 ? "odd" : "even");
    j.job.set_state(i < 4 ? v1::QUEUED : v1::SUCCEEDED);
    ASSERT_TRUE((*store)->CreateJob(j, &created).ok());
  }
  // "even" owns j0 j2 j4 j6; pages of 3 in submission order.
  auto p1 = (*store)->ListJobs(std::string("even"), {}, "", 3);
  ASSERT_TRUE(p1.ok());
  ASSERT_EQ(p1->jobs.size(), 3u);
  EXPECT_EQ(p1->jobs[0].job.job_id(), "j0");
  EXPECT_EQ(p1->jobs[2].job.job_id(), "j4");
  ASSERT_FALSE(p1->next_page_token.empty());
  auto p2 = (*store)->ListJobs(std::string("even"), {}, p1->next_page_token, 3);
  ASSERT_EQ(p2->jobs.size(), 1u);
  EXPECT_EQ(p2->jobs[0].job.job_id(), "j6");
  EXPECT_TRUE(p2->next_page_token.empty());
  auto done = (*store)->ListJobs(std::string("odd"), {v1::SUCCEEDED}, "", 10);
  ASSERT_EQ(done->jobs.size(), 1u);
  EXPECT_EQ(done->jobs[0].job.job_id(), "j5");
  auto all = (*store)->ListJobs(std::nullopt, {v1::QUEUED, v1::RUNNING}, "", 10);
  EXPECT_EQ(all->jobs.size(), 4u);
  EXPECT_TRUE(absl::IsInvalidArgument((*store)->ListJobs(std::nullopt, {}, "x", 3).status()));
}

TEST(SqliteJobStore, RemovesOnlyUnreferencedBlobs) {
  const std::string dir = testing::TempDir();
  auto store = SqliteJobStore::Open(dir);
  ASSERT_TRUE(store.ok());
  bool created;
  ASSERT_TRUE((*store)->CreateJob(MakeJob("kept", ""), &created).ok());
  ASSERT_TRUE((*store)->PutBlob("kept", "input", "k").ok());
  ASSERT_TRUE((*store)->PutBlob("orphan", "input", "o").ok());  // no job row
  auto n = (*store)->RemoveUnreferencedBlobs();
  ASSERT_TRUE(n.ok()) << n.status();
  EXPECT_EQ(*n, 1);
  EXPECT_EQ(*(*store)->GetBlob("kept", "input"), "k");
  EXPECT_FALSE(std::filesystem::exists(dir + "/blobs/orphan"));
}

TEST(SqliteJobStore, RejectsUnsafeBlobNames) {
  auto store = SqliteJobStore::Open(testing::TempDir());
  ASSERT_TRUE(store.ok());
  EXPECT_TRUE(absl::IsInvalidArgument((*store)->PutBlob("../x", "input", "a")));
  EXPECT_TRUE(absl::IsInvalidArgument((*store)->GetBlob("j", "../../etc").status()));
}

}  // namespace
}  // namespace tetflow::server
