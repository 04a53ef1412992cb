#include "server/tetflow_service.h"

#include <sys/random.h>
#include <zlib.h>

#include <cerrno>
#include <exception>
#include <map>
#include <mutex>
#include <optional>
#include <new>
#include <stdexcept>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/io/mesh_io.h"
#include "core/pipeline/options.h"
#include "server/job_access.h"
#include "server/field_limits.h"
#include "server/mesh_convert.h"

namespace tetflow::server {
namespace {

// 128 bits from the kernel's CSPRNG: ids can be neither predicted nor enumerated.
std::string NewJobId() {
  uint64_t r[2] = {0, 0};
  size_t got = 0;
  while (got < sizeof(r)) {
    const ssize_t n = ::getrandom(reinterpret_cast<char*>(r) + got, sizeof(r) - got, 0);
    if (n > 0) got += size_t(n);
    else if (errno != EINTR) throw std::runtime_error("getrandom failed");
  }
  return absl::StrFormat("j%016x%016x", r[0], r[1]);
}


// What identifies a submit: the stored input (CRC-32 and size) and the options, sorted.
std::string SubmitFingerprint(const std::string& input_blob,
                              const google::protobuf::Map<std::string, std::string>& options) {
  std::string o;
  for (const auto& [k, v] : std::map<std::string, std::string>(options.begin(), options.end()))
    absl::StrAppend(&o, k.size(), ":", k, "=", v.size(), ":", v, ";");
  const auto crc = [](const std::string& s) {
    uLong c = crc32(0L, Z_NULL, 0);
    for (size_t off = 0; off < s.size(); off += 1u << 30) {
      const uInt n = uInt(std::min<size_t>(s.size() - off, 1u << 30));
      c = crc32(c, reinterpret_cast<const Bytef*>(s.data() + off), n);
    }
    return c;
  };
  return absl::StrFormat("v1:%08x:%d:%08x", crc(input_blob), input_blob.size(), crc(o));
}

// Runs an RPC's body, turning an exception (out of memory on a hostile mesh, a bug) into a
// status for that call alone: the server keeps serving the others.
template <typename F>
grpc::Status Isolated(const char* rpc, F&& f) {
  try {
    return f();
  } catch (const std::bad_alloc&) {
    return grpc::Status(grpc::RESOURCE_EXHAUSTED,
                        absl::StrCat(rpc, ": the server ran out of memory for this request"));
  } catch (const std::exception& e) {
    return grpc::Status(grpc::INTERNAL, absl::StrCat(rpc, ": internal error: ", e.what()));
  }
}

}  // namespace

grpc::Status ToGrpc(const absl::Status& s) {
  if (s.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), std::string(s.message()));
}

absl::StatusOr<StoredJob> TetflowService::Visible(const std::string& owner,
                                                  const std::string& job_id) {
  return VisibleJob(*store_, owner, job_id);
}

grpc::Status TetflowService::SubmitJob(grpc::ServerContext* ctx,
                                       grpc::ServerReader<v1::SubmitJobRequest>* reader,
                                       v1::Job* response) {
  return Isolated("SubmitJob", [&] { return SubmitJobImpl(ctx, reader, response); });
}

