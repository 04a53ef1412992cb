// tetflow-server as a subprocess: kill -9 with a finished and a running job, restart on the same
// data directory; SIGTERM exits 0 and re-queues what did not finish.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <thread>

#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "server/job_manager.h"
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
struct Subprocess : testing::ServerProcess {
  Subprocess() : ServerProcess(TETFLOW_SERVER_BINARY) {}
};

std::vector<std::string> Args(const std::string& dir, std::vector<std::string> more = {}) {
  std::vector<std::string> a = {"--listen=127.0.0.1:0", "--data=" + dir, "--max_running=2", "--grace=0.5"};
  a.insert(a.end(), more.begin(), more.end());
  return a;
}

void WaitStep(v1::Tetflow::Stub& stub, const std::string& id) {
  ASSERT_TRUE(testing::WaitFor([&] { return !GetJob(stub, id).current_step().empty(); },
                               "job " + id + " to report a step", testing::kWaitLimit, 20ms));
}

const std::map<std::string, std::string> kLong = {
    {"outer_iterations", "1000"}, {"stop_when_stalled", "false"}, {"threads", "1"}};

TEST(ServerRestart, KillMinus9KeepsFinishedAndRequeuesRunningJobs) {
  const std::string dir = testing::TempDir();
  std::string done_id, long_id;
  SegmentedMesh done_mesh;
  {
    Subprocess p;
    ASSERT_TRUE(p.Start(Args(dir)));
    auto stub = testing::Connect(p.address());
    testing::SubmitArgs fast;
    fast.options = {{"outer_iterations", "1"}, {"threads", "1"}};
    v1::Job a;
    ASSERT_TRUE(testing::SubmitMesh(*stub, testing::CubeGrid(3, TwoLabels), fast, &a).ok());
    done_id = a.job_id();
    ASSERT_EQ(testing::WaitTerminal(*stub, done_id, 120).state(), v1::SUCCEEDED);
    ASSERT_TRUE(testing::FetchMesh(*stub, done_id, &done_mesh, nullptr).ok());
    testing::SubmitArgs slow;
    slow.options = kLong;
    v1::Job b;
    ASSERT_TRUE(testing::SubmitMesh(*stub, testing::CubeGrid(5, TwoLabels), slow, &b).ok());
    long_id = b.job_id();
    WaitStep(*stub, long_id);
    ASSERT_EQ(GetJob(*stub, long_id).state(), v1::RUNNING);
    EXPECT_EQ(p.Signal(SIGKILL), -SIGKILL);
  }
  Subprocess p;
  ASSERT_TRUE(p.Start(Args(dir)));
  auto stub = testing::Connect(p.address());
  // Both jobs are listed.
  auto ctx = Ctx();
  v1::ListJobsResponse list;
  ASSERT_TRUE(stub->ListJobs(ctx.get(), v1::ListJobsRequest(), &list).ok());
  ASSERT_EQ(list.jobs_size(), 2);
  EXPECT_EQ(list.jobs(0).job_id(), done_id);
  EXPECT_EQ(list.jobs(1).job_id(), long_id);
  // The finished one still serves its result, unchanged.
  EXPECT_EQ(list.jobs(0).state(), v1::SUCCEEDED);
  SegmentedMesh again;
  ASSERT_TRUE(testing::FetchMesh(*stub, done_id, &again, nullptr).ok());
  std::string why;
  EXPECT_TRUE(testing::SameMesh(again, done_mesh, &why)) << why;
  // The interrupted one was re-queued and runs again (second attempt).
  WaitStep(*stub, long_id);
  v1::Job l = GetJob(*stub, long_id);
  EXPECT_EQ(l.state(), v1::RUNNING);
  EXPECT_EQ(l.attempts(), 2);
  std::vector<v1::JobEvent> ev;
  testing::WatchAll(*stub, long_id, 0, &ev, "", int(l.last_sequence()));
  bool requeued = false;
  for (const auto& e : ev) {
    requeued |= e.has_state_change() && e.state_change().state() == v1::QUEUED &&
                absl::StrContains(e.state_change().reason(), "interrupted");
  }
  EXPECT_TRUE(requeued);
  for (size_t i = 0; i < ev.size(); ++i) EXPECT_EQ(ev[i].sequence(), int64_t(i + 1));

  // SIGTERM: exits 0 (Wait() fails past its deadline: the job would run 1000 rounds), and the
  // running job is kept QUEUED.
  EXPECT_EQ(p.Signal(SIGTERM), 0);
  Subprocess q;
  ASSERT_TRUE(q.Start(Args(dir, {"--on_interrupted=fail"})));
  auto stub2 = testing::Connect(q.address());
  v1::Job after = GetJob(*stub2, long_id);
  // Re-queued by the graceful stop (not "interrupted"), so it runs again: attempt 3.
  EXPECT_NE(after.state(), v1::FAILED) << after.error().message();
  auto cctx = Ctx();
  v1::CancelJobRequest cr;
  cr.set_job_id(long_id);
  v1::Job cj;
  ASSERT_TRUE(stub2->CancelJob(cctx.get(), cr, &cj).ok());
  EXPECT_EQ(testing::WaitTerminal(*stub2, long_id, 10).state(), v1::CANCELLED);
  EXPECT_EQ(q.Signal(SIGTERM), 0);
}

}  // namespace
}  // namespace tetflow::server
