#include "fake_server.h"

#include <chrono>

namespace tetflow::testing {

grpc::Status FakeTetflow::Auth(grpc::ServerContext* ctx) {
  std::string auth;
  auto it = ctx->client_metadata().find("authorization");
  if (it != ctx->client_metadata().end()) auth.assign(it->second.data(), it->second.size());
  std::lock_guard<std::mutex> lock(st_->mu);
  st_->auth_seen.push_back(auth);
  if (!st_->required_token.empty() && auth != "Bearer " + st_->required_token)
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "missing or wrong token");
  return grpc::Status::OK;
}

grpc::Status FakeTetflow::SubmitJob(grpc::ServerContext* ctx,
                                    grpc::ServerReader<v1::SubmitJobRequest>* reader,
                                    v1::Job* out) {
  if (auto s = Auth(ctx); !s.ok()) return s;
  FakeState::Submission sub;
  v1::SubmitJobRequest req;
  bool first = true;
  while (reader->Read(&req)) {
    if (first) {
      if (!req.has_header())
        return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "first message must be a header");
      sub.header = req.header();
      first = false;
      continue;
    }
    const auto& c = req.chunk();
    ++sub.chunks;
    sub.coordinates.insert(sub.coordinates.end(), c.coordinates().begin(), c.coordinates().end());
    sub.tet_vertices.insert(sub.tet_vertices.end(), c.tet_vertices().begin(), c.tet_vertices().end());
    sub.tet_labels.insert(sub.tet_labels.end(), c.tet_labels().begin(), c.tet_labels().end());
    sub.file_data += c.file_data();
  }
  std::lock_guard<std::mutex> lock(st_->mu);
  st_->submissions.push_back(sub);
  if (st_->fail_submits > 0) {
    --st_->fail_submits;
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, "fake: not now");
  }
  for (const auto& [k, v] : sub.header.options()) {
    if (k == "bogus")
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "unknown option 'bogus'");
  }
  auto known = st_->job_by_request.find(sub.header.request_id());
  if (known != st_->job_by_request.end()) {
    *out = st_->jobs[known->second];
    return grpc::Status::OK;
  }
  const std::string id = "job-" + std::to_string(st_->jobs.size() + 1);
  v1::Job job;
  job.set_job_id(id);
  job.set_state(v1::QUEUED);
  job.set_request_id(sub.header.request_id());
  job.set_name(sub.header.name());
  *job.mutable_options() = sub.header.options();
  job.set_input_tets(int64_t(sub.tet_labels.size()));
  st_->jobs[id] = job;
  st_->job_by_request[sub.header.request_id()] = id;
  *out = job;
  return grpc::Status::OK;
}

grpc::Status FakeTetflow::GetJob(grpc::ServerContext* ctx, const v1::GetJobRequest* req,
                                 v1::Job* out) {
  if (auto s = Auth(ctx); !s.ok()) return s;
  std::lock_guard<std::mutex> lock(st_->mu);
  if (st_->fail_gets > 0) {
    --st_->fail_gets;
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, "fake: not now");
  }
  auto it = st_->jobs.find(req->job_id());
  if (it == st_->jobs.end())
    return grpc::Status(grpc::StatusCode::NOT_FOUND, "no job " + req->job_id());
  *out = it->second;
  return grpc::Status::OK;
}

grpc::Status FakeTetflow::ListJobs(grpc::ServerContext* ctx, const v1::ListJobsRequest* req,
                                   v1::ListJobsResponse* out) {
  if (auto s = Auth(ctx); !s.ok()) return s;
  std::lock_guard<std::mutex> lock(st_->mu);
  // Pages of one job, to exercise page tokens.
  size_t start = req->page_token().empty() ? 0 : std::stoul(req->page_token());
  size_t i = 0;
  for (const auto& [id, job] : st_->jobs) {
    if (i++ < start) continue;
    *out->add_jobs() = job;
    if (i < st_->jobs.size()) out->set_next_page_token(std::to_string(i));
    break;
  }
  return grpc::Status::OK;
}

grpc::Status FakeTetflow::WatchJob(grpc::ServerContext* ctx, const v1::WatchJobRequest* req,
                                   grpc::ServerWriter<v1::JobEvent>* writer) {
  if (auto s = Auth(ctx); !s.ok()) return s;
  std::unique_lock<std::mutex> lock(st_->mu);
  if (!st_->jobs.count(req->job_id()))
    return grpc::Status(grpc::StatusCode::NOT_FOUND, "no job " + req->job_id());
  st_->watch_after.push_back(req->after_sequence());
  int drop_after = st_->drop_watch_after;
  st_->drop_watch_after = 0;
  int64_t next = req->after_sequence() + 1;
  int sent = 0;
  while (true) {
    auto& evs = st_->events[req->job_id()];
    while (next <= int64_t(evs.size())) {
      v1::JobEvent ev = evs[size_t(next - 1)];
      ++next;
      lock.unlock();
      if (!writer->Write(ev)) return grpc::Status::OK;
      lock.lock();
      ++sent;
      if (ev.has_state_change() && (ev.state_change().state() == v1::SUCCEEDED ||
                                    ev.state_change().state() == v1::FAILED ||
                                    ev.state_change().state() == v1::CANCELLED))
        return grpc::Status::OK;
      if (drop_after > 0 && sent >= drop_after)
        return grpc::Status(grpc::StatusCode::UNAVAILABLE, "fake: dropped the watch");
    }
    if (st_->stopping) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "fake: shutting down");
    if (ctx->IsCancelled()) return grpc::Status::CANCELLED;
    st_->cv.wait_for(lock, std::chrono::milliseconds(20));
  }
}