grpc::Status TetflowService::SubmitJobImpl(grpc::ServerContext* ctx,
                                           grpc::ServerReader<v1::SubmitJobRequest>* reader,
                                           v1::Job* response) {
  auto owner = auth_->Authenticate(*ctx);
  if (!owner.ok()) return ToGrpc(owner.status());
  v1::SubmitJobRequest msg;
  if (!reader->Read(&msg)) return grpc::Status(grpc::INVALID_ARGUMENT, "empty submit stream: send a header first");
  if (!msg.has_header())
    return grpc::Status(grpc::INVALID_ARGUMENT, "the first SubmitJobRequest must carry the header");
  const v1::SubmitHeader header = msg.header();
  if (absl::Status s = CheckSubmitHeader(header); !s.ok()) return ToGrpc(s);

  // Options first: cheap to check, and nothing is read when they are wrong.
  ImproveOptions opts;
  for (const auto& [name, value] : header.options())
    if (absl::Status s = SetOption(opts, name, value); !s.ok())
      return grpc::Status(grpc::INVALID_ARGUMENT, absl::StrCat("options: ", s.message()));
  if (header.encoding() != v1::MESH_ENCODING_UNSPECIFIED && header.encoding() != v1::MESH_ENCODING_ARRAYS &&
      header.encoding() != v1::MESH_ENCODING_FILE)
    return grpc::Status(grpc::INVALID_ARGUMENT, absl::StrCat("header.encoding: unknown value ", header.encoding()));

  // A retry names a job that exists already: it is answered with that job once the mesh is
  // known to be the same (no queue or size check then); other options are refused at once.
  std::optional<StoredJob> retry;
  if (!header.request_id().empty()) {
    auto existing = store_->FindByRequestId(*owner, header.request_id());
    if (existing.ok()) {
      if (std::map<std::string, std::string>(existing->job.options().begin(), existing->job.options().end()) !=
          std::map<std::string, std::string>(header.options().begin(), header.options().end()))
        return grpc::Status(grpc::ALREADY_EXISTS,
                            absl::StrCat("request_id '", header.request_id(), "' was already used for job ",
                                         existing->job.job_id(), " with other options; use a new request_id"));
      retry = *std::move(existing);
    } else if (!absl::IsNotFound(existing.status())) {
      return ToGrpc(existing.status());
    }
  }
  if (!retry) {
    if (absl::Status s = jobs_->CheckAccepting(); !s.ok()) return ToGrpc(s);
    // Before the upload is read: a tenant over quota costs nothing more.
    if (absl::Status s = jobs_->CheckQuota(*owner, std::max<int64_t>(0, header.expected_bytes())); !s.ok())
      return ToGrpc(s);
  }
  if (header.expected_bytes() > limits_.max_input_bytes)
    return grpc::Status(grpc::RESOURCE_EXHAUSTED,
                        absl::StrCat("mesh of ", header.expected_bytes(), " bytes is over the server's limit of ",
                                     limits_.max_input_bytes, " bytes"));

  MeshAssembler assembler(limits_.max_input_bytes, limits_.max_decoded_bytes);
  int64_t index = 1;
  IdleGuard idle(&idle_, ctx, limits_.submit_idle);
  while (reader->Read(&msg)) {
    idle.Touch();
    if (!msg.has_chunk())
      return grpc::Status(grpc::INVALID_ARGUMENT,
                          absl::StrCat("message ", index, " of the submit stream: only the first may carry a header"));
    if (absl::Status s = assembler.Add(msg.chunk()); !s.ok()) return ToGrpc(s);
    ++index;
    if (index > limits_.submit_free_messages + assembler.bytes() / 256)
      return grpc::Status(grpc::RESOURCE_EXHAUSTED,
                          absl::StrCat("submit stream: ", index, " messages for ", assembler.bytes(),
                                       " bytes; send chunks of at least 256 bytes (at most ",
                                       limits_.submit_free_messages, " smaller ones)"));
  }
  if (idle.Release())
    return grpc::Status(grpc::DEADLINE_EXCEEDED,
                        absl::StrCat("submit stream: no message for ", absl::FormatDuration(limits_.submit_idle),
                                     " (the server's submit idle limit); the submit was cancelled"));
  if (ctx->IsCancelled()) return grpc::Status(grpc::CANCELLED, "client cancelled the submit");
  std::string format;
  // A client that goes away (or whose deadline passes) while its mesh is checked stops the check.
  auto mesh = assembler.Finish(header, &format, [ctx] { return ctx->IsCancelled(); });
  if (!mesh.ok()) return ToGrpc(mesh.status());

  StoredJob job;
  job.owner = *owner;
  job.job.set_job_id(NewJobId());
  job.job.set_request_id(header.request_id());
  job.job.set_name(header.name());
  *job.job.mutable_options() = header.options();
  job.job.set_input_vertices(int64_t(mesh->points.size()));
  job.job.set_input_tets(int64_t(mesh->tets.size()));
  job.job.set_input_format(format);
  int64_t input_bytes = 0;
  {
    const std::string blob = EncodeMesh(*mesh);
    *mesh = SegmentedMesh();
    job.fingerprint = SubmitFingerprint(blob, header.options());
    if (retry) {
      if (!retry->fingerprint.empty() && retry->fingerprint != job.fingerprint)
        return grpc::Status(grpc::ALREADY_EXISTS,
                            absl::StrCat("request_id '", header.request_id(), "' was already used for job ",
                                         retry->job.job_id(), " with another mesh; use a new request_id"));
      *response = retry->job;
      return grpc::Status::OK;
    }
    if (absl::Status s = store_->PutBlob(job.job.job_id(), "input", blob); !s.ok()) return ToGrpc(s);
    input_bytes = int64_t(blob.size());
  }
  bool created = false;
  auto stored = jobs_->Submit(job, &created, input_bytes);
  if (!stored.ok() || !created) store_->DeleteJob(job.job.job_id()).IgnoreError();  // the orphan input
  if (!stored.ok()) return ToGrpc(stored.status());
  *response = stored->job;
  return grpc::Status::OK;
}

