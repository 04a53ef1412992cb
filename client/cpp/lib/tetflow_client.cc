#include "client/cpp/lib/tetflow_client.h"

#include <algorithm>
#include <cstdio>
#include <random>
#include <thread>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "grpcpp/create_channel.h"
#include "grpcpp/security/credentials.h"

namespace tetflow::client {

// ---------------------------------------------------------------------------------------------
// Small helpers

absl::Status FromGrpc(const grpc::Status& s) {
  if (s.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(s.error_code()), s.error_message());
}

bool IsTerminal(v1::JobState s) {
  return s == v1::SUCCEEDED || s == v1::FAILED || s == v1::CANCELLED;
}

std::string StateName(v1::JobState s) { return v1::JobState_Name(s); }

absl::StatusOr<v1::JobState> ParseStateName(absl::string_view name) {
  v1::JobState s;
  if (v1::JobState_Parse(absl::AsciiStrToUpper(name), &s) && s != v1::JOB_STATE_UNSPECIFIED)
    return s;
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown job state '", name, "' (QUEUED, RUNNING, SUCCEEDED, FAILED or CANCELLED)"));
}

QualityStats StatsFromProto(const v1::QualityStats& p) {
  QualityStats s;
  s.vertices = p.vertices();
  s.tets = p.tets();
  s.q_min = p.q_min();
  s.q_max = p.q_max();
  s.q_avg = p.q_avg();
  for (int i = 0; i < p.q_bins_size() && i < 5; ++i) s.q_bins[i] = p.q_bins(i);
  s.dihedral_min = p.dihedral_min();
  s.dihedral_max = p.dihedral_max();
  for (int i = 0; i < p.min_dihedral_below_size() && i < 4; ++i)
    s.min_dihedral_below[i] = p.min_dihedral_below(i);
  s.max_dihedral_above_160 = p.max_dihedral_above_160();
  s.max_dihedral_above_170 = p.max_dihedral_above_170();
  s.dihedral_histogram.assign(p.dihedral_histogram().begin(), p.dihedral_histogram().end());
  s.inverted = p.inverted();
  s.edge_length_mean = p.edge_length_mean();
  for (const auto& [label, ls] : p.per_label()) s.per_label[label] = {ls.tets(), ls.volume()};
  s.labels = p.labels();
  s.patches = p.patches();
  s.exterior_patches = p.exterior_patches();
  s.interface_triangles = p.interface_triangles();
  s.interface_area = p.interface_area();
  s.exterior_area = p.exterior_area();
  s.total_volume = p.total_volume();
  return s;
}

v1::QualityStats StatsToProto(const QualityStats& s) {
  v1::QualityStats p;
  p.set_vertices(s.vertices);
  p.set_tets(s.tets);
  p.set_q_min(s.q_min);
  p.set_q_max(s.q_max);
  p.set_q_avg(s.q_avg);
  for (int64_t b : s.q_bins) p.add_q_bins(b);
  p.set_dihedral_min(s.dihedral_min);
  p.set_dihedral_max(s.dihedral_max);
  for (int64_t b : s.min_dihedral_below) p.add_min_dihedral_below(b);
  p.set_max_dihedral_above_160(s.max_dihedral_above_160);
  p.set_max_dihedral_above_170(s.max_dihedral_above_170);
  for (int64_t b : s.dihedral_histogram) p.add_dihedral_histogram(b);
  p.set_inverted(s.inverted);
  p.set_edge_length_mean(s.edge_length_mean);
  for (const auto& [label, ls] : s.per_label) {
    auto& out = (*p.mutable_per_label())[label];
    out.set_tets(ls.tets);
    out.set_volume(ls.volume);
  }
  p.set_labels(s.labels);
  p.set_patches(s.patches);
  p.set_exterior_patches(s.exterior_patches);
  p.set_interface_triangles(s.interface_triangles);
  p.set_interface_area(s.interface_area);
  p.set_exterior_area(s.exterior_area);
  p.set_total_volume(s.total_volume);
  return p;
}

StepReport StepFromProto(const v1::StepEvent& e) {
  StepReport r;
  r.step = e.step();
  r.iteration = e.iteration();
  r.elapsed_seconds = e.elapsed_seconds();
  r.step_seconds = e.step_seconds();
  r.stats = StatsFromProto(e.stats());
  for (const auto& [label, d] : e.volume_drift()) r.volume_drift[label] = d;
  r.max_volume_drift = e.max_volume_drift();
  r.max_displacement = e.max_displacement();
  r.max_interface_distance = e.max_interface_distance();
  for (const auto& [k, v] : e.counters()) r.counters[k] = v;
  return r;
}

// ---------------------------------------------------------------------------------------------
// Backoff

Backoff::Backoff(double budget_seconds, double initial_seconds, double max_seconds)
    : budget_(budget_seconds), initial_(initial_seconds), max_(max_seconds), delay_(initial_seconds) {
  Reset();
}

void Backoff::Reset() {
  delay_ = initial_;
  deadline_ = std::chrono::steady_clock::now() +
              std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                  std::chrono::duration<double>(budget_));
}

