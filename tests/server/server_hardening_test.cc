// The server against careless or hostile requests: decoded-size budget, free-text limits,
// request_id reuse, the data-directory lock, file modes, job ids, label-heavy events, the
// warning when listening beyond loopback unprotected. Each case also checks that the server
// still serves afterwards.
#include <sys/stat.h>
#include <zlib.h>

#include <chrono>
#include <filesystem>
#include <set>
#include <thread>

#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>

#include "core/io/mesh_io.h"
#include "server/server.h"
#include "server_test_util.h"
#include "support/test_support.h"

namespace tetflow::server {
namespace {

using namespace std::chrono_literals;
using testing::SubmitArgs;

const std::map<std::string, std::string> kFast = {{"outer_iterations", "1"}, {"threads", "1"}};

int Mode(const std::string& path) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) return -1;
  return int(st.st_mode & 0777);
}

class Hardening : public ::testing::Test {
 protected:
  void StartServer(ServerConfig c = {}) {
    if (c.listen.empty() || c.listen == ServerConfig{}.listen) c.listen = "127.0.0.1:0";
    if (c.data_dir.empty()) c.data_dir = testing::TempDir();
    c.jobs.log = false;
    auto s = StartWithEngine(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    stub_ = testing::Connect(server_->address());
  }
  void TearDown() override {
    if (server_) server_->Shutdown(absl::ZeroDuration());
  }
  SubmitArgs Args(std::string req = "") {
    SubmitArgs a;
    a.options = kFast;
    a.request_id = std::move(req);
    return a;
  }
  // A small job goes through: the server still serves.
  void ExpectServing() {
    v1::Job j;
    grpc::Status s = testing::SubmitMesh(*stub_, testing::CubeGrid(2), Args(), &j);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(testing::WaitTerminal(*stub_, j.job_id(), 60).state(), v1::SUCCEEDED);
  }
  std::unique_ptr<TetflowServer> server_;
  std::unique_ptr<v1::Tetflow::Stub> stub_;
};

TEST_F(Hardening, AGzipBombIsResourceExhaustedNamingTheDecodedLimit) {
  ServerConfig c;
  c.max_decoded_bytes = 8 << 20;
  StartServer(c);
  const std::string bomb = testing::Gzip(std::string(64 << 20, '\0'));  // 64 MiB of zeros, ~64 KiB
  v1::Job j;
  SubmitArgs a = Args();
  a.chunk_bytes = 1 << 20;
  grpc::Status s = testing::SubmitFile(*stub_, bomb, "zeros.mesh.gz", "", a, &j);
  EXPECT_EQ(s.error_code(), grpc::RESOURCE_EXHAUSTED) << s.error_message();
  EXPECT_NE(s.error_message().find("decoded-size limit of 8388608 bytes"), std::string::npos)
      << s.error_message();
  ExpectServing();
}

TEST_F(Hardening, FreeTextFieldsAreBounded) {
  StartServer();
  const SegmentedMesh m = testing::CubeGrid(2);
  v1::Job j;
  SubmitArgs a = Args(std::string(129, 'r'));
  grpc::Status s = testing::SubmitMesh(*stub_, m, a, &j);
  EXPECT_EQ(s.error_code(), grpc::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("header.request_id: 129 bytes, more than the limit of 128"),
            std::string::npos) << s.error_message();
  a = Args();
  a.options["outer_iterations"] = std::string(1 << 20, '1');
  s = testing::SubmitMesh(*stub_, m, a, &j);
  EXPECT_EQ(s.error_code(), grpc::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("header.options['outer_iterations']"), std::string::npos)
      << s.error_message();
  ExpectServing();
}

TEST_F(Hardening, ARequestIdReusedForAnotherMeshOrOtherOptionsIsRefused) {
  StartServer();
  v1::Job a, b;
  ASSERT_TRUE(testing::SubmitMesh(*stub_, testing::CubeGrid(2), Args("req-1"), &a).ok());
  // The same submit again: the same job.
  ASSERT_TRUE(testing::SubmitMesh(*stub_, testing::CubeGrid(2), Args("req-1"), &b).ok());
  EXPECT_EQ(a.job_id(), b.job_id());
  // Another mesh.
  grpc::Status s = testing::SubmitMesh(*stub_, testing::CubeGrid(3), Args("req-1"), &b);
  EXPECT_EQ(s.error_code(), grpc::ALREADY_EXISTS) << s.error_message();
  EXPECT_NE(s.error_message().find(a.job_id()), std::string::npos);
  // Other options.
  SubmitArgs other = Args("req-1");
  other.options["outer_iterations"] = "2";
  s = testing::SubmitMesh(*stub_, testing::CubeGrid(2), other, &b);
  EXPECT_EQ(s.error_code(), grpc::ALREADY_EXISTS) << s.error_message();
}

TEST_F(Hardening, ASecondServerOnTheSameDataDirectoryIsRefused) {
  ServerConfig c;
  c.data_dir = testing::TempDir();
  StartServer(c);
  ServerConfig d = c;
  d.listen = "127.0.0.1:0";
  d.jobs.log = false;
  auto second = StartWithEngine(d);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(second.status().message().find("in use by another tetflow-server"), std::string::npos)
      << second.status();
  ExpectServing();
}

TEST_F(Hardening, DataFilesAreOwnerOnlyAndJobIdsAreLongAndDistinct) {
  ServerConfig c;
  c.data_dir = testing::TempDir();
  StartServer(c);
  std::set<std::string> ids;
  for (int i = 0; i < 3; ++i) {
    v1::Job j;
    ASSERT_TRUE(testing::SubmitMesh(*stub_, testing::CubeGrid(2), Args(), &j).ok());
    EXPECT_EQ(j.job_id().size(), 33u) << j.job_id();  // 'j' + 128 bits in hex
    ids.insert(j.job_id());
    EXPECT_EQ(testing::WaitTerminal(*stub_, j.job_id(), 60).state(), v1::SUCCEEDED);
    EXPECT_EQ(Mode(c.data_dir + "/blobs/" + j.job_id() + "/result"), 0600);
    EXPECT_EQ(Mode(c.data_dir + "/blobs/" + j.job_id()), 0700);
  }
  EXPECT_EQ(ids.size(), 3u);
  EXPECT_EQ(Mode(c.data_dir), 0700);
  EXPECT_EQ(Mode(c.data_dir + "/jobs.db"), 0600);
  EXPECT_EQ(Mode(c.data_dir + "/blobs"), 0700);
}

int OwnLabel(int i, int j, int k) { return 1 + i + 11 * (j + 11 * k); }

TEST_F(Hardening, EventsOfAMeshWithManyLabelsCarryABoundedNumberOfEntries) {
  StartServer();
  const SegmentedMesh m = testing::CubeGrid(11, OwnLabel);  // 1331 labels
  v1::Job j;
  SubmitArgs a = Args();
  a.options = {{"outer_iterations", "1"}, {"threads", "1"}};
  ASSERT_TRUE(testing::SubmitMesh(*stub_, m, a, &j).ok());
  std::vector<v1::JobEvent> ev;
  testing::WatchAll(*stub_, j.job_id(), 0, &ev, "", 3);  // QUEUED, RUNNING, the input step
  ASSERT_EQ(ev.size(), 3u);
  ASSERT_TRUE(ev[2].has_step());
  EXPECT_EQ(ev[2].step().step(), "input");
  EXPECT_LE(ev[2].step().stats().per_label_size(), 256);
  EXPECT_EQ(ev[2].step().counters().at("per_label_omitted"), 1331 - 256);
  auto ctx = testing::Ctx();
  v1::CancelJobRequest c;
  c.set_job_id(j.job_id());
  v1::Job r;
  stub_->CancelJob(ctx.get(), c, &r);
  v1::Job got = testing::WaitTerminal(*stub_, j.job_id(), 60);
  EXPECT_LE(got.initial_stats().per_label_size(), 256);
}

TEST_F(Hardening, ListeningBeyondLoopbackWithoutTokensOrTlsWarns) {
  ServerConfig c;
  c.listen = "0.0.0.0:0";
  ::testing::internal::CaptureStderr();
  StartServer(c);
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("WARNING: listening on 0.0.0.0:0 (beyond loopback) without --tokens and without TLS"),
            std::string::npos) << err;
}

}  // namespace
}  // namespace tetflow::server
