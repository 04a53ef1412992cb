// The server (in-process, real engine) at its edges, through the C++ library and the raw stub:
// TLS refused with a wrong CA or a wrong host name; the library over TLS end to end (submit,
// watch, fetch); FetchResult as binary and gzipped files; .gz and TetGen submits; malformed
// submit streams; message-size and input-size limits.
#include <cstdlib>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "client/cpp/lib/tetflow_client.h"
#include "core/io/mesh_io.h"
#include "core/pipeline/pipeline.h"
#include "server/server.h"
#include "server_test_util.h"
#include "support/test_support.h"

namespace tetflow {
namespace {

using server::ServerConfig;
using server::TetflowServer;

const char* kToken = "tok-edges";
int TwoLabels(int i, int, int) { return i < 2 ? 1 : 2; }
const std::map<std::string, std::string> kFast = {{"outer_iterations", "1"}, {"threads", "1"}};

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// A CA, a server certificate it signs for localhost / 127.0.0.1, and an unrelated CA.
struct Certs {
  std::string dir, ca_pem, other_ca_pem, cert_file, key_file;
};

bool MakeCerts(Certs* c) {
  c->dir = testing::TempDir();
  const std::string d = c->dir;
  const std::string key = " -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 2 ";
  std::ofstream(d + "/san.ext") << "subjectAltName=DNS:localhost,IP:127.0.0.1\n";
  const std::string cmd =
      "cd " + d + " && openssl req -x509" + key + "-subj /CN=tetflow-test-ca -keyout ca.key -out ca.pem" +
      " && openssl req" + key + "-subj /CN=localhost -keyout key.pem -out srv.csr" +
      " && openssl x509 -req -in srv.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 2"
      " -extfile san.ext -out cert.pem" +
      " && openssl req -x509" + key + "-subj /CN=another-ca -keyout other.key -out other.pem" +
      " >/dev/null 2>&1";
  if (std::system(cmd.c_str()) != 0) return false;
  c->ca_pem = ReadFile(d + "/ca.pem");
  c->other_ca_pem = ReadFile(d + "/other.pem");
  c->cert_file = d + "/cert.pem";
  c->key_file = d + "/key.pem";
  return !c->ca_pem.empty() && !c->other_ca_pem.empty();
}

class Edges : public ::testing::Test {
 protected:
  void Start(ServerConfig c = {}) {
    c.listen = "127.0.0.1:0";
    c.data_dir = testing::TempDir();
    c.jobs.log = false;
    c.auth = server::TokenAuth::FromMap({{kToken, "edges"}});
    auto s = server::StartWithEngine(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
  }
  void TearDown() override {
    if (server_) server_->Shutdown(absl::ZeroDuration());
  }
  std::string LocalhostAddress() const { return absl::StrCat("localhost:", server_->port()); }
  client::ConnectOptions Options(const std::string& address) {
    client::ConnectOptions o;
    o.address = address;
    o.token = kToken;
    o.retry_seconds = 1;  // TLS failures are UNAVAILABLE: retried this long, then reported
    o.initial_backoff_seconds = 0.05;
    o.deadline_seconds = 60;
    return o;
  }
  std::unique_ptr<client::Client> Plain() {
    auto c = client::Client::Connect(Options(server_->address()));
    EXPECT_TRUE(c.ok()) << c.status();
    return c.ok() ? std::move(*c) : nullptr;
  }
  testing::SubmitArgs Args() {
    testing::SubmitArgs a;
    a.options = kFast;
    a.token = kToken;
    return a;
  }
  std::unique_ptr<TetflowServer> server_;
};

// ---- TLS

TEST_F(Edges, TlsRefusesAnotherCaAndAWrongHostNameAndServesTheRightOnes) {
  Certs certs;
  ASSERT_TRUE(MakeCerts(&certs)) << "openssl could not make the test certificates (install-deps installs openssl)";
  ServerConfig c;
  c.tls_cert_file = certs.cert_file;
  c.tls_key_file = certs.key_file;
  Start(c);
  // The library trusting another CA: the handshake fails, reported as UNAVAILABLE.
  {
    client::ConnectOptions o = Options(LocalhostAddress());
    o.tls_ca_pem = certs.other_ca_pem;
    auto cl = client::Client::Connect(o);
    ASSERT_TRUE(cl.ok()) << cl.status();
    auto info = (*cl)->GetServerInfo();
    EXPECT_EQ(info.status().code(), absl::StatusCode::kUnavailable) << info.status();
  }
  // The right CA but a name the certificate does not carry: refused; the names it carries: served.
  for (const auto& [name, ok] : std::vector<std::pair<std::string, bool>>{
           {"wrong.example", false}, {"localhost", true}}) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = certs.ca_pem;
    grpc::ChannelArguments args;
    args.SetSslTargetNameOverride(name);
    auto stub = v1::Tetflow::NewStub(
        grpc::CreateCustomChannel(server_->address(), grpc::SslCredentials(ssl), args));
    auto ctx = testing::Ctx(kToken, 10);
    v1::ServerInfo info;
    const grpc::Status s = stub->GetServerInfo(ctx.get(), v1::GetServerInfoRequest(), &info);
    EXPECT_EQ(s.ok(), ok) << name << ": " << s.error_code() << " " << s.error_message();
    if (!ok) {
      EXPECT_EQ(s.error_code(), grpc::UNAVAILABLE) << name;
    }
  }
  // Plaintext to a TLS server: refused.
  {
    auto cl = client::Client::Connect(Options(server_->address()));
    ASSERT_TRUE(cl.ok());
    EXPECT_FALSE((*cl)->GetServerInfo().ok());
  }
}

TEST_F(Edges, TheLibraryOverTlsSubmitsWatchesAndFetchesTheLocalRunsResult) {
  Certs certs;
  ASSERT_TRUE(MakeCerts(&certs)) << "openssl could not make the test certificates";
  ServerConfig c;
  c.tls_cert_file = certs.cert_file;
  c.tls_key_file = certs.key_file;
  Start(c);
  client::ConnectOptions o = Options(LocalhostAddress());
  o.tls_ca_pem = certs.ca_pem;
  o.retry_seconds = 20;
  auto cl = client::Client::Connect(o);
  ASSERT_TRUE(cl.ok()) << cl.status();
  const SegmentedMesh input = testing::CubeGrid(4, TwoLabels);
  client::SubmitOptions so;
  so.engine_options = kFast;
  auto job = (*cl)->Submit(input, so);
  ASSERT_TRUE(job.ok()) << job.status();
  auto stream = (*cl)->Watch(job->job_id());
  v1::JobEvent ev;
  int64_t seq = 0;
  std::vector<std::string> steps;
  v1::JobState last = v1::JOB_STATE_UNSPECIFIED;
  while (stream->Next(&ev)) {
    EXPECT_EQ(ev.sequence(), ++seq);
    if (ev.has_step()) steps.push_back(ev.step().step());
    if (ev.has_state_change()) last = ev.state_change().state();
  }
  ASSERT_TRUE(stream->status().ok()) << stream->status();
  EXPECT_EQ(last, v1::SUCCEEDED);
  ASSERT_FALSE(steps.empty());
  EXPECT_EQ(steps.front(), "input");
  EXPECT_EQ(steps.back(), "final");
  auto fetched = (*cl)->FetchResult(job->job_id());
  ASSERT_TRUE(fetched.ok()) << fetched.status();
  // The same as a local run, bit for bit.
  SegmentedMesh local = input;
  ImproveOptions io;
  for (const auto& [k, v] : kFast) ASSERT_TRUE(SetOption(io, k, v).ok());
  ASSERT_TRUE(Improve(local, io).ok());
  std::string why;
  EXPECT_TRUE(testing::SameMesh(fetched->mesh, local, &why)) << why;
  auto bytes = (*cl)->FetchResultBytes(job->job_id(), "vtu", /*binary=*/true, /*gzip=*/true);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  auto again = ReadMeshFromBytes(*bytes, "result.vtu.gz");
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_TRUE(testing::SameMesh(*again, local, &why)) << why;
}

// ---- results as files, .gz and TetGen submits

TEST_F(Edges, FetchResultFilesBinaryAndGzipAreTheResultArrays) {
  Start();
  auto cl = Plain();
  ASSERT_NE(cl, nullptr);
  client::SubmitOptions so;
  so.engine_options = kFast;
  auto job = cl->Submit(testing::CubeGrid(3, TwoLabels), so);
  ASSERT_TRUE(job.ok()) << job.status();
  ASSERT_EQ(cl->Wait(job->job_id())->state(), v1::SUCCEEDED);
  auto arrays = cl->FetchResult(job->job_id());
  ASSERT_TRUE(arrays.ok()) << arrays.status();
  struct Variant {
    std::string format;
    bool binary, gzip;
    std::string name, marker;  // file name to parse it as; bytes it must contain (uncompressed)
  };
  for (const Variant& v : std::vector<Variant>{
           {"mesh", false, false, "r.mesh", "Tetrahedra"},
           {"mesh", false, true, "r.mesh.gz", ""},
           {"meshb", false, false, "r.meshb", ""},
           {"msh", true, false, "r.msh", "4.1 1 8"},
           {"msh", true, true, "r.msh.gz", ""},
           {"msh2", true, false, "r.msh", "2.2 1 8"},
           {"vtu", true, false, "r.vtu", "format=\"binary\""},
           {"vtu", false, true, "r.vtu.gz", ""},
           {"vtk", true, false, "r.vtk", "BINARY"},
           {"vtk", true, true, "r.vtk.gz", ""}}) {
    const std::string what = absl::StrCat(v.format, v.binary ? " binary" : "", v.gzip ? " gzip" : "");
    v1::ResultHeader h;
    auto bytes = cl->FetchResultBytes(job->job_id(), v.format, v.binary, v.gzip, &h);
    ASSERT_TRUE(bytes.ok()) << what << ": " << bytes.status();
    EXPECT_EQ(h.total_bytes(), int64_t(bytes->size())) << what;
    if (v.gzip) {
      ASSERT_GE(bytes->size(), 2u);
      EXPECT_EQ(uint8_t((*bytes)[0]), 0x1f) << what << ": not gzip";
      EXPECT_EQ(uint8_t((*bytes)[1]), 0x8b) << what << ": not gzip";
    }
    if (!v.marker.empty()) {
      EXPECT_TRUE(absl::StrContains(*bytes, v.marker)) << what << " lacks " << v.marker;
    }
    auto m = ReadMeshFromBytes(*bytes, v.name);
    ASSERT_TRUE(m.ok()) << what << ": " << m.status();
    std::string why;
    EXPECT_TRUE(testing::SameMesh(*m, arrays->mesh, &why)) << what << ": " << why;
  }
}

TEST_F(Edges, GzAndTetgenSubmitsGiveTheArraySubmitsResult) {
  Start();
  auto cl = Plain();
  ASSERT_NE(cl, nullptr);
  const SegmentedMesh input = testing::CubeGrid(3, TwoLabels);
  client::SubmitOptions so;
  so.engine_options = kFast;
  auto ref_job = cl->Submit(input, so);
  ASSERT_TRUE(ref_job.ok()) << ref_job.status();
  ASSERT_EQ(cl->Wait(ref_job->job_id())->state(), v1::SUCCEEDED);
  const SegmentedMesh ref = cl->FetchResult(ref_job->job_id())->mesh;
  const std::string dir = testing::TempDir();
  for (const std::string& name : {std::string("in.mesh.gz"), std::string("in.msh.gz"), std::string("in.node")}) {
    const std::string path = dir + "/" + name;
    ASSERT_TRUE(WriteMesh(input, path).ok()) << name;
    auto job = cl->SubmitFile(path, so);
    ASSERT_TRUE(job.ok()) << name << ": " << job.status();
    EXPECT_EQ(job->input_tets(), int64_t(input.tets.size())) << name;
    auto done = cl->Wait(job->job_id());
    ASSERT_TRUE(done.ok()) << name << ": " << done.status();
    ASSERT_EQ(done->state(), v1::SUCCEEDED) << name << ": " << done->error().message();
    auto r = cl->FetchResult(job->job_id());
    ASSERT_TRUE(r.ok()) << name << ": " << r.status();
    std::string why;
    EXPECT_TRUE(testing::SameMesh(r->mesh, ref, &why)) << name << ": " << why;
  }
  // A .gz whose content is not a mesh: refused, naming the file.
  auto stub = testing::Connect(server_->address());
  v1::Job j;
  const grpc::Status s = testing::SubmitFile(*stub, "\x1f\x8b not really gzip", "broken.mesh.gz", "", Args(), &j);
  EXPECT_EQ(s.error_code(), grpc::INVALID_ARGUMENT) << s.error_message();
  EXPECT_TRUE(absl::StrContains(s.error_message(), "broken.mesh.gz")) << s.error_message();
}

// ---- malformed submit streams

// Writes `parts` (header or chunk each) as one SubmitJob stream.
grpc::Status SubmitRaw(v1::Tetflow::Stub& stub, const std::vector<v1::SubmitJobRequest>& parts) {
  auto ctx = testing::Ctx(kToken);
  v1::Job job;
  auto w = stub.SubmitJob(ctx.get(), &job);
  for (const auto& p : parts)
    if (!w->Write(p)) break;
  w->WritesDone();
  return w->Finish();
}

v1::SubmitJobRequest Header(v1::MeshEncoding e = v1::MESH_ENCODING_ARRAYS, const std::string& file = "") {
  v1::SubmitJobRequest r;
  r.mutable_header()->set_encoding(e);
  r.mutable_header()->set_file_name(file);
  (*r.mutable_header()->mutable_options())["outer_iterations"] = "1";
  return r;
}

v1::SubmitJobRequest Chunk(std::vector<double> xyz, std::vector<int32_t> tv, std::vector<int32_t> tl) {
  v1::SubmitJobRequest r;
  for (double x : xyz) r.mutable_chunk()->add_coordinates(x);
  for (int32_t x : tv) r.mutable_chunk()->add_tet_vertices(x);
  for (int32_t x : tl) r.mutable_chunk()->add_tet_labels(x);
  return r;
}

TEST_F(Edges, MalformedSubmitStreamsAreInvalidArgumentWithAMessage) {
  Start();
  auto stub = testing::Connect(server_->address());
  const std::vector<double> xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
  const v1::SubmitJobRequest good = Chunk(xyz, {0, 1, 2, 3}, {1});
  v1::SubmitJobRequest file_chunk;
  file_chunk.mutable_chunk()->set_file_data("MeshVersionFormatted 2\nDimension 3\nVertices\nnot a number\n");
  struct Case {
    std::string what;
    std::vector<v1::SubmitJobRequest> parts;
    std::string message_has;
  };
  const std::vector<Case> cases = {
      {"no message at all", {}, ""},
      {"a chunk before the header", {good, Header()}, ""},
      {"two headers", {Header(), Header(), good}, ""},
      {"a header and no mesh", {Header()}, ""},
      {"coordinates not a multiple of 3", {Header(), Chunk({0, 0, 0, 1}, {0, 1, 2, 3}, {1})}, ""},
      {"tet_vertices not a multiple of 4", {Header(), Chunk(xyz, {0, 1, 2}, {1})}, ""},
      {"labels and tets differ in number", {Header(), Chunk(xyz, {0, 1, 2, 3}, {1, 1})}, ""},
      {"a vertex id out of range", {Header(), Chunk(xyz, {0, 1, 2, 4}, {1})},
       "arrays: tet 1 (tet_vertices[0..3]): vertex index 5 is out of range 1..4"},
      {"a label 0", {Header(), Chunk(xyz, {0, 1, 2, 3}, {0})}, "arrays: tet 1 (tet_vertices[0..3]): label 0"},
      {"file bytes in an arrays stream", {Header(), file_chunk}, ""},
      {"a file that is not a mesh", {Header(v1::MESH_ENCODING_FILE, "x.mesh"), file_chunk}, "x.mesh:4"},
      {"a file with no name or format", {Header(v1::MESH_ENCODING_FILE, ""), file_chunk}, ""},
  };
  for (const Case& c : cases) {
    const grpc::Status s = SubmitRaw(*stub, c.parts);
    EXPECT_EQ(s.error_code(), grpc::INVALID_ARGUMENT) << c.what << ": " << s.error_code() << " " << s.error_message();
    EXPECT_FALSE(s.error_message().empty()) << c.what;
    if (!c.message_has.empty()) {
      EXPECT_TRUE(absl::StrContains(s.error_message(), c.message_has)) << c.what << ": " << s.error_message();
    }
  }
  // None of them made a job; a good stream still does (no encoding is arrays, as the proto says).
  auto ctx = testing::Ctx(kToken);
  v1::ListJobsResponse list;
  ASSERT_TRUE(stub->ListJobs(ctx.get(), v1::ListJobsRequest(), &list).ok());
  EXPECT_EQ(list.jobs_size(), 0);
  EXPECT_TRUE(SubmitRaw(*stub, {Header(), good}).ok());
  EXPECT_TRUE(SubmitRaw(*stub, {Header(v1::MESH_ENCODING_UNSPECIFIED), good}).ok());
}

// ---- size limits

std::unique_ptr<v1::Tetflow::Stub> BigMessageStub(const std::string& address) {
  grpc::ChannelArguments args;
  args.SetMaxSendMessageSize(64 << 20);  // so the client does not refuse to send it first
  return v1::Tetflow::NewStub(grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
}

TEST_F(Edges, AMessageOverTheServers16MiBIsResourceExhaustedAndOneUnderItIsRead) {
  Start();  // the default --max_input_mb: only the message limit applies
  auto stub = BigMessageStub(server_->address());
  // 17 MiB in one message: refused by gRPC before the service sees it.
  const grpc::Status over = SubmitRaw(*stub, {Header(), Chunk(std::vector<double>((17 << 20) / 8, 0.5), {}, {})});
  EXPECT_EQ(over.error_code(), grpc::RESOURCE_EXHAUSTED) << over.error_code() << " " << over.error_message();
  // 15 MiB: read, then refused as a mesh (coordinates and no tets), not for its size.
  const grpc::Status under = SubmitRaw(*stub, {Header(), Chunk(std::vector<double>((15 << 20) / 8, 0.5), {}, {})});
  EXPECT_EQ(under.error_code(), grpc::INVALID_ARGUMENT) << under.error_code() << " " << under.error_message();
}

TEST_F(Edges, AnInputOverMaxInputIsResourceExhausted) {
  ServerConfig c;
  c.max_input_bytes = 64 << 10;
  Start(c);
  auto stub = BigMessageStub(server_->address());
  grpc::Status s;
  // An input past --max_input_mb (here 64 KiB), in messages of the usual size: refused with the limit.
  testing::SubmitArgs a = Args();
  v1::Job j;
  s = testing::SubmitMesh(*stub, testing::CubeGrid(12, TwoLabels), a, &j);
  EXPECT_EQ(s.error_code(), grpc::RESOURCE_EXHAUSTED) << s.error_code() << " " << s.error_message();
  // The same as a file, and when the header announces it (expected_bytes).
  const std::string bytes = *WriteMeshToBytes(testing::CubeGrid(12, TwoLabels), MeshFormat::kMedit);
  ASSERT_GT(bytes.size(), size_t(64 << 10));
  s = testing::SubmitFile(*stub, bytes, "big.mesh", "", a, &j);
  EXPECT_EQ(s.error_code(), grpc::RESOURCE_EXHAUSTED) << s.error_code() << " " << s.error_message();
  v1::SubmitJobRequest h = Header(v1::MESH_ENCODING_FILE, "big.mesh");
  h.mutable_header()->set_expected_bytes(int64_t(bytes.size()));
  s = SubmitRaw(*stub, {h});
  EXPECT_EQ(s.error_code(), grpc::RESOURCE_EXHAUSTED) << s.error_code() << " " << s.error_message();
  // Under the limit: accepted.
  EXPECT_TRUE(testing::SubmitMesh(*stub, testing::CubeGrid(2, TwoLabels), a, &j).ok());
}

}  // namespace
}  // namespace tetflow