bool Backoff::Wait() {
  const auto now = std::chrono::steady_clock::now();
  if (now >= deadline_) return false;
  thread_local std::mt19937 rng{std::random_device{}()};
  const double jitter = std::uniform_real_distribution<double>(0.8, 1.2)(rng);
  auto d = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(delay_ * jitter));
  d = std::min(d, deadline_ - now);
  std::this_thread::sleep_for(d);
  delay_ = std::min(delay_ * 2, max_);
  return true;
}

// ---------------------------------------------------------------------------------------------
// Client

absl::StatusOr<std::unique_ptr<Client>> Client::Connect(const ConnectOptions& options) {
  if (options.address.empty()) return absl::InvalidArgumentError("no server address given");
  std::shared_ptr<grpc::ChannelCredentials> creds;
  if (options.tls || !options.tls_ca_pem.empty()) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = options.tls_ca_pem;
    creds = grpc::SslCredentials(ssl);
  } else {
    creds = grpc::InsecureChannelCredentials();
  }
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(16 << 20);
  auto channel = grpc::CreateCustomChannel(options.address, creds, args);
  return std::make_unique<Client>(std::move(channel), options);
}

Client::Client(std::shared_ptr<grpc::Channel> channel, const ConnectOptions& options)
    : options_(options), channel_(std::move(channel)), stub_(v1::Tetflow::NewStub(channel_)) {}

void Client::Prepare(grpc::ClientContext& ctx, double deadline_seconds) const {
  if (!options_.token.empty()) ctx.AddMetadata("authorization", "Bearer " + options_.token);
  if (deadline_seconds > 0) {
    ctx.set_deadline(std::chrono::system_clock::now() +
                     std::chrono::duration_cast<std::chrono::system_clock::duration>(
                         std::chrono::duration<double>(deadline_seconds)));
  }
}

grpc::Status Client::Unary(const std::function<grpc::Status(grpc::ClientContext*)>& call) const {
  return Retry([&] {
    grpc::ClientContext ctx;
    Prepare(ctx, options_.deadline_seconds);
    return call(&ctx);
  });
}

grpc::Status Client::Retry(const std::function<grpc::Status()>& call) const {
  Backoff backoff(options_.retry_seconds, options_.initial_backoff_seconds,
                  options_.max_backoff_seconds);
  while (true) {
    grpc::Status s = call();
    if (s.error_code() != grpc::StatusCode::UNAVAILABLE || !backoff.Wait()) return s;
  }
}

std::string NewRequestId() {
  std::random_device rd;
  std::mt19937_64 rng((uint64_t(rd()) << 32) ^ rd());
  char buf[33];
  std::snprintf(buf, sizeof buf, "%016llx%016llx", static_cast<unsigned long long>(rng()),
                static_cast<unsigned long long>(rng()));
  return buf;
}

