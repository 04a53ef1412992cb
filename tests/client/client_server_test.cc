// The client library and the `tetflow` remote verbs against the real tetflow-server binary,
// started on a loopback port with a temporary --data dir and a token file: submit (arrays, file)
// -> events in order -> result; cancel; errors; a server restart in the middle of a watch.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <thread>

#include "client/cpp/lib/tetflow_client.h"
#include "gtest/gtest.h"
#include "support/server_process.h"
#include "support/test_support.h"

namespace tetflow::client {
namespace {

const char* kToken = "tok-cpp-test";

// tetflow-server with a token file, its stderr appended to DATA/server.log.
class RealServer {
 public:
  explicit RealServer(std::string data) : data_(std::move(data)) {
    std::ofstream(data_ + "/tokens.txt") << kToken << " tester\n";
  }

  bool Start(const std::string& listen = "127.0.0.1:0") {
    tetflow::testing::ServerProcess::Launch l;
    l.stderr_path = data_ + "/server.log";
    return process_.Start({"--data", data_ + "/data", "--listen", listen, "--tokens", data_ + "/tokens.txt",
                           "--grace", "0.2"},
                          l);
  }
  void Stop(int sig = SIGTERM) { process_.Signal(sig); }
  const std::string& address() const { return process_.address(); }

 private:
  std::string data_;
  tetflow::testing::ServerProcess process_{TETFLOW_SERVER_BINARY};
};

int TwoLabels(int i, int, int) { return i < 2 ? 1 : 2; }

SegmentedMesh Grid(int n) { return tetflow::testing::CubeGrid(n, TwoLabels); }

class ClientServer : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = tetflow::testing::TempDir();
    mkdir((dir_ + "/data").c_str(), 0755);
    server_ = std::make_unique<RealServer>(dir_);
    ASSERT_TRUE(server_->Start()) << "tetflow-server did not start; see " << dir_ << "/server.log";
    ConnectOptions o;
    o.address = server_->address();
    o.token = kToken;
    o.retry_seconds = 20;
    auto c = Client::Connect(o);
    ASSERT_TRUE(c.ok());
    client_ = std::move(*c);
  }
  SubmitOptions Fast() {
    SubmitOptions so;
    so.engine_options = {{"outer_iterations", "1"}};
    return so;
  }
  std::string dir_;
  std::unique_ptr<RealServer> server_;
  std::unique_ptr<Client> client_;
};

