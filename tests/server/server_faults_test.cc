// Faults, with tetflow-server as a subprocess: kill -9 many times while jobs are queued and
// running (nothing accepted is lost, event sequences stay dense, every job ends SUCCEEDED); a
// full disk (RLIMIT_FSIZE): a clear error, nothing left behind, no descriptor leaked, and the
// server keeps serving; a client that stops sending or never reads does not hold it. Bounded:
// about a minute in all.
#include <signal.h>
#include <sys/resource.h>

#include <chrono>
#include <filesystem>
#include <random>
#include <thread>

#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "core/io/mesh_io.h"
#include "server/job_manager.h"
#include "server_test_util.h"
#include "support/test_support.h"

namespace tetflow::server {
namespace {

using namespace std::chrono_literals;
using testing::Ctx;

// tetflow-server, started with RLIMIT_FSIZE = fsize bytes when fsize > 0.
struct Server : testing::ServerProcess {
  Server() : testing::ServerProcess(TETFLOW_SERVER_BINARY) {}
  bool Start(const std::vector<std::string>& args, rlim_t fsize = 0) {
    Launch l;
    l.file_size_limit = fsize;
    return ServerProcess::Start(args, l);
  }
};

std::vector<std::string> Args(const std::string& dir, std::vector<std::string> more = {}) {
  std::vector<std::string> a = {"--listen=127.0.0.1:0", "--data=" + dir, "--quiet", "--grace=0.2"};
  a.insert(a.end(), more.begin(), more.end());
  return a;
}

v1::Job Get(v1::Tetflow::Stub& stub, const std::string& id) {
  auto ctx = Ctx("", 10);
  v1::GetJobRequest r;
  r.set_job_id(id);
  v1::Job j;
  stub.GetJob(ctx.get(), r, &j);
  return j;
}

int TwoLabels(int i, int, int) { return i < 2 ? 1 : 2; }

TEST(ServerFaults, KillMinus9ManyTimesLosesNothingAndEveryJobSucceeds) {
  const std::string dir = testing::TempDir();
  // No attempt limit here: a job may be running at several of the kills.
  const auto args = Args(dir, {"--max_running=2", "--max_attempts=0"});
  Server s;
  ASSERT_TRUE(s.Start(args));
  auto stub = testing::Connect(s.address());
  const SegmentedMesh mesh = testing::CubeGrid(3, TwoLabels);
  testing::SubmitArgs a;
  a.options = {{"outer_iterations", "2"}, {"threads", "1"}};
  std::vector<std::string> ids;
  for (int i = 0; i < 8; ++i) {
    v1::Job j;
    a.request_id = absl::StrCat("kill-", i);
    ASSERT_TRUE(testing::SubmitMesh(*stub, mesh, a, &j).ok());
    ids.push_back(j.job_id());
  }
  std::mt19937 rng(7);
  for (int k = 0; k < 10; ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50 + rng() % 250));
    EXPECT_EQ(s.Signal(SIGKILL), -SIGKILL);
    ASSERT_TRUE(s.Start(args)) << "restart " << k;
    stub = testing::Connect(s.address());
  }
  for (const std::string& id : ids) {
    const v1::Job j = testing::WaitTerminal(*stub, id, 120);
    EXPECT_EQ(j.state(), v1::SUCCEEDED) << id << " " << j.error().message();
    std::vector<v1::JobEvent> ev;
    ASSERT_TRUE(testing::WatchAll(*stub, id, 0, &ev).ok());
    ASSERT_FALSE(ev.empty());
    for (size_t i = 0; i < ev.size(); ++i) ASSERT_EQ(ev[i].sequence(), int64_t(i + 1)) << id;
    EXPECT_EQ(ev.back().state_change().state(), v1::SUCCEEDED);
    EXPECT_EQ(int64_t(ev.size()), j.last_sequence());
  }
}