namespace {
// Yields MeshChunks of about `chunk_bytes` from flat arrays; arrays are split anywhere.
class ArrayChunker {
 public:
  ArrayChunker(const double* coords, size_t nc, const int32_t* tv, size_t ntv, const int32_t* tl,
               size_t ntl, const int32_t* triv, size_t ntriv, const int32_t* tril, size_t ntril,
               size_t chunk_bytes)
      : coords_(coords), nc_(nc), tv_(tv), ntv_(ntv), tl_(tl), ntl_(ntl), triv_(triv),
        ntriv_(ntriv), tril_(tril), ntril_(ntril),
        per_double_(std::max<size_t>(1, chunk_bytes / 8)),
        per_int_(std::max<size_t>(1, chunk_bytes / 4)) {}
  void Rewind() { pos_ = 0; }
  bool Next(v1::MeshChunk& c) {
    // Concatenated virtual array: coords, tet ids, labels, triangle ids, triangle labels.
    const size_t ends[5] = {nc_, nc_ + ntv_, nc_ + ntv_ + ntl_, nc_ + ntv_ + ntl_ + ntriv_,
                            nc_ + ntv_ + ntl_ + ntriv_ + ntril_};
    if (pos_ >= ends[4]) return false;
    int part = 0;
    while (pos_ >= ends[part]) ++part;
    const size_t begin = part == 0 ? 0 : ends[part - 1];
    const size_t off = pos_ - begin, size = ends[part] - begin;
    const size_t n = std::min(size - off, part == 0 ? per_double_ : per_int_);
    switch (part) {
      case 0: c.mutable_coordinates()->Add(coords_ + off, coords_ + off + n); break;
      case 1: c.mutable_tet_vertices()->Add(tv_ + off, tv_ + off + n); break;
      case 2: c.mutable_tet_labels()->Add(tl_ + off, tl_ + off + n); break;
      case 3: c.mutable_triangle_vertices()->Add(triv_ + off, triv_ + off + n); break;
      case 4: c.mutable_triangle_labels()->Add(tril_ + off, tril_ + off + n); break;
    }
    pos_ += n;
    return true;
  }
  size_t bytes() const { return nc_ * 8 + (ntv_ + ntl_ + ntriv_ + ntril_) * 4; }

 private:
  const double* coords_; size_t nc_;
  const int32_t* tv_; size_t ntv_;
  const int32_t* tl_; size_t ntl_;
  const int32_t* triv_; size_t ntriv_;
  const int32_t* tril_; size_t ntril_;
  size_t per_double_, per_int_;
  size_t pos_ = 0;
};

v1::SubmitHeader MakeHeader(const SubmitOptions& o) {
  v1::SubmitHeader h;
  h.set_request_id(o.request_id.empty() ? NewRequestId() : o.request_id);
  for (const auto& [k, v] : o.engine_options) (*h.mutable_options())[k] = v;
  h.set_name(o.name);
  return h;
}
}  // namespace

absl::StatusOr<v1::Job> Client::SubmitStream(v1::SubmitHeader header,
                                             const std::function<bool(v1::MeshChunk&)>& next_chunk,
                                             const std::function<void()>& rewind) {
  const double deadline =
      options_.deadline_seconds + 5.0 * double(header.expected_bytes()) / double(1 << 20);
  v1::Job job;
  grpc::Status s = Retry([&]() -> grpc::Status {
    rewind();
    grpc::ClientContext ctx;
    Prepare(ctx, deadline);
    auto writer = stub_->SubmitJob(&ctx, &job);
    v1::SubmitJobRequest req;
    *req.mutable_header() = header;
    bool ok = writer->Write(req);
    while (ok) {
      v1::SubmitJobRequest chunk;
      if (!next_chunk(*chunk.mutable_chunk())) break;
      ok = writer->Write(chunk);  // false: the server ended the call; Finish() says why
    }
    if (ok) writer->WritesDone();
    return writer->Finish();
  });
  if (!s.ok()) return FromGrpc(s);
  return job;
}

absl::StatusOr<v1::Job> Client::Submit(const std::vector<double>& coordinates,
                                       const std::vector<int32_t>& tet_vertices,
                                       const std::vector<int32_t>& tet_labels,
                                       const SubmitOptions& options) {
  if (coordinates.size() % 3 != 0 || tet_vertices.size() % 4 != 0 ||
      tet_labels.size() * 4 != tet_vertices.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "arrays: ", coordinates.size(), " coordinates (need 3 per vertex), ", tet_vertices.size(),
        " tet vertex ids (need 4 per tet), ", tet_labels.size(), " labels (need 1 per tet)"));
  }
  ArrayChunker chunker(coordinates.data(), coordinates.size(), tet_vertices.data(),
                       tet_vertices.size(), tet_labels.data(), tet_labels.size(), nullptr, 0,
                       nullptr, 0, options_.chunk_bytes);
  v1::SubmitHeader h = MakeHeader(options);
  h.set_encoding(v1::MESH_ENCODING_ARRAYS);
  h.set_expected_bytes(int64_t(chunker.bytes()));
  return SubmitStream(h, [&](v1::MeshChunk& c) { return chunker.Next(c); },
                      [&] { chunker.Rewind(); });
}

