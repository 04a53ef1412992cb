#include "server_test_util.h"

#include <chrono>
#include <thread>

#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "server/job_manager.h"
#include "server/mesh_convert.h"

namespace tetflow::testing {

std::unique_ptr<v1::Tetflow::Stub> Connect(const std::string& address) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(16 << 20);
  return v1::Tetflow::NewStub(
      grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
}

std::unique_ptr<grpc::ClientContext> Ctx(const std::string& token, int timeout_s) {
  auto c = std::make_unique<grpc::ClientContext>();
  if (!token.empty()) c->AddMetadata("authorization", "Bearer " + token);
  c->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(timeout_s));
  return c;
}

static grpc::Status SubmitChunks(v1::Tetflow::Stub& stub, const v1::SubmitHeader& header,
                                 const std::vector<v1::MeshChunk>& chunks, const std::string& token,
                                 v1::Job* job) {
  auto ctx = Ctx(token);
  auto w = stub.SubmitJob(ctx.get(), job);
  v1::SubmitJobRequest r;
  *r.mutable_header() = header;
  bool ok = w->Write(r);
  for (size_t i = 0; ok && i < chunks.size(); ++i) {
    *r.mutable_chunk() = chunks[i];
    ok = w->Write(r);
  }
  w->WritesDone();
  return w->Finish();
}

grpc::Status SubmitMesh(v1::Tetflow::Stub& stub, const SegmentedMesh& mesh, const SubmitArgs& a,
                        v1::Job* job) {
  v1::SubmitHeader h;
  h.set_request_id(a.request_id);
  h.set_encoding(v1::MESH_ENCODING_ARRAYS);
  for (const auto& [k, v] : a.options) (*h.mutable_options())[k] = v;
  std::vector<v1::MeshChunk> chunks;
  server::ForEachArrayChunk(mesh, a.chunk_bytes, [&](const v1::MeshChunk& c) {
    chunks.push_back(c);
    return true;
  });
  return SubmitChunks(stub, h, chunks, a.token, job);
}

grpc::Status SubmitFile(v1::Tetflow::Stub& stub, const std::string& bytes, const std::string& file_name,
                        const std::string& format, const SubmitArgs& a, v1::Job* job) {
  v1::SubmitHeader h;
  h.set_request_id(a.request_id);
  h.set_encoding(v1::MESH_ENCODING_FILE);
  h.set_file_name(file_name);
  h.set_format(format);
  for (const auto& [k, v] : a.options) (*h.mutable_options())[k] = v;
  std::vector<v1::MeshChunk> chunks;
  for (size_t off = 0; off < bytes.size(); off += a.chunk_bytes) {
    chunks.emplace_back();
    chunks.back().set_file_data(bytes.substr(off, a.chunk_bytes));
  }
  return SubmitChunks(stub, h, chunks, a.token, job);
}

grpc::Status WatchAll(v1::Tetflow::Stub& stub, const std::string& job_id, int64_t after,
                      std::vector<v1::JobEvent>* events, const std::string& token, int max_events) {
  auto ctx = Ctx(token, 120);
  v1::WatchJobRequest req;
  req.set_job_id(job_id);
  req.set_after_sequence(after);
  auto r = stub.WatchJob(ctx.get(), req);
  v1::JobEvent e;
  int n = 0;
  while (r->Read(&e)) {
    events->push_back(e);
    if (max_events >= 0 && ++n >= max_events) {
      ctx->TryCancel();
      break;
    }
  }
  return r->Finish();
}

grpc::Status FetchMesh(v1::Tetflow::Stub& stub, const std::string& job_id, SegmentedMesh* mesh,
                       v1::ResultHeader* header, const std::string& token) {
  auto ctx = Ctx(token);
  v1::FetchResultRequest req;
  req.set_job_id(job_id);
  req.set_chunk_bytes(32 << 10);
  auto r = stub.FetchResult(ctx.get(), req);
  v1::FetchResultResponse msg;
  server::MeshAssembler asm_(int64_t(1) << 40);
  bool first = true;
  while (r->Read(&msg)) {
    if (first) {
      if (header) *header = msg.header();
      first = false;
      continue;
    }
    asm_.Add(msg.chunk()).IgnoreError();
  }
  grpc::Status s = r->Finish();
  if (!s.ok()) return s;
  v1::SubmitHeader h;
  std::string fmt;
  auto m = asm_.Finish(h, &fmt);
  if (!m.ok()) return grpc::Status(grpc::INTERNAL, std::string(m.status().message()));
  *mesh = *std::move(m);
  return s;
}

v1::Job WaitTerminal(v1::Tetflow::Stub& stub, const std::string& job_id, double timeout_s,
                     const std::string& token) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  v1::Job j;
  for (;;) {
    auto ctx = Ctx(token);
    v1::GetJobRequest req;
    req.set_job_id(job_id);
    grpc::Status s = stub.GetJob(ctx.get(), req, &j);
    if (s.ok() && server::IsTerminal(j.state())) return j;
    if (std::chrono::steady_clock::now() > until) return j;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

bool SameMesh(const SegmentedMesh& a, const SegmentedMesh& b, std::string* why) {
  if (a.points.size() != b.points.size() || a.tets.size() != b.tets.size()) {
    *why = absl::StrCat("sizes differ: ", a.points.size(), "/", a.tets.size(), " vs ", b.points.size(),
                        "/", b.tets.size());
    return false;
  }
  for (size_t i = 0; i < a.points.size(); ++i)
    if (a.points[i] != b.points[i]) {  // exact
      *why = absl::StrCat("point ", i, " differs");
      return false;
    }
  for (size_t i = 0; i < a.tets.size(); ++i)
    if (a.tets[i] != b.tets[i] || a.labels[i] != b.labels[i]) {
      *why = absl::StrCat("tet ", i, " differs");
      return false;
    }
  return true;
}

v1::Job GetJob(v1::Tetflow::Stub& stub, const std::string& job_id, grpc::Status* status) {
  auto ctx = Ctx();
  v1::GetJobRequest r;
  r.set_job_id(job_id);
  v1::Job j;
  grpc::Status s = stub.GetJob(ctx.get(), r, &j);
  if (status) *status = s;
  return j;
}

int TwoLabels(int i, int, int) { return i < 2 ? 1 : 2; }

server::StoredJob MakeJob(const std::string& id, const std::string& owner, const std::string& req) {
  server::StoredJob j;
  j.owner = owner;
  j.job.set_job_id(id);
  j.job.set_request_id(req);
  j.job.set_state(v1::QUEUED);
  const std::map<std::string, std::string> options = {{"outer_iterations", "1"}};
  j.job.mutable_options()->insert(options.begin(), options.end());  // (operator[] trips GCC 12 -Wrestrict)
  return j;
}

server::StoredJob NewJob(const std::string& id, const std::string& req) {
  server::StoredJob j;
  j.job.set_job_id(id);
  j.job.set_request_id(req);
  return j;
}

v1::JobEvent StepEvent(const std::string& id, int64_t seq, const std::string& step) {
  v1::JobEvent e;
  e.set_job_id(id);
  e.set_sequence(seq);
  e.mutable_step()->set_step(step);
  return e;
}

}  // namespace tetflow::testing