grpc::Status TetflowService::GetJob(grpc::ServerContext* ctx, const v1::GetJobRequest* req,
                                    v1::Job* resp) {
  auto owner = auth_->Authenticate(*ctx);
  if (!owner.ok()) return ToGrpc(owner.status());
  auto j = Visible(*owner, req->job_id());
  if (!j.ok()) return ToGrpc(j.status());
  *resp = j->job;
  return grpc::Status::OK;
}

grpc::Status TetflowService::ListJobs(grpc::ServerContext* ctx, const v1::ListJobsRequest* req,
                                      v1::ListJobsResponse* resp) {
  auto owner = auth_->Authenticate(*ctx);
  if (!owner.ok()) return ToGrpc(owner.status());
  if (req->page_size() < 0) return grpc::Status(grpc::INVALID_ARGUMENT, "page_size is negative");
  const int size = req->page_size() == 0 ? 50 : std::min(req->page_size(), 1000);
  std::vector<v1::JobState> states;
  for (int s : req->states()) {
    if (!v1::JobState_IsValid(s) || s == v1::JOB_STATE_UNSPECIFIED)
      return grpc::Status(grpc::INVALID_ARGUMENT, absl::StrCat("states: bad value ", s));
    states.push_back(v1::JobState(s));
  }
  auto page = store_->ListJobs(*owner, states, req->page_token(), size);
  if (!page.ok()) return ToGrpc(page.status());
  for (StoredJob& j : page->jobs) *resp->add_jobs() = std::move(j.job);
  resp->set_next_page_token(page->next_page_token);
  return grpc::Status::OK;
}

grpc::Status TetflowService::WatchJob(grpc::ServerContext* ctx, const v1::WatchJobRequest* req,
                                      grpc::ServerWriter<v1::JobEvent>* writer) {
  auto owner = auth_->Authenticate(*ctx);
  if (!owner.ok()) return ToGrpc(owner.status());
  auto j = Visible(*owner, req->job_id());
  if (!j.ok()) return ToGrpc(j.status());
  if (req->after_sequence() < 0) return grpc::Status(grpc::INVALID_ARGUMENT, "after_sequence is negative");
  return ToGrpc(FollowJobEvents(
      *jobs_, req->job_id(), req->after_sequence(), [&](const v1::JobEvent& e) { return writer->Write(e); },
      [&]() -> absl::Status {
        if (ctx->IsCancelled()) return absl::CancelledError("watcher went away");
        if (closing_) return absl::UnavailableError("server shutting down: watch again later");
        return absl::OkStatus();
      }));
}