absl::StatusOr<v1::Job> Client::Submit(const SegmentedMesh& mesh, const SubmitOptions& options) {
  static_assert(sizeof(Vec3) == 3 * sizeof(double) && sizeof(Tet) == 4 * sizeof(int32_t) &&
                sizeof(Tri) == 3 * sizeof(int32_t));
  ArrayChunker chunker(
      mesh.points.empty() ? nullptr : mesh.points[0].data(), mesh.points.size() * 3,
      mesh.tets.empty() ? nullptr : mesh.tets[0].data(), mesh.tets.size() * 4, mesh.labels.data(),
      mesh.labels.size(), mesh.triangles.empty() ? nullptr : mesh.triangles[0].data(),
      mesh.triangles.size() * 3, mesh.triangle_labels.data(), mesh.triangle_labels.size(),
      options_.chunk_bytes);
  v1::SubmitHeader h = MakeHeader(options);
  h.set_encoding(v1::MESH_ENCODING_ARRAYS);
  h.set_expected_bytes(int64_t(chunker.bytes()));
  return SubmitStream(h, [&](v1::MeshChunk& c) { return chunker.Next(c); },
                      [&] { chunker.Rewind(); });
}

absl::StatusOr<v1::Job> Client::GetJob(const std::string& job_id) {
  v1::GetJobRequest req;
  req.set_job_id(job_id);
  v1::Job job;
  grpc::Status s = Unary([&](grpc::ClientContext* ctx) { return stub_->GetJob(ctx, req, &job); });
  if (!s.ok()) return FromGrpc(s);
  return job;
}

absl::StatusOr<std::vector<v1::Job>> Client::ListJobs(const std::vector<v1::JobState>& states) {
  std::vector<v1::Job> out;
  v1::ListJobsRequest req;
  req.set_page_size(1000);
  for (v1::JobState st : states) req.add_states(st);
  while (true) {
    v1::ListJobsResponse resp;
    grpc::Status s = Unary([&](grpc::ClientContext* ctx) { return stub_->ListJobs(ctx, req, &resp); });
    if (!s.ok()) return FromGrpc(s);
    for (auto& j : *resp.mutable_jobs()) out.push_back(std::move(j));
    if (resp.next_page_token().empty()) return out;
    req.set_page_token(resp.next_page_token());
  }
}

absl::StatusOr<v1::Job> Client::Cancel(const std::string& job_id) {
  v1::CancelJobRequest req;
  req.set_job_id(job_id);
  v1::Job job;
  grpc::Status s = Unary([&](grpc::ClientContext* ctx) { return stub_->CancelJob(ctx, req, &job); });
  if (!s.ok()) return FromGrpc(s);
  return job;
}

absl::Status Client::Delete(const std::string& job_id) {
  v1::DeleteJobRequest req;
  req.set_job_id(job_id);
  v1::DeleteJobResponse resp;
  return FromGrpc(Unary([&](grpc::ClientContext* ctx) { return stub_->DeleteJob(ctx, req, &resp); }));
}

absl::StatusOr<v1::DescribeOptionsResponse> Client::DescribeOptions() {
  v1::DescribeOptionsResponse resp;
  grpc::Status s = Unary([&](grpc::ClientContext* ctx) { return stub_->DescribeOptions(ctx, v1::DescribeOptionsRequest(), &resp); });
  if (!s.ok()) return FromGrpc(s);
  return resp;
}

absl::StatusOr<v1::ServerInfo> Client::GetServerInfo() {
  v1::ServerInfo resp;
  grpc::Status s = Unary([&](grpc::ClientContext* ctx) { return stub_->GetServerInfo(ctx, v1::GetServerInfoRequest(), &resp); });
  if (!s.ok()) return FromGrpc(s);
  return resp;
}