grpc::Status FakeTetflow::CancelJob(grpc::ServerContext* ctx, const v1::CancelJobRequest* req,
                                    v1::Job* out) {
  if (auto s = Auth(ctx); !s.ok()) return s;
  std::lock_guard<std::mutex> lock(st_->mu);
  auto it = st_->jobs.find(req->job_id());
  if (it == st_->jobs.end())
    return grpc::Status(grpc::StatusCode::NOT_FOUND, "no job " + req->job_id());
  it->second.set_state(v1::CANCELLED);
  *out = it->second;
  return grpc::Status::OK;
}

grpc::Status FakeTetflow::FetchResult(grpc::ServerContext* ctx, const v1::FetchResultRequest* req,
                                      grpc::ServerWriter<v1::FetchResultResponse>* writer) {
  if (auto s = Auth(ctx); !s.ok()) return s;
  std::lock_guard<std::mutex> lock(st_->mu);
  auto it = st_->jobs.find(req->job_id());
  if (it == st_->jobs.end())
    return grpc::Status(grpc::StatusCode::NOT_FOUND, "no job " + req->job_id());
  if (it->second.state() != v1::SUCCEEDED)
    return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "job has no result");
  v1::FetchResultResponse head;
  auto* h = head.mutable_header();
  h->set_vertices(int64_t(st_->result_coordinates.size() / 3));
  h->set_tets(int64_t(st_->result_labels.size()));
  h->set_encoding(req->encoding());
  writer->Write(head);
  if (req->encoding() == v1::MESH_ENCODING_FILE) {
    const std::string data = req->format() + ":" + st_->result_file;
    for (size_t i = 0; i < data.size(); i += 7) {
      v1::FetchResultResponse r;
      r.mutable_chunk()->set_file_data(data.substr(i, 7));
      writer->Write(r);
    }
    return grpc::Status::OK;
  }
  // Deliberately awkward chunks: 5 doubles / 7 ints each, so points and tets straddle.
  for (size_t i = 0; i < st_->result_coordinates.size(); i += 5) {
    v1::FetchResultResponse r;
    for (size_t k = i; k < std::min(i + 5, st_->result_coordinates.size()); ++k)
      r.mutable_chunk()->add_coordinates(st_->result_coordinates[k]);
    writer->Write(r);
  }
  for (size_t i = 0; i < st_->result_tets.size(); i += 7) {
    v1::FetchResultResponse r;
    for (size_t k = i; k < std::min(i + 7, st_->result_tets.size()); ++k)
      r.mutable_chunk()->add_tet_vertices(st_->result_tets[k]);
    writer->Write(r);
  }
  v1::FetchResultResponse r;
  for (int32_t l : st_->result_labels) r.mutable_chunk()->add_tet_labels(l);
  writer->Write(r);
  return grpc::Status::OK;
}

grpc::Status FakeTetflow::DeleteJob(grpc::ServerContext* ctx, const v1::DeleteJobRequest* req,
                                    v1::DeleteJobResponse*) {
  if (auto s = Auth(ctx); !s.ok()) return s;
  std::lock_guard<std::mutex> lock(st_->mu);
  if (!st_->jobs.erase(req->job_id()))
    return grpc::Status(grpc::StatusCode::NOT_FOUND, "no job " + req->job_id());
  return grpc::Status::OK;
}

void FakeServer::Start() {
  {
    std::lock_guard<std::mutex> lock(state->mu);
    state->stopping = false;
  }
  service_ = std::make_unique<FakeTetflow>(state);
  grpc::ServerBuilder b;
  b.AddListeningPort("127.0.0.1:" + std::to_string(port_), grpc::InsecureServerCredentials(),
                     &port_);
  b.RegisterService(service_.get());
  server_ = b.BuildAndStart();
}

void FakeServer::Stop() {
  if (!server_) return;
  {
    std::lock_guard<std::mutex> lock(state->mu);
    state->stopping = true;
  }
  state->cv.notify_all();
  server_->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(200));
  server_->Wait();
  server_.reset();
  service_.reset();
}

void FakeServer::AddStep(const std::string& job_id, const std::string& step, double q_min) {
  std::lock_guard<std::mutex> lock(state->mu);
  auto& evs = state->events[job_id];
  v1::JobEvent ev;
  ev.set_job_id(job_id);
  ev.set_sequence(int64_t(evs.size()) + 1);
  ev.mutable_step()->set_step(step);
  ev.mutable_step()->mutable_stats()->set_q_min(q_min);
  evs.push_back(ev);
  state->jobs[job_id].set_last_sequence(ev.sequence());
  state->jobs[job_id].set_state(v1::RUNNING);
  state->cv.notify_all();
}

void FakeServer::AddState(const std::string& job_id, v1::JobState st, const std::string& reason) {
  std::lock_guard<std::mutex> lock(state->mu);
  auto& evs = state->events[job_id];
  v1::JobEvent ev;
  ev.set_job_id(job_id);
  ev.set_sequence(int64_t(evs.size()) + 1);
  ev.mutable_state_change()->set_state(st);
  ev.mutable_state_change()->set_reason(reason);
  evs.push_back(ev);
  state->jobs[job_id].set_last_sequence(ev.sequence());
  state->jobs[job_id].set_state(st);
  state->cv.notify_all();
}

}  // namespace tetflow::testing