grpc::Status TetflowService::CancelJob(grpc::ServerContext* ctx, const v1::CancelJobRequest* req,
                                       v1::Job* resp) {
  auto owner = auth_->Authenticate(*ctx);
  if (!owner.ok()) return ToGrpc(owner.status());
  auto j = Visible(*owner, req->job_id());
  if (!j.ok()) return ToGrpc(j.status());
  auto c = jobs_->Cancel(req->job_id());
  if (!c.ok()) return ToGrpc(c.status());
  *resp = c->job;
  return grpc::Status::OK;
}

grpc::Status TetflowService::FetchResult(grpc::ServerContext* ctx, const v1::FetchResultRequest* req,
                                         grpc::ServerWriter<v1::FetchResultResponse>* writer) {
  return Isolated("FetchResult", [&] { return FetchResultImpl(ctx, req, writer); });
}

grpc::Status TetflowService::FetchResultImpl(grpc::ServerContext* ctx,
                                             const v1::FetchResultRequest* req,
                                             grpc::ServerWriter<v1::FetchResultResponse>* writer) {
  auto owner = auth_->Authenticate(*ctx);
  if (!owner.ok()) return ToGrpc(owner.status());
  auto j = Visible(*owner, req->job_id());
  if (!j.ok()) return ToGrpc(j.status());
  if (j->job.state() != v1::SUCCEEDED)
    return grpc::Status(grpc::FAILED_PRECONDITION,
                        absl::StrCat("job '", req->job_id(), "' is ", v1::JobState_Name(j->job.state()),
                                     ": a result exists once it SUCCEEDED"));
  if (req->chunk_bytes() < 0) return grpc::Status(grpc::INVALID_ARGUMENT, "chunk_bytes is negative");
  const size_t chunk = req->chunk_bytes() == 0 ? (1u << 20) : std::min(req->chunk_bytes(), 3 << 20);
  MeshFormat format = MeshFormat::kMedit;
  const bool file = req->encoding() == v1::MESH_ENCODING_FILE;
  if (file && !req->format().empty()) {
    auto f = ParseFormatName(req->format());
    if (!f.ok()) return grpc::Status(grpc::INVALID_ARGUMENT, absl::StrCat("format: ", f.status().message()));
    if (*f == MeshFormat::kTetgen)
      return grpc::Status(grpc::INVALID_ARGUMENT, "format: tetgen (two files) cannot be fetched as one file");
    format = *f;
  }
  // At most two copies of the result at a time: the stored blob is freed once decoded, the
  // mesh once written as a file; chunks are cut from the bytes one at a time.
  auto blob = store_->GetBlob(req->job_id(), "result");
  if (!blob.ok()) return ToGrpc(blob.status());
  auto mesh = DecodeMesh(*blob);
  std::string().swap(*blob);
  if (!mesh.ok()) return ToGrpc(mesh.status());

  v1::FetchResultResponse first;
  v1::ResultHeader* h = first.mutable_header();
  *h->mutable_job() = j->job;
  *h->mutable_final_stats() = j->job.final_stats();
  h->set_vertices(int64_t(mesh->points.size()));
  h->set_tets(int64_t(mesh->tets.size()));
  h->set_triangles(int64_t(mesh->triangles.size()));
  h->set_encoding(file ? v1::MESH_ENCODING_FILE : v1::MESH_ENCODING_ARRAYS);
  std::string bytes;
  if (file) {
    WriteOptions wo;
    wo.format = format;
    wo.binary = req->binary();
    wo.gzip = req->gzip();
    auto b = WriteMeshToBytes(*mesh, format, wo);
    if (!b.ok()) return ToGrpc(b.status());
    bytes = *std::move(b);
    *mesh = SegmentedMesh();
    h->set_format(FormatName(format));
    h->set_total_bytes(int64_t(bytes.size()));
  }
  // A client that takes no message for the idle limit is cancelled, so that it does not hold
  // the result's bytes and a server thread until its own deadline (maybe none).
  IdleGuard idle(&idle_, ctx, limits_.submit_idle);
  auto write = [&](const v1::FetchResultResponse& r) {
    if (!writer->Write(r)) return false;
    idle.Touch();
    return true;
  };
  auto gone = [&] {
    if (idle.Release())
      return grpc::Status(grpc::DEADLINE_EXCEEDED,
                          absl::StrCat("fetch stream: the client took no message for ",
                                       absl::FormatDuration(limits_.submit_idle),
                                       " (the server's stream idle limit); the fetch was cancelled"));
    return grpc::Status(grpc::CANCELLED, "client went away");
  };
  if (!write(first)) return gone();
  if (file) {
    for (size_t off = 0; off < bytes.size(); off += chunk) {
      v1::FetchResultResponse r;
      r.mutable_chunk()->set_file_data(bytes.data() + off, std::min(chunk, bytes.size() - off));
      if (!write(r)) return gone();
    }
    return grpc::Status::OK;
  }
  v1::FetchResultResponse r;
  const bool ok = ForEachArrayChunk(*mesh, chunk, [&](const v1::MeshChunk& c) {
    *r.mutable_chunk() = c;
    return write(r);
  });
  return ok ? grpc::Status::OK : gone();
}