absl::StatusOr<std::string> Client::Health(const std::string& service) {
  grpc::ClientContext ctx;
  Prepare(ctx, options_.deadline_seconds);
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  grpc::health::v1::HealthCheckResponse resp;
  grpc::Status s = grpc::health::v1::Health::NewStub(channel_)->Check(&ctx, req, &resp);
  if (!s.ok()) return FromGrpc(s);
  return grpc::health::v1::HealthCheckResponse::ServingStatus_Name(resp.status());
}

// ---------------------------------------------------------------------------------------------
// Events

EventStream::EventStream(Client* client, std::string job_id, int64_t after_sequence)
    : client_(client), job_id_(std::move(job_id)), last_sequence_(after_sequence),
      backoff_(client->options_.retry_seconds, client->options_.initial_backoff_seconds,
               client->options_.max_backoff_seconds) {}

EventStream::~EventStream() {
  std::unique_lock<std::mutex> lock(mu_);
  if (reader_ != nullptr) {
    context_->TryCancel();
    v1::JobEvent ev;
    while (reader_->Read(&ev)) {
    }
    reader_->Finish().ok();
  }
}

void EventStream::Cancel() {
  std::unique_lock<std::mutex> lock(mu_);
  cancelled_ = true;
  if (context_ != nullptr) context_->TryCancel();
}

bool EventStream::Reconnect() {
  std::unique_lock<std::mutex> lock(mu_);
  if (cancelled_) return false;
  context_ = std::make_unique<grpc::ClientContext>();
  client_->Prepare(*context_, 0);
  v1::WatchJobRequest req;
  req.set_job_id(job_id_);
  req.set_after_sequence(last_sequence_);
  reader_ = client_->stub_->WatchJob(context_.get(), req);
  return true;
}

bool EventStream::Next(v1::JobEvent* event) {
  while (!done_) {
    if (reader_ == nullptr && !Reconnect()) {
      status_ = absl::CancelledError("watch cancelled");
      return false;
    }
    v1::JobEvent ev;
    if (reader_->Read(&ev)) {
      if (ev.sequence() <= last_sequence_) continue;  // replayed after a reconnect
      last_sequence_ = ev.sequence();
      backoff_.Reset();
      if (ev.has_state_change() && IsTerminal(ev.state_change().state())) done_ = true;
      *event = std::move(ev);
      return true;
    }
    grpc::Status s;
    {
      std::unique_lock<std::mutex> lock(mu_);
      s = reader_->Finish();
      reader_.reset();
      context_.reset();
      if (cancelled_) {
        status_ = absl::CancelledError("watch cancelled");
        return false;
      }
    }
    if (s.ok()) {
      // The stream ended without the terminal event (e.g. the server is shutting down).
      auto job = client_->GetJob(job_id_);
      if (!job.ok()) {
        status_ = job.status();
        return false;
      }
      if (IsTerminal(job->state()) && job->last_sequence() <= last_sequence_) {
        done_ = true;
        return false;
      }
    } else if (s.error_code() != grpc::StatusCode::UNAVAILABLE) {
      status_ = FromGrpc(s);
      return false;
    }
    if (!backoff_.Wait()) {
      status_ = absl::UnavailableError(absl::StrCat(
          "lost the watch of job ", job_id_, " after sequence ", last_sequence_,
          " and could not reconnect within ", client_->options_.retry_seconds, " s: ",
          s.error_message()));
      return false;
    }
  }
  return false;
}

std::unique_ptr<EventStream> Client::Watch(const std::string& job_id, int64_t after_sequence) {
  return std::unique_ptr<EventStream>(new EventStream(this, job_id, after_sequence));
}

absl::StatusOr<v1::Job> Client::Wait(const std::string& job_id, const EventCallback& on_event,
                                     int64_t after_sequence) {
  auto stream = Watch(job_id, after_sequence);
  v1::JobEvent ev;
  while (stream->Next(&ev)) {
    if (on_event && !on_event(ev)) break;
  }
  if (!stream->status().ok()) return stream->status();
  return GetJob(job_id);
}

// ---------------------------------------------------------------------------------------------
// Results

