// Three real tetflow-server processes (the real engine) on one PostgreSQL database started by
// the test: kill -9 the server running a job and another server takes it over (attempt 2);
// watched from a second server across the kill, cancelled from the third; a job submitted to
// one server is run once and fetched from another; every job's events dense.
#include <signal.h>

#include <chrono>
#include <thread>

#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "postgres_test_server.h"
#include "server_test_util.h"
#include "support/test_support.h"
#include "support/wait.h"

namespace tetflow::server {
namespace {

using namespace std::chrono_literals;
using testing::Ctx;

using testing::GetJob;
using testing::TwoLabels;

// tetflow-server of this build, as a child process.
struct ServerProcess : testing::ServerProcess {
  ServerProcess() : testing::ServerProcess(TETFLOW_SERVER_BINARY) {}
};

class PostgresServersTest : public testing::PostgresTest {
 protected:
  std::vector<std::string> Args() const {
    return {"--listen=127.0.0.1:0", "--store=" + Conninfo(), "--lease=1s", "--max_running=1", "--grace=0.5",
            "--quiet"};
  }
};

// The job's events, checked dense from 1; how many runs it started and how many ended well.
void CheckEvents(const std::vector<v1::JobEvent>& ev, int* runs, int* succeeded) {
  *runs = *succeeded = 0;
  for (size_t i = 0; i < ev.size(); ++i) {
    EXPECT_EQ(ev[i].sequence(), int64_t(i) + 1);
    if (!ev[i].has_state_change()) continue;
    *runs += ev[i].state_change().state() == v1::RUNNING;
    *succeeded += ev[i].state_change().state() == v1::SUCCEEDED;
  }
}

TEST_F(PostgresServersTest, ThreeServersOneDatabaseSurviveAKill) {
  ServerProcess s1, s2, s3;
  ASSERT_TRUE(s1.Start(Args())) << "server 1 did not start";
  auto stub1 = testing::Connect(s1.address());
  // A job that runs until cancelled (1000 rounds), so that the kill lands in its middle
  // however fast the machine; server 1 is the only server yet: it runs it.
  testing::SubmitArgs endless;
  endless.options = {{"outer_iterations", "1000"}, {"stop_when_stalled", "false"}, {"threads", "1"}};
  v1::Job k;
  ASSERT_TRUE(testing::SubmitMesh(*stub1, testing::CubeGrid(5, TwoLabels), endless, &k).ok());
  ASSERT_TRUE(testing::WaitFor([&] { return !GetJob(*stub1, k.job_id()).current_step().empty(); },
                               "server 1 to run the job", testing::kWaitLimit, 20ms));
  ASSERT_TRUE(s2.Start(Args())) << "server 2 did not start";
  ASSERT_TRUE(s3.Start(Args())) << "server 3 did not start";
  auto stub2 = testing::Connect(s2.address());
  auto stub3 = testing::Connect(s3.address());

  // Watched live from server 2 across the kill and the take-over.
  std::vector<v1::JobEvent> watched;
  grpc::Status watch_status;
  std::thread watcher([&] { watch_status = testing::WatchAll(*stub2, k.job_id(), 0, &watched); });
  EXPECT_EQ(s1.Signal(SIGKILL), -SIGKILL);
  // Server 2 or 3 re-queues it once the lease (1 s) has expired, and runs it: attempt 2.
  v1::Job taken;
  EXPECT_TRUE(testing::WaitFor(
      [&] {
        taken = GetJob(*stub3, k.job_id());
        return taken.attempts() == 2 && taken.state() == v1::RUNNING && !taken.current_step().empty();
      },
      "another server to take the killed server's job over", testing::kWaitLimit, 20ms))
      << v1::JobState_Name(taken.state()) << " attempt " << taken.attempts();
  // Cancelled from server 3, whichever server runs it now.
  {
    auto ctx = Ctx();
    v1::CancelJobRequest r;
    r.set_job_id(k.job_id());
    v1::Job cj;
    ASSERT_TRUE(stub3->CancelJob(ctx.get(), r, &cj).ok());
  }
  const v1::Job done = testing::WaitTerminal(*stub2, k.job_id(), 30);
  EXPECT_EQ(done.state(), v1::CANCELLED);
  watcher.join();  // bounded: the watch ends with the job, and WatchAll's context has a deadline
  ASSERT_TRUE(watch_status.ok()) << watch_status.error_message();
  int runs = 0, succeeded = 0;
  CheckEvents(watched, &runs, &succeeded);
  EXPECT_EQ(runs, 2);
  EXPECT_EQ(succeeded, 0);
  ASSERT_FALSE(watched.empty());
  EXPECT_EQ(watched.back().sequence(), done.last_sequence());
  EXPECT_EQ(watched.back().state_change().state(), v1::CANCELLED);
  bool requeued = false;
  for (const auto& e : watched)
    requeued |= e.has_state_change() && absl::StrContains(e.state_change().reason(), "lease expired");
  EXPECT_TRUE(requeued) << "no 'lease expired' re-queue in the watched events";

  // Submitted to 2, run by 2 or 3, fetched from 3: run once, to the end.
  testing::SubmitArgs fast;
  fast.options = {{"outer_iterations", "2"}, {"threads", "1"}};
  v1::Job f;
  const SegmentedMesh input = testing::CubeGrid(4, TwoLabels);
  ASSERT_TRUE(testing::SubmitMesh(*stub2, input, fast, &f).ok());
  EXPECT_EQ(testing::WaitTerminal(*stub3, f.job_id(), 60).state(), v1::SUCCEEDED);
  SegmentedMesh result;
  ASSERT_TRUE(testing::FetchMesh(*stub3, f.job_id(), &result, nullptr).ok());
  EXPECT_EQ(result.points.size(), input.points.size());
  std::vector<v1::JobEvent> fev;
  ASSERT_TRUE(testing::WatchAll(*stub3, f.job_id(), 0, &fev).ok());
  CheckEvents(fev, &runs, &succeeded);
  EXPECT_EQ(runs, 1);
  EXPECT_EQ(succeeded, 1);

  // Every server lists the same jobs.
  for (auto* stub : {stub2.get(), stub3.get()}) {
    auto ctx = Ctx();
    v1::ListJobsResponse list;
    ASSERT_TRUE(stub->ListJobs(ctx.get(), v1::ListJobsRequest(), &list).ok());
    ASSERT_EQ(list.jobs_size(), 2);
    EXPECT_EQ(list.jobs(0).job_id(), k.job_id());
    EXPECT_EQ(list.jobs(1).job_id(), f.job_id());
  }
  EXPECT_EQ(s2.Signal(SIGTERM), 0);
  EXPECT_EQ(s3.Signal(SIGTERM), 0);
}

}  // namespace
}  // namespace tetflow::server
