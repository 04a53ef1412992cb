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

int TwoLabels(int i, int, int) { return i < 2 ? 1 : 2; }

class Subprocess {
 public:
  // Starts the server; waits (bounded) for its "listening on ADDR" line.
  bool Start(const std::vector<std::string>& args) {
    int out[2];
    if (pipe(out) != 0) return false;
    pid_ = fork();
    if (pid_ == 0) {
      dup2(out[1], 1);
      close(out[0]);
      close(out[1]);
      std::vector<char*> argv;
      static std::string bin = TETFLOW_SERVER_BINARY;
      argv.push_back(bin.data());
      for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(bin.c_str(), argv.data());
      _exit(127);
    }
    close(out[1]);
    out_ = out[0];  // kept open until Wait(): the server's later stdout lines must not hit EPIPE
    const auto until = std::chrono::steady_clock::now() + testing::kWaitLimit;
    std::string text;
    for (;;) {
      const size_t nl = text.find('\n');
      if (nl != std::string::npos) {
        const std::string l = text.substr(0, nl);
        text.erase(0, nl + 1);
        if (absl::StartsWith(l, "listening on ")) {
          address_ = l.substr(13);
          while (!address_.empty() && address_.back() == '\r') address_.pop_back();
          return true;
        }
        continue;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          until - std::chrono::steady_clock::now());
      pollfd p{out_, POLLIN, 0};
      if (left.count() <= 0 || poll(&p, 1, int(left.count())) <= 0) {
        ADD_FAILURE() << "tetflow-server printed no 'listening on' line within "
                      << testing::kWaitLimit.count() << " s";
        return false;
      }
      char buf[256];
      const ssize_t n = read(out_, buf, sizeof buf);
      if (n <= 0) return false;  // exited before serving
      text.append(buf, size_t(n));
    }
  }
  // Returns the exit status (or -signal). A process that does not exit within the wait limit is
  // a failure (with a message), then killed.
  int Wait() {
    int st = 0;
    const ::testing::AssertionResult exited = testing::WaitFor([&] { return waitpid(pid_, &st, WNOHANG) == pid_; },
                                         "tetflow-server (pid " + std::to_string(pid_) + ") to exit",
                                         testing::kWaitLimit, 10ms);
    EXPECT_TRUE(exited);
    if (!exited) {
      kill(pid_, SIGKILL);
      waitpid(pid_, &st, 0);
    }
    pid_ = -1;
    if (out_ >= 0) close(out_);
    out_ = -1;
    return WIFEXITED(st) ? WEXITSTATUS(st) : -WTERMSIG(st);
  }
  int Signal(int sig) {
    kill(pid_, sig);
    return Wait();
  }
  ~Subprocess() {
    if (pid_ > 0) Signal(SIGKILL);
  }
  const std::string& address() const { return address_; }

 private:
  pid_t pid_ = -1;
  int out_ = -1;
  std::string address_;
};

std::vector<std::string> Args(const std::string& dir, std::vector<std::string> more = {}) {
  std::vector<std::string> a = {"--listen=127.0.0.1:0", "--data=" + dir, "--max_running=2", "--grace=0.5"};
  a.insert(a.end(), more.begin(), more.end());
  return a;
}

v1::Job Get(v1::Tetflow::Stub& stub, const std::string& id, grpc::Status* status = nullptr) {
  auto ctx = Ctx();
  v1::GetJobRequest r;
  r.set_job_id(id);
  v1::Job j;
  grpc::Status s = stub.GetJob(ctx.get(), r, &j);
  if (status) *status = s;
  return j;
}

void WaitStep(v1::Tetflow::Stub& stub, const std::string& id) {
  ASSERT_TRUE(testing::WaitFor([&] { return !Get(stub, id).current_step().empty(); },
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
    ASSERT_EQ(Get(*stub, long_id).state(), v1::RUNNING);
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
  v1::Job l = Get(*stub, long_id);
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
  v1::Job after = Get(*stub2, long_id);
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