grpc::Status TetflowService::DeleteJob(grpc::ServerContext* ctx, const v1::DeleteJobRequest* req,
                                       v1::DeleteJobResponse*) {
  auto owner = auth_->Authenticate(*ctx);
  if (!owner.ok()) return ToGrpc(owner.status());
  auto j = Visible(*owner, req->job_id());
  if (!j.ok()) return ToGrpc(j.status());
  return ToGrpc(jobs_->Delete(req->job_id()));
}

grpc::Status TetflowService::DescribeOptions(grpc::ServerContext* ctx, const v1::DescribeOptionsRequest*,
                                             v1::DescribeOptionsResponse* resp) {
  auto owner = auth_->Authenticate(*ctx);
  if (!owner.ok()) return ToGrpc(owner.status());
  for (const OptionInfo& i : OptionTable()) {
    v1::OptionDescription* d = resp->add_options();
    d->set_name(i.name);
    switch (i.type) {
      case OptionInfo::Type::kBool: d->set_type(v1::OptionDescription::BOOL); break;
      case OptionInfo::Type::kInt: d->set_type(v1::OptionDescription::INT); break;
      case OptionInfo::Type::kDouble: d->set_type(v1::OptionDescription::DOUBLE); break;
      case OptionInfo::Type::kChoice: d->set_type(v1::OptionDescription::CHOICE); break;
    }
    d->set_default_value(i.default_value);
    if (i.type == OptionInfo::Type::kInt || i.type == OptionInfo::Type::kDouble) {
      d->set_min(i.min);
      d->set_max(i.max);
    }
    for (const std::string& c : i.choices) d->add_choices(c);
    d->set_doc(i.doc);
  }
  return grpc::Status::OK;
}

grpc::Status TetflowService::GetServerInfo(grpc::ServerContext* ctx, const v1::GetServerInfoRequest*,
                                           v1::ServerInfo* resp) {
  auto owner = auth_->Authenticate(*ctx);
  if (!owner.ok()) return ToGrpc(owner.status());
  *resp = Info();
  return grpc::Status::OK;
}

v1::ServerInfo TetflowService::Info() const {
  v1::ServerInfo info;
  info.set_version(limits_.version);
  for (const std::string& f : SupportedFormats()) info.add_formats(f);
  info.set_max_input_bytes(limits_.max_input_bytes);
  info.set_max_queued_jobs(jobs_->options().max_queued);
  info.set_max_running_jobs(jobs_->options().max_running);
  info.set_job_time_limit_seconds(jobs_->options().time_limit_seconds);
  info.set_auth_required(auth_->enabled());
  return info;
}

}  // namespace tetflow::server