TEST_F(ClientServer, SubmitArraysWatchEventsInOrderFetchResult) {
  const SegmentedMesh in = Grid(3);
  auto job = client_->Submit(in, Fast());
  ASSERT_TRUE(job.ok()) << job.status();
  std::vector<int64_t> seqs;
  std::vector<std::string> steps;
  auto done = client_->Wait(job->job_id(), [&](const v1::JobEvent& e) {
    seqs.push_back(e.sequence());
    if (e.has_step()) steps.push_back(e.step().step());
    return true;
  });
  ASSERT_TRUE(done.ok()) << done.status();
  EXPECT_EQ(done->state(), v1::SUCCEEDED) << done->error().message();
  for (size_t i = 0; i < seqs.size(); ++i) EXPECT_EQ(seqs[i], int64_t(i) + 1);
  ASSERT_GE(steps.size(), 2u);
  EXPECT_EQ(steps.front(), "input");
  EXPECT_EQ(steps.back(), "final");
  auto r = client_->FetchResult(job->job_id());
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->mesh.points.size(), in.points.size());
  EXPECT_EQ(r->mesh.labels.size(), r->mesh.tets.size());
  EXPECT_EQ(int64_t(r->mesh.tets.size()), done->final_stats().tets());
  EXPECT_EQ(r->header.final_stats().q_min(), done->final_stats().q_min());

  // The same mesh from a file gives the same result (one engine, deterministic).
  const std::string path = dir_ + "/grid.mesh";
  ASSERT_TRUE(WriteMesh(in, path).ok());
  auto job2 = client_->SubmitFile(path, Fast());
  ASSERT_TRUE(job2.ok()) << job2.status();
  ASSERT_EQ(client_->Wait(job2->job_id())->state(), v1::SUCCEEDED);
  auto r2 = client_->FetchResult(job2->job_id());
  ASSERT_TRUE(r2.ok());
  EXPECT_EQ(r2->mesh.tets, r->mesh.tets);
  EXPECT_EQ(r2->mesh.labels, r->mesh.labels);
  ASSERT_EQ(r2->mesh.points.size(), r->mesh.points.size());
  for (size_t i = 0; i < r->mesh.points.size(); ++i)
    EXPECT_LT((r2->mesh.points[i] - r->mesh.points[i]).norm(), 1e-12);

  // To a file in another format: reads back to the same mesh.
  const std::string out = dir_ + "/out.vtu";
  ASSERT_TRUE(client_->FetchResultToFile(job->job_id(), out).ok());
  auto back = ReadMesh(out);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->tets, r->mesh.tets);
  EXPECT_EQ(back->labels, r->mesh.labels);

  auto jobs = client_->ListJobs({v1::SUCCEEDED});
  ASSERT_TRUE(jobs.ok());
  EXPECT_EQ(jobs->size(), 2u);
  EXPECT_TRUE(client_->Delete(job->job_id()).ok());
  EXPECT_EQ(client_->GetJob(job->job_id()).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(ClientServer, CancelARunningJob) {
  SubmitOptions so;
  so.engine_options = {{"outer_iterations", "1000"}, {"stop_when_stalled", "false"}};
  auto job = client_->Submit(Grid(6), so);
  ASSERT_TRUE(job.ok()) << job.status();
  auto stream = client_->Watch(job->job_id());
  v1::JobEvent ev;
  while (stream->Next(&ev) && !ev.has_step()) {
  }
  ASSERT_TRUE(ev.has_step()) << "no step event: " << stream->status();
  ASSERT_TRUE(client_->Cancel(job->job_id()).ok());
  while (stream->Next(&ev)) {
  }
  EXPECT_TRUE(stream->status().ok()) << stream->status();
  ASSERT_TRUE(ev.has_state_change());
  EXPECT_EQ(ev.state_change().state(), v1::CANCELLED);
  EXPECT_EQ(client_->FetchResult(job->job_id()).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST_F(ClientServer, ErrorsCarryTheServersMessage) {
  SubmitOptions so;
  so.engine_options = {{"outer_iterations", "0"}};
  auto bad_opt = client_->Submit(Grid(2), so);
  EXPECT_EQ(bad_opt.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad_opt.status().message().find("outer_iterations"), absl::string_view::npos)
      << bad_opt.status();
  SegmentedMesh bad = Grid(2);
  bad.tets[1][2] = 9999;
  auto bad_mesh = client_->Submit(bad, Fast());
  EXPECT_EQ(bad_mesh.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad_mesh.status().message().find("tet"), absl::string_view::npos) << bad_mesh.status();
  ConnectOptions anon;
  anon.address = server_->address();
  auto c = Client::Connect(anon);
  EXPECT_EQ((*c)->Submit(Grid(2), Fast()).status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ((*c)->ListJobs().status().code(), absl::StatusCode::kUnauthenticated);
}

TEST_F(ClientServer, WatchResumesAcrossAServerRestart) {
  SubmitOptions so;
  so.engine_options = {{"outer_iterations", "1000"}, {"stop_when_stalled", "false"}};
  // Big enough that 1000 rounds outlast the restart (the server's grace is 0.2 s): on Grid(5)
  // the faster engine finished within the grace and the job SUCCEEDED before the restart.
  auto job = client_->Submit(Grid(12), so);
  ASSERT_TRUE(job.ok()) << job.status();
  auto stream = client_->Watch(job->job_id());
  std::vector<v1::JobEvent> events;
  v1::JobEvent ev;
  while (stream->Next(&ev)) {
    events.push_back(ev);
    if (ev.has_step()) break;  // running
  }
  ASSERT_TRUE(!events.empty() && events.back().has_step()) << stream->status();
  const std::string address = server_->address();
  std::thread restart([&] {
    server_->Stop(SIGTERM);  // watchers end UNAVAILABLE; the running job is re-queued
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    ASSERT_TRUE(server_->Start(address)) << "restart failed; see " << dir_ << "/server.log";
  });
  bool resumed_running = false;
  bool cancelled = false;
  while (stream->Next(&ev)) {
    events.push_back(ev);
    if (ev.has_step() && ev.step().attempt() >= 2 && !cancelled) {
      resumed_running = true;  // the job runs again after the restart: stop it
      cancelled = client_->Cancel(job->job_id()).ok();
    }
  }
  restart.join();
  ASSERT_TRUE(stream->status().ok()) << stream->status();
  EXPECT_TRUE(resumed_running);
  for (size_t i = 0; i < events.size(); ++i)
    ASSERT_EQ(events[i].sequence(), int64_t(i) + 1) << "events lost or repeated across the restart";
  ASSERT_TRUE(events.back().has_state_change());
  EXPECT_EQ(events.back().state_change().state(), v1::CANCELLED);
}

#ifdef TETFLOW_CLI_BINARY
int RunCli(const std::string& args, std::string* out = nullptr) {
  const std::string cmd = std::string(TETFLOW_CLI_BINARY) + " " + args + " 2>/dev/null";
  FILE* p = popen(cmd.c_str(), "r");
  std::string text;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) text.append(buf, n);
  const int status = pclose(p);
  if (out) *out = text;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST_F(ClientServer, CliVerbsAndExitCodes) {
  const std::string in = dir_ + "/in.mesh";
  ASSERT_TRUE(WriteMesh(Grid(3), in).ok());
  const std::string token = dir_ + "/token";
  std::ofstream(token) << kToken << "\n";
  const std::string conn = " --server " + server_->address() + " --token-file " + token;
  std::string out;
  ASSERT_EQ(RunCli("submit " + in + conn + " --outer-iterations 1", &out), 0);
  const std::string id = out.substr(0, out.find('\n'));
  ASSERT_FALSE(id.empty());
  EXPECT_EQ(RunCli("watch " + id + conn + " --json", &out), 0);
  EXPECT_NE(out.find("\"state\":\"SUCCEEDED\""), std::string::npos) << out;
  EXPECT_EQ(RunCli("get " + id + " " + dir_ + "/o.msh" + conn), 0);
  EXPECT_TRUE(ReadMesh(dir_ + "/o.msh").ok());
  EXPECT_EQ(RunCli("improve-remote " + in + " " + dir_ + "/i.vtu" + conn + " --set outer_iterations=1", &out), 0);
  EXPECT_NE(out.find("final"), std::string::npos) << out;
  // The local verb hands --server to improve-remote: the same lines.
  std::string local_flavour;
  EXPECT_EQ(RunCli("improve " + in + " " + dir_ + "/j.vtu" + conn + " --outer-iterations 1",
                   &local_flavour), 0);
  EXPECT_TRUE(ReadMesh(dir_ + "/j.vtu").ok());
  auto stats_part = [](const std::string& text) {  // the lines without their timings
    std::string r;
    size_t pos = 0;
    while ((pos = text.find("s Q min", pos)) != std::string::npos) {
      const size_t end = text.find('\n', pos);
      r += text.substr(pos, end - pos) + "\n";
      pos = end;
    }
    return r;
  };
  EXPECT_FALSE(stats_part(out).empty());
  EXPECT_EQ(stats_part(local_flavour), stats_part(out));
  EXPECT_EQ(RunCli("submit " + in + conn + " --outer-iterations 0"), 3);   // kBadInput
  EXPECT_EQ(RunCli("submit " + dir_ + "/nope.mesh" + conn), 4);          // kIoError
  EXPECT_EQ(RunCli("list --server " + server_->address()), 5);             // no token: kServerError
  EXPECT_EQ(RunCli("list --server 127.0.0.1:1 --retry-seconds 0.2"), 5);   // unreachable
  EXPECT_EQ(RunCli("get nope" + conn), 3);                                 // unknown job
  ASSERT_EQ(RunCli("submit " + in + conn + " --outer-iterations 1000 --stop-when-stalled=false", &out), 0);
  const std::string long_id = out.substr(0, out.find('\n'));
  EXPECT_EQ(RunCli("cancel " + long_id + conn), 0);
  EXPECT_EQ(RunCli("watch " + long_id + conn), 7);                         // kJobCancelled
  EXPECT_EQ(RunCli("delete " + id + " " + long_id + conn), 0);
}
#endif

}  // namespace
}  // namespace tetflow::client