TEST(ServerFaults, AFullDiskIsAClearErrorLeavesNothingBehindAndTheServerKeepsServing) {
  const std::string dir = testing::TempDir();
  Server s;
  // 1 MiB per file: the store's database stays below it, a large input does not fit.
  ASSERT_TRUE(s.Start(Args(dir), 1 << 20));
  auto stub = testing::Connect(s.address());
  const SegmentedMesh big = testing::CubeGrid(24);  // ~83 000 tets: a stored blob of ~1.8 MB
  testing::SubmitArgs a;
  a.options = {{"outer_iterations", "1"}, {"threads", "1"}};
  a.chunk_bytes = 1 << 20;
  v1::Job j;
  grpc::Status st = testing::SubmitMesh(*stub, big, a, &j);
  ASSERT_TRUE(st.ok() == false);
  EXPECT_EQ(st.error_code(), grpc::RESOURCE_EXHAUSTED) << st.error_message();
  EXPECT_NE(st.error_message().find("File too large"), std::string::npos) << st.error_message();
  const int fds = s.OpenFds();
  for (int i = 0; i < 5; ++i) testing::SubmitMesh(*stub, big, a, &j);
  EXPECT_LE(s.OpenFds(), fds) << "descriptors leaked by failed writes";
  // Nothing half-written is left.
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir + "/blobs"))
    EXPECT_FALSE(absl::EndsWith(e.path().string(), ".tmp")) << e.path();
  // Still serving.
  ASSERT_TRUE(s.Alive());
  ASSERT_TRUE(testing::SubmitMesh(*stub, testing::CubeGrid(2), a, &j).ok());
  EXPECT_EQ(testing::WaitTerminal(*stub, j.job_id(), 60).state(), v1::SUCCEEDED);
}

TEST(ServerFaults, AClientThatStopsSendingOrNeverReadsDoesNotHoldTheServer) {
  const std::string dir = testing::TempDir();
  Server s;
  ASSERT_TRUE(s.Start(Args(dir, {"--submit_idle=1"})));
  auto stub = testing::Connect(s.address());
  // A submit that sends its header and then nothing.
  auto ctx = Ctx("", 30);
  v1::Job resp;
  auto writer = stub->SubmitJob(ctx.get(), &resp);
  v1::SubmitJobRequest h;
  h.mutable_header()->set_encoding(v1::MESH_ENCODING_ARRAYS);
  ASSERT_TRUE(writer->Write(h));
  // Without WritesDone: the server gives up after --submit_idle (CANCELLED here), long before
  // this client's own 30 s deadline (DEADLINE_EXCEEDED) would end the call.
  grpc::Status st = writer->Finish();
  EXPECT_EQ(st.error_code(), grpc::CANCELLED) << st.error_message();
  // A submit of empty chunks is refused after a bounded number of messages.
  {
    auto c2 = Ctx("", 30);
    auto w2 = stub->SubmitJob(c2.get(), &resp);
    ASSERT_TRUE(w2->Write(h));
    v1::SubmitJobRequest empty;
    empty.mutable_chunk();
    for (int i = 0; i < 10000 && w2->Write(empty); ++i) {
    }
    w2->WritesDone();
    grpc::Status s2 = w2->Finish();
    EXPECT_EQ(s2.error_code(), grpc::RESOURCE_EXHAUSTED) << s2.error_message();
  }
  // A finished job whose result is fetched by a client that never reads.
  testing::SubmitArgs a;
  a.options = {{"outer_iterations", "1"}, {"threads", "1"}};
  v1::Job j;
  ASSERT_TRUE(testing::SubmitMesh(*stub, testing::CubeGrid(12), a, &j).ok());
  ASSERT_EQ(testing::WaitTerminal(*stub, j.job_id(), 60).state(), v1::SUCCEEDED);
  std::vector<std::unique_ptr<grpc::ClientContext>> ctxs;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::FetchResultResponse>>> readers;
  for (int i = 0; i < 8; ++i) {
    ctxs.push_back(Ctx("", 60));
    v1::FetchResultRequest r;
    r.set_job_id(j.job_id());
    r.set_encoding(v1::MESH_ENCODING_FILE);
    r.set_format("mesh");
    r.set_chunk_bytes(16 << 10);
    readers.push_back(stub->FetchResult(ctxs.back().get(), r));
  }
  // Others are served meanwhile (each call below has a deadline: a held server fails them).
  EXPECT_EQ(Get(*stub, j.job_id()).state(), v1::SUCCEEDED);
  v1::Job k;
  ASSERT_TRUE(testing::SubmitMesh(*stub, testing::CubeGrid(2), a, &k).ok());
  EXPECT_EQ(testing::WaitTerminal(*stub, k.job_id(), 60).state(), v1::SUCCEEDED);
  for (auto& c : ctxs) c->TryCancel();
  for (auto& r : readers) r->Finish();
  readers.clear();
}

}  // namespace
}  // namespace tetflow::server