absl::StatusOr<FetchedMesh> Client::FetchResult(const std::string& job_id) {
  v1::FetchResultRequest req;
  req.set_job_id(job_id);
  req.set_encoding(v1::MESH_ENCODING_ARRAYS);
  req.set_chunk_bytes(int32_t(options_.chunk_bytes));
  FetchedMesh out;
  std::vector<double> coords;
  std::vector<int32_t> tv, triv;
  grpc::Status s = Retry([&] {
    out = FetchedMesh();
    coords.clear();
    tv.clear();
    triv.clear();
    grpc::ClientContext ctx;
    Prepare(ctx, std::max(options_.deadline_seconds, 600.0));
    auto reader = stub_->FetchResult(&ctx, req);
    v1::FetchResultResponse r;
    while (reader->Read(&r)) {
      if (r.has_header()) {
        out.header = r.header();
        coords.reserve(size_t(out.header.vertices()) * 3);
        tv.reserve(size_t(out.header.tets()) * 4);
        continue;
      }
      const auto& c = r.chunk();
      coords.insert(coords.end(), c.coordinates().begin(), c.coordinates().end());
      tv.insert(tv.end(), c.tet_vertices().begin(), c.tet_vertices().end());
      out.mesh.labels.insert(out.mesh.labels.end(), c.tet_labels().begin(), c.tet_labels().end());
      triv.insert(triv.end(), c.triangle_vertices().begin(), c.triangle_vertices().end());
      out.mesh.triangle_labels.insert(out.mesh.triangle_labels.end(),
                                      c.triangle_labels().begin(), c.triangle_labels().end());
    }
    return reader->Finish();
  });
  if (!s.ok()) return FromGrpc(s);
  if (coords.size() % 3 || tv.size() % 4 || triv.size() % 3 || tv.size() / 4 != out.mesh.labels.size()) {
    return absl::DataLossError(absl::StrCat("result of job ", job_id, ": inconsistent arrays (",
                                            coords.size(), " coordinates, ", tv.size(),
                                            " tet ids, ", out.mesh.labels.size(), " labels)"));
  }
  out.mesh.points.resize(coords.size() / 3);
  for (size_t i = 0; i < out.mesh.points.size(); ++i)
    out.mesh.points[i] = Vec3(coords[3 * i], coords[3 * i + 1], coords[3 * i + 2]);
  out.mesh.tets.resize(tv.size() / 4);
  for (size_t i = 0; i < out.mesh.tets.size(); ++i)
    out.mesh.tets[i] = {tv[4 * i], tv[4 * i + 1], tv[4 * i + 2], tv[4 * i + 3]};
  out.mesh.triangles.resize(triv.size() / 3);
  for (size_t i = 0; i < out.mesh.triangles.size(); ++i)
    out.mesh.triangles[i] = {triv[3 * i], triv[3 * i + 1], triv[3 * i + 2]};
  return out;
}

absl::StatusOr<std::string> Client::FetchResultBytes(const std::string& job_id,
                                                     const std::string& format, bool binary,
                                                     bool gzip, v1::ResultHeader* header) {
  v1::FetchResultRequest req;
  req.set_job_id(job_id);
  req.set_encoding(v1::MESH_ENCODING_FILE);
  req.set_format(format);
  req.set_binary(binary);
  req.set_gzip(gzip);
  req.set_chunk_bytes(int32_t(options_.chunk_bytes));
  std::string data;
  v1::ResultHeader h;
  grpc::Status s = Retry([&] {
    data.clear();
    grpc::ClientContext ctx;
    Prepare(ctx, std::max(options_.deadline_seconds, 600.0));
    auto reader = stub_->FetchResult(&ctx, req);
    v1::FetchResultResponse r;
    while (reader->Read(&r)) {
      if (r.has_header()) {
        h = r.header();
        data.reserve(size_t(std::max<int64_t>(0, h.total_bytes())));
      } else {
        data += r.chunk().file_data();
      }
    }
    return reader->Finish();
  });
  if (!s.ok()) return FromGrpc(s);
  if (h.total_bytes() > 0 && size_t(h.total_bytes()) != data.size()) {
    return absl::DataLossError(absl::StrCat("result of job ", job_id, ": got ", data.size(),
                                            " bytes, the header announced ", h.total_bytes()));
  }
  if (header) *header = std::move(h);
  return data;
}

}  // namespace tetflow::client
