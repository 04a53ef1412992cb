// The real server (in-process, loopback, real engine) driven through the generated stub.
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/health_check_service_interface.h>

#include <google/protobuf/util/message_differencer.h>

#include "core/io/mesh_io.h"
#include "core/pipeline/options.h"
#include "core/pipeline/pipeline.h"
#include "server/mesh_convert.h"
#include "server/server.h"
#include "server_test_util.h"
#include "support/test_support.h"
#include "support/wait.h"

namespace tetflow::server {
namespace {

using namespace std::chrono_literals;
using testing::Connect;
using testing::Ctx;
using testing::SubmitArgs;

int TwoLabels(int i, int, int) { return i < 2 ? 1 : 2; }

// Field-by-field equality (maps compare as maps; doubles exactly).
bool Same(const google::protobuf::Message& a, const google::protobuf::Message& b) {
  return google::protobuf::util::MessageDifferencer::Equals(a, b);
}

const std::map<std::string, std::string> kFast = {{"outer_iterations", "1"}, {"threads", "1"}};
// Long enough to be caught RUNNING: many rounds that never stop early.
const std::map<std::string, std::string> kLong = {
    {"outer_iterations", "1000"}, {"stop_when_stalled", "false"}, {"threads", "1"}};

// grpc.health.v1.Health/Check for service tetflow.v1.Tetflow, without a token, over a generic
// stub (the health proto's C++ stubs are not installed). Returns the serving status (1 SERVING,
// 2 NOT_SERVING) or -1 when the call failed.
int HealthStatus(const std::string& address) {
  auto ch = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  grpc::GenericStub generic(ch);
  const std::string svc = "tetflow.v1.Tetflow";
  const std::string wire = std::string("\x0a") + char(svc.size()) + svc;
  grpc::Slice slice(wire);
  grpc::ByteBuffer req(&slice, 1);
  grpc::ByteBuffer resp;
  std::mutex mu;
  std::condition_variable cv;
  bool done = false;
  grpc::Status hs;
  generic.UnaryCall(&ctx, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &req, &resp,
                    [&](grpc::Status st) {
                      std::lock_guard<std::mutex> l(mu);
                      hs = st;
                      done = true;
                      cv.notify_all();
                    });
  std::unique_lock<std::mutex> l(mu);
  cv.wait(l, [&] { return done; });
  if (!hs.ok()) return -1;
  std::vector<grpc::Slice> slices;
  if (!resp.Dump(&slices).ok()) return -1;
  std::string bytes;
  for (auto& x : slices) bytes += std::string(reinterpret_cast<const char*>(x.begin()), x.size());
  if (bytes.size() != 2 || bytes[0] != '\x08') return -1;
  return bytes[1];
}

class ServerTest : public ::testing::Test {
 protected:
  void StartServer(ServerConfig c = {}) {
    c.listen = "127.0.0.1:0";
    if (c.data_dir.empty()) c.data_dir = testing::TempDir();
    c.jobs.log = false;
    if (!no_auth_ && c.tokens_file.empty())
      c.auth = TokenAuth::FromMap({{"tok-alice", "alice"}, {"tok-bob", "bob"}});
    auto s = StartWithEngine(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    stub_ = Connect(server_->address());
  }
  void TearDown() override {
    if (server_) server_->Shutdown(absl::ZeroDuration());
  }
  SubmitArgs Args(std::map<std::string, std::string> opts = kFast, std::string req = "") {
    SubmitArgs a;
    a.options = std::move(opts);
    a.request_id = std::move(req);
    a.token = "tok-alice";
    return a;
  }
  v1::Job Submit(const SegmentedMesh& m, const SubmitArgs& a) {
    v1::Job j;
    grpc::Status s = testing::SubmitMesh(*stub_, m, a, &j);
    EXPECT_TRUE(s.ok()) << s.error_code() << " " << s.error_message();
    return j;
  }
  // Waits until the job has reported at least one engine step.
  void WaitRunning(const std::string& id, const std::string& token = "tok-alice") {
    std::vector<v1::JobEvent> ev;
    ASSERT_TRUE(testing::WaitFor(
        [&] {
          ev.clear();
          testing::WatchAll(*stub_, id, 0, &ev, token, 3);
          return ev.size() >= 3;  // QUEUED, RUNNING, first step
        },
        "job " + id + " to report its first engine step", testing::kWaitLimit, 20ms));
  }

  bool no_auth_ = false;
  std::unique_ptr<TetflowServer> server_;
  std::unique_ptr<v1::Tetflow::Stub> stub_;
};

TEST_F(ServerTest, SubmitWatchFetchDeleteMatchesALocalRunBitForBit) {
  StartServer();
  const SegmentedMesh input = testing::CubeGrid(4, TwoLabels);
  v1::Job job = Submit(input, Args());
  ASSERT_FALSE(job.job_id().empty());
  EXPECT_EQ(job.input_tets(), int64_t(input.tets.size()));
  EXPECT_EQ(job.input_format(), "arrays");

  std::vector<v1::JobEvent> events;
  grpc::Status ws = testing::WatchAll(*stub_, job.job_id(), 0, &events, "tok-alice");
  ASSERT_TRUE(ws.ok()) << ws.error_message();

  // The same engine run, locally.
  SegmentedMesh local = input;
  ImproveOptions opts;
  for (const auto& [k, v] : kFast) ASSERT_TRUE(SetOption(opts, k, v).ok());
  std::vector<StepReport> reports;
  auto r = Improve(local, opts, [&](const StepReport& s) { reports.push_back(s); });
  ASSERT_TRUE(r.ok()) << r.status();

  // Events: dense sequence; QUEUED, RUNNING, one per step in order, SUCCEEDED last.
  ASSERT_EQ(events.size(), reports.size() + 3);
  for (size_t i = 0; i < events.size(); ++i) EXPECT_EQ(events[i].sequence(), int64_t(i + 1));
  EXPECT_EQ(events.front().state_change().state(), v1::QUEUED);
  EXPECT_EQ(events[1].state_change().state(), v1::RUNNING);
  EXPECT_EQ(events.back().state_change().state(), v1::SUCCEEDED);
  for (size_t i = 0; i < reports.size(); ++i) {
    const v1::StepEvent& e = events[i + 2].step();
    ASSERT_TRUE(events[i + 2].has_step()) << i;
    EXPECT_EQ(e.step(), reports[i].step);
    EXPECT_EQ(e.iteration(), reports[i].iteration);
    v1::QualityStats want;
    StatsToProto(reports[i].stats, &want);
    EXPECT_TRUE(Same(e.stats(), want)) << "step " << i << " " << e.step();
    EXPECT_EQ(e.stats().dihedral_histogram_size(), 180);
  }

  SegmentedMesh fetched;
  v1::ResultHeader header;
  grpc::Status fs = testing::FetchMesh(*stub_, job.job_id(), &fetched, &header, "tok-alice");
  ASSERT_TRUE(fs.ok()) << fs.error_message();
  std::string why;
  EXPECT_TRUE(testing::SameMesh(fetched, local, &why)) << why;
  v1::QualityStats final_want;
  StatsToProto(r->final, &final_want);
  EXPECT_TRUE(Same(header.final_stats(), final_want));
  EXPECT_EQ(header.job().state(), v1::SUCCEEDED);
  EXPECT_EQ(header.tets(), int64_t(local.tets.size()));

  // As a Medit file: the same bytes the local writer produces.
  {
    auto ctx = Ctx("tok-alice");
    v1::FetchResultRequest req;
    req.set_job_id(job.job_id());
    req.set_encoding(v1::MESH_ENCODING_FILE);
    req.set_format("mesh");
    req.set_chunk_bytes(4096);
    auto rd = stub_->FetchResult(ctx.get(), req);
    v1::FetchResultResponse m;
    std::string bytes;
    int64_t total = -1;
    while (rd->Read(&m)) {
      if (m.has_header()) total = m.header().total_bytes();
      else bytes += m.chunk().file_data();
    }
    ASSERT_TRUE(rd->Finish().ok());
    auto want = WriteMeshToBytes(local, MeshFormat::kMedit);
    ASSERT_TRUE(want.ok()) << want.status();
    EXPECT_EQ(int64_t(bytes.size()), total);
    EXPECT_EQ(bytes, *want);
  }

  // A late watcher gets the same log again, and ends.
  std::vector<v1::JobEvent> replay;
  ASSERT_TRUE(testing::WatchAll(*stub_, job.job_id(), 0, &replay, "tok-alice").ok());
  ASSERT_EQ(replay.size(), events.size());
  for (size_t i = 0; i < events.size(); ++i)
    EXPECT_TRUE(Same(replay[i], events[i])) << i;

  // Delete: gone everywhere.
  {
    auto ctx = Ctx("tok-alice");
    v1::DeleteJobRequest req;
    req.set_job_id(job.job_id());
    v1::DeleteJobResponse resp;
    ASSERT_TRUE(stub_->DeleteJob(ctx.get(), req, &resp).ok());
  }
  auto ctx = Ctx("tok-alice");
  v1::GetJobRequest g;
  g.set_job_id(job.job_id());
  v1::Job gone;
  EXPECT_EQ(stub_->GetJob(ctx.get(), g, &gone).error_code(), grpc::NOT_FOUND);
  SegmentedMesh none;
  EXPECT_EQ(testing::FetchMesh(*stub_, job.job_id(), &none, nullptr, "tok-alice").error_code(), grpc::NOT_FOUND);
}

TEST_F(ServerTest, SubmitAsMeditFile) {
  StartServer();
  const SegmentedMesh input = testing::CubeGrid(3, TwoLabels);
  auto bytes = WriteMeshToBytes(input, MeshFormat::kMedit);
  ASSERT_TRUE(bytes.ok());
  v1::Job job;
  SubmitArgs a = Args();
  a.chunk_bytes = 1000;
  ASSERT_TRUE(testing::SubmitFile(*stub_, *bytes, "cube.mesh", "", a, &job).ok());
  EXPECT_EQ(job.input_tets(), int64_t(input.tets.size()));
  EXPECT_EQ(job.input_format(), FormatName(MeshFormat::kMedit));
  EXPECT_EQ(testing::WaitTerminal(*stub_, job.job_id(), 60, "tok-alice").state(), v1::SUCCEEDED);
}

TEST_F(ServerTest, CancelOfARunningJob) {
  StartServer();
  v1::Job job = Submit(testing::CubeGrid(6, TwoLabels), Args(kLong));
  WaitRunning(job.job_id());
  {
    auto ctx = Ctx("tok-alice");
    v1::CancelJobRequest req;
    req.set_job_id(job.job_id());
    v1::Job resp;
    ASSERT_TRUE(stub_->CancelJob(ctx.get(), req, &resp).ok());
  }
  std::vector<v1::JobEvent> ev;
  // The watch ends (its context has a deadline) with the job CANCELLED: 1000 rounds would not end.
  ASSERT_TRUE(testing::WatchAll(*stub_, job.job_id(), 0, &ev, "tok-alice").ok());
  ASSERT_FALSE(ev.empty());
  EXPECT_EQ(ev.back().state_change().state(), v1::CANCELLED);
  SegmentedMesh m;
  EXPECT_EQ(testing::FetchMesh(*stub_, job.job_id(), &m, nullptr, "tok-alice").error_code(),
            grpc::FAILED_PRECONDITION);
}

TEST_F(ServerTest, ResubmitWithTheSameRequestIdIsIdempotent) {
  StartServer();
  const SegmentedMesh input = testing::CubeGrid(2);
  v1::Job a = Submit(input, Args(kFast, "req-42"));
  v1::Job b = Submit(input, Args(kFast, "req-42"));
  EXPECT_EQ(a.job_id(), b.job_id());
  v1::Job c = Submit(input, Args(kFast, "req-43"));
  EXPECT_NE(a.job_id(), c.job_id());
  auto ctx = Ctx("tok-alice");
  v1::ListJobsRequest req;
  v1::ListJobsResponse resp;
  ASSERT_TRUE(stub_->ListJobs(ctx.get(), req, &resp).ok());
  EXPECT_EQ(resp.jobs_size(), 2);
}

TEST_F(ServerTest, WatchResumesFromTheLastSequenceSeen) {
  StartServer();
  v1::Job job = Submit(testing::CubeGrid(3, TwoLabels), Args());
  std::vector<v1::JobEvent> part;
  testing::WatchAll(*stub_, job.job_id(), 0, &part, "tok-alice", 3);  // drops after 3 events
  ASSERT_EQ(part.size(), 3u);
  std::vector<v1::JobEvent> rest;
  ASSERT_TRUE(testing::WatchAll(*stub_, job.job_id(), part.back().sequence(), &rest, "tok-alice").ok());
  std::vector<v1::JobEvent> full;
  ASSERT_TRUE(testing::WatchAll(*stub_, job.job_id(), 0, &full, "tok-alice").ok());
  ASSERT_EQ(part.size() + rest.size(), full.size());
  for (size_t i = 0; i < full.size(); ++i) {
    const v1::JobEvent& e = i < part.size() ? part[i] : rest[i - part.size()];
    EXPECT_TRUE(Same(e, full[i])) << i;
  }
  EXPECT_EQ(full.back().state_change().state(), v1::SUCCEEDED);
}

TEST_F(ServerTest, ManyWatchersSeeEveryEvent) {
  StartServer();
  v1::Job job = Submit(testing::CubeGrid(3, TwoLabels), Args());
  std::vector<std::vector<v1::JobEvent>> seen(6);
  std::vector<std::thread> threads;
  for (auto& s : seen)
    threads.emplace_back([&, out = &s] { testing::WatchAll(*stub_, job.job_id(), 0, out, "tok-alice"); });
  for (auto& t : threads) t.join();
  for (auto& s : seen) {
    ASSERT_EQ(s.size(), seen[0].size());
    EXPECT_EQ(s.back().state_change().state(), v1::SUCCEEDED);
  }
}

TEST_F(ServerTest, FullQueueIsResourceExhausted) {
  ServerConfig c;
  c.jobs.max_running = 1;
  c.jobs.max_queued = 1;
  StartServer(c);
  v1::Job running = Submit(testing::CubeGrid(5), Args(kLong));
  WaitRunning(running.job_id());
  v1::Job queued = Submit(testing::CubeGrid(2), Args());
  v1::Job j;
  grpc::Status s = testing::SubmitMesh(*stub_, testing::CubeGrid(2), Args(), &j);
  EXPECT_EQ(s.error_code(), grpc::RESOURCE_EXHAUSTED) << s.error_message();
  EXPECT_NE(s.error_message().find("queue is full"), std::string::npos) << s.error_message();
  for (const auto& id : {running.job_id(), queued.job_id()}) {
    auto ctx = Ctx("tok-alice");
    v1::CancelJobRequest req;
    req.set_job_id(id);
    v1::Job resp;
    EXPECT_TRUE(stub_->CancelJob(ctx.get(), req, &resp).ok());
  }
}

TEST_F(ServerTest, BadMeshesAreInvalidArgumentWithTheReason) {
  ServerConfig c;
  c.max_input_bytes = 20000;
  StartServer(c);
  v1::Job j;
  SegmentedMesh bad = testing::CubeGrid(2);
  bad.tets[5][2] = 999;  // no such vertex
  grpc::Status s = testing::SubmitMesh(*stub_, bad, Args(), &j);
  EXPECT_EQ(s.error_code(), grpc::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("tet_vertices[20..23]"), std::string::npos) << s.error_message();

  SegmentedMesh nolabels = testing::CubeGrid(2);
  nolabels.labels.pop_back();
  s = testing::SubmitMesh(*stub_, nolabels, Args(), &j);
  EXPECT_EQ(s.error_code(), grpc::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("tet_labels"), std::string::npos) << s.error_message();

  const std::string medit = "MeshVersionFormatted 2\nDimension 3\nVertices\n2\n0 0 0 1\nzero 1 0 1\nEnd\n";
  s = testing::SubmitFile(*stub_, medit, "broken.mesh", "", Args(), &j);
  EXPECT_EQ(s.error_code(), grpc::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("broken.mesh:"), std::string::npos) << s.error_message();

  // Over the size limit (20000 bytes): refused while streaming.
  s = testing::SubmitMesh(*stub_, testing::CubeGrid(8), Args(), &j);
  EXPECT_EQ(s.error_code(), grpc::RESOURCE_EXHAUSTED) << s.error_message();

  auto ctx = Ctx("tok-alice");
  v1::ListJobsRequest lr;
  v1::ListJobsResponse resp;
  ASSERT_TRUE(stub_->ListJobs(ctx.get(), lr, &resp).ok());
  EXPECT_EQ(resp.jobs_size(), 0);  // nothing was queued
}

TEST_F(ServerTest, BadOptionsAreInvalidArgument) {
  StartServer();
  v1::Job j;
  grpc::Status s = testing::SubmitMesh(*stub_, testing::CubeGrid(2), Args({{"outer_iterations", "0"}}), &j);
  EXPECT_EQ(s.error_code(), grpc::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("outer_iterations"), std::string::npos) << s.error_message();
  s = testing::SubmitMesh(*stub_, testing::CubeGrid(2), Args({{"no_such_option", "1"}}), &j);
  EXPECT_EQ(s.error_code(), grpc::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("no_such_option"), std::string::npos) << s.error_message();
}

TEST_F(ServerTest, WithoutAValidTokenEverythingButHealthIsUnauthenticated) {
  StartServer();
  for (const std::string token : {"", "wrong"}) {
    v1::Job j;
    SubmitArgs a = Args();
    a.token = token;
    EXPECT_EQ(testing::SubmitMesh(*stub_, testing::CubeGrid(2), a, &j).error_code(), grpc::UNAUTHENTICATED);
    auto c1 = Ctx(token);
    v1::ListJobsRequest lr;
    v1::ListJobsResponse lresp;
    EXPECT_EQ(stub_->ListJobs(c1.get(), lr, &lresp).error_code(), grpc::UNAUTHENTICATED);
    auto c2 = Ctx(token);
    v1::DescribeOptionsRequest dr;
    v1::DescribeOptionsResponse dresp;
    EXPECT_EQ(stub_->DescribeOptions(c2.get(), dr, &dresp).error_code(), grpc::UNAUTHENTICATED);
    std::vector<v1::JobEvent> ev;
    EXPECT_EQ(testing::WatchAll(*stub_, "jx", 0, &ev, token).error_code(), grpc::UNAUTHENTICATED);
  }
  // Health needs no token.
  EXPECT_EQ(HealthStatus(server_->address()), 1);  // SERVING
}

TEST_F(ServerTest, AJobIsVisibleOnlyToItsTenant) {
  StartServer();
  v1::Job job = Submit(testing::CubeGrid(2), Args());
  ASSERT_EQ(testing::WaitTerminal(*stub_, job.job_id(), 60, "tok-alice").state(), v1::SUCCEEDED);
  const std::string bob = "tok-bob";
  {
    auto ctx = Ctx(bob);
    v1::GetJobRequest r;
    r.set_job_id(job.job_id());
    v1::Job j;
    EXPECT_EQ(stub_->GetJob(ctx.get(), r, &j).error_code(), grpc::NOT_FOUND);
  }
  std::vector<v1::JobEvent> ev;
  EXPECT_EQ(testing::WatchAll(*stub_, job.job_id(), 0, &ev, bob).error_code(), grpc::NOT_FOUND);
  SegmentedMesh m;
  EXPECT_EQ(testing::FetchMesh(*stub_, job.job_id(), &m, nullptr, bob).error_code(), grpc::NOT_FOUND);
  {
    auto ctx = Ctx(bob);
    v1::CancelJobRequest r;
    r.set_job_id(job.job_id());
    v1::Job j;
    EXPECT_EQ(stub_->CancelJob(ctx.get(), r, &j).error_code(), grpc::NOT_FOUND);
  }
  {
    auto ctx = Ctx(bob);
    v1::DeleteJobRequest r;
    r.set_job_id(job.job_id());
    v1::DeleteJobResponse d;
    EXPECT_EQ(stub_->DeleteJob(ctx.get(), r, &d).error_code(), grpc::NOT_FOUND);
  }
  {
    auto ctx = Ctx(bob);
    v1::ListJobsRequest r;
    v1::ListJobsResponse resp;
    ASSERT_TRUE(stub_->ListJobs(ctx.get(), r, &resp).ok());
    EXPECT_EQ(resp.jobs_size(), 0);
  }
  // Still there for alice.
  EXPECT_EQ(testing::WaitTerminal(*stub_, job.job_id(), 5, "tok-alice").state(), v1::SUCCEEDED);
}

TEST_F(ServerTest, ListJobsPagesAndFiltersByState) {
  StartServer();
  std::vector<std::string> ids;
  for (int i = 0; i < 5; ++i) ids.push_back(Submit(testing::CubeGrid(2), Args()).job_id());
  for (const auto& id : ids) ASSERT_EQ(testing::WaitTerminal(*stub_, id, 60, "tok-alice").state(), v1::SUCCEEDED);
  std::vector<std::string> got;
  std::string token;
  int pages = 0;
  do {
    auto ctx = Ctx("tok-alice");
    v1::ListJobsRequest r;
    r.set_page_size(2);
    r.set_page_token(token);
    r.add_states(v1::SUCCEEDED);
    v1::ListJobsResponse resp;
    ASSERT_TRUE(stub_->ListJobs(ctx.get(), r, &resp).ok());
    for (const auto& j : resp.jobs()) got.push_back(j.job_id());
    token = resp.next_page_token();
    ++pages;
  } while (!token.empty());
  EXPECT_EQ(got, ids);
  EXPECT_EQ(pages, 3);
  auto ctx = Ctx("tok-alice");
  v1::ListJobsRequest r;
  r.add_states(v1::RUNNING);
  v1::ListJobsResponse resp;
  ASSERT_TRUE(stub_->ListJobs(ctx.get(), r, &resp).ok());
  EXPECT_EQ(resp.jobs_size(), 0);
}

TEST_F(ServerTest, GracefulShutdownGoesNotServingAndRefusesNewJobs) {
  StartServer();
  v1::Job job = Submit(testing::CubeGrid(5, TwoLabels), Args(kLong));
  WaitRunning(job.job_id());
  const std::string address = server_->address();
  std::thread stopper([&] { server_->Shutdown(absl::Seconds(1)); });
  // During the grace period: NOT_SERVING, and submits are UNAVAILABLE.
  int health = 1;
  for (int i = 0; i < 100 && health == 1; ++i) {
    health = HealthStatus(address);
    if (health == 1) std::this_thread::sleep_for(10ms);
  }
  EXPECT_EQ(health, 2);
  v1::Job j;
  grpc::Status s = testing::SubmitMesh(*stub_, testing::CubeGrid(2), Args(), &j);
  EXPECT_EQ(s.error_code(), grpc::UNAVAILABLE) << s.error_message();
  stopper.join();
  // The running job did not finish within the grace period: it is stored QUEUED again.
  EXPECT_EQ(server_->store().GetJob(job.job_id())->job.state(), v1::QUEUED);
}

TEST_F(ServerTest, ServesOverTlsWithTokens) {
  const std::string dir = testing::TempDir();
  const std::string cmd = "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost"
                          " -addext subjectAltName=DNS:localhost,IP:127.0.0.1 -keyout " + dir +
                          "/key.pem -out " + dir + "/cert.pem >/dev/null 2>&1";
  if (std::system(cmd.c_str()) != 0) GTEST_SKIP() << "openssl cannot make a test certificate";
  ServerConfig c;
  c.tls_cert_file = dir + "/cert.pem";
  c.tls_key_file = dir + "/key.pem";
  StartServer(c);
  std::ifstream in(dir + "/cert.pem");
  std::stringstream pem;
  pem << in.rdbuf();
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = pem.str();
  auto tls = v1::Tetflow::NewStub(grpc::CreateChannel(server_->address(), grpc::SslCredentials(ssl)));
  auto ctx = Ctx("tok-alice");
  v1::ServerInfo info;
  grpc::Status s = tls->GetServerInfo(ctx.get(), v1::GetServerInfoRequest(), &info);
  EXPECT_TRUE(s.ok()) << s.error_code() << " " << s.error_message();
  EXPECT_TRUE(info.auth_required());
  auto bad = Ctx("");
  EXPECT_EQ(tls->GetServerInfo(bad.get(), v1::GetServerInfoRequest(), &info).error_code(), grpc::UNAUTHENTICATED);
  // A plaintext client cannot talk to it.
  auto plain = Ctx("tok-alice", 5);
  EXPECT_FALSE(stub_->GetServerInfo(plain.get(), v1::GetServerInfoRequest(), &info).ok());
}

// grpc.reflection.v1alpha list_services over a generic bidi stream (the reflection protos'
// C++ stubs are not installed): the bytes of the reply name our service.
TEST_F(ServerTest, ReflectionListsTheService) {
  StartServer();
  auto ch = grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials());
  grpc::GenericStub generic(ch);
  grpc::CompletionQueue cq;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  auto call = generic.PrepareCall(&ctx, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
  void* tag;
  bool ok;
  auto next = [&](intptr_t want) {
    EXPECT_TRUE(cq.Next(&tag, &ok));
    EXPECT_EQ(reinterpret_cast<intptr_t>(tag), want);
    return ok;
  };
  call->StartCall(reinterpret_cast<void*>(1));
  ASSERT_TRUE(next(1));
  const std::string wire("\x3a\x00", 2);  // ServerReflectionRequest{list_services: ""}
  grpc::Slice slice(wire);
  grpc::ByteBuffer req(&slice, 1);
  call->Write(req, reinterpret_cast<void*>(2));
  ASSERT_TRUE(next(2));
  grpc::ByteBuffer resp;
  call->Read(&resp, reinterpret_cast<void*>(3));
  ASSERT_TRUE(next(3));
  call->WritesDone(reinterpret_cast<void*>(4));
  next(4);
  grpc::Status st;
  call->Finish(&st, reinterpret_cast<void*>(5));
  next(5);
  EXPECT_TRUE(st.ok()) << st.error_message();
  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(resp.Dump(&slices).ok());
  std::string bytes;
  for (auto& x : slices) bytes += std::string(reinterpret_cast<const char*>(x.begin()), x.size());
  EXPECT_NE(bytes.find("tetflow.v1.Tetflow"), std::string::npos);
  EXPECT_NE(bytes.find("grpc.health.v1.Health"), std::string::npos);
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
}

TEST_F(ServerTest, DescribeOptionsListsTheWholeTable) {
  StartServer();
  auto ctx = Ctx("tok-alice");
  v1::DescribeOptionsRequest r;
  v1::DescribeOptionsResponse resp;
  ASSERT_TRUE(stub_->DescribeOptions(ctx.get(), r, &resp).ok());
  ASSERT_EQ(size_t(resp.options_size()), OptionTable().size());
  for (int i = 0; i < resp.options_size(); ++i) {
    const OptionInfo& want = OptionTable()[i];
    const v1::OptionDescription& d = resp.options(i);
    EXPECT_EQ(d.name(), want.name);
    EXPECT_EQ(d.default_value(), want.default_value);
    EXPECT_FALSE(d.doc().empty());
    if (want.type == OptionInfo::Type::kInt || want.type == OptionInfo::Type::kDouble) {
      EXPECT_EQ(d.min(), want.min);
      EXPECT_EQ(d.max(), want.max);
    }
  }
  auto c2 = Ctx("tok-alice");
  v1::ServerInfo info;
  ASSERT_TRUE(stub_->GetServerInfo(c2.get(), v1::GetServerInfoRequest(), &info).ok());
  EXPECT_TRUE(info.auth_required());
  EXPECT_GT(info.formats_size(), 0);
}

}  // namespace
}  // namespace tetflow::server
