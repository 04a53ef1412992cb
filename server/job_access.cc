#include "server/job_access.h"

#include "absl/strings/str_cat.h"
#include "core/io/mesh_io.h"
#include "server/mesh_convert.h"

namespace tetflow::server {
namespace {
constexpr int kReplayBatch = 256;
}  // namespace

absl::StatusOr<StoredJob> VisibleJob(JobStore& store, const std::string& owner, const std::string& job_id) {
  if (job_id.empty()) return absl::InvalidArgumentError("job_id is empty");
  auto j = store.GetJob(job_id);
  if (!j.ok() || j->owner != owner) {
    if (j.ok() || absl::IsNotFound(j.status()))
      return absl::NotFoundError(absl::StrCat("job '", job_id, "' not found"));
    return j.status();
  }
  return j;
}

absl::Status FollowJobEvents(JobManager& jobs, const std::string& job_id, int64_t after_sequence,
                             const std::function<bool(const v1::JobEvent&)>& deliver,
                             const std::function<absl::Status()>& poll) {
  JobStore& store = *jobs.store();
  int64_t after = after_sequence;
  for (;;) {
    auto events = store.ReadEvents(job_id, after, kReplayBatch);
    if (!events.ok()) return events.status();
    for (const v1::JobEvent& e : *events) {
      if (!deliver(e)) return absl::CancelledError("watcher went away");
      after = e.sequence();
      if (e.has_state_change() && IsTerminal(e.state_change().state())) return absl::OkStatus();
    }
    if (int(events->size()) == kReplayBatch) continue;
    // Nothing more stored: is the job still there, and already over?
    auto now = store.GetJob(job_id);
    if (!now.ok()) {
      if (absl::IsNotFound(now.status())) return absl::NotFoundError(absl::StrCat("job '", job_id, "' was deleted"));
      return now.status();
    }
    if (IsTerminal(now->job.state()) && now->job.last_sequence() <= after) return absl::OkStatus();
    if (now->job.last_sequence() > after) continue;
    // Woken by the job manager when an event is stored or the job ends or is deleted, also when
    // that happened since the read above (the data directory is locked: no other process writes
    // it); the timeout only runs `poll` (a watcher gone, a shutdown) and does not read the store.
    while (!jobs.WaitForEvent(job_id, after, absl::Now() + absl::Milliseconds(500))) {
      if (absl::Status s = poll(); !s.ok()) return s;
    }
  }
}

absl::StatusOr<ResultFile> ReadResultFile(JobStore& store, const StoredJob& job, const std::string& format,
                                          bool binary, bool gzip) {
  if (job.job.state() != v1::SUCCEEDED)
    return absl::FailedPreconditionError(absl::StrCat("job '", job.job.job_id(), "' is ",
                                                      v1::JobState_Name(job.job.state()),
                                                      ": a result exists once it SUCCEEDED"));
  MeshFormat f = MeshFormat::kMedit;
  if (!format.empty()) {
    auto parsed = ParseFormatName(format);
    if (!parsed.ok()) return absl::InvalidArgumentError(absl::StrCat("format: ", parsed.status().message()));
    if (*parsed == MeshFormat::kTetgen)
      return absl::InvalidArgumentError("format: tetgen (two files) cannot be fetched as one file");
    f = *parsed;
  }
  auto blob = store.GetBlob(job.job.job_id(), "result");
  if (!blob.ok()) return blob.status();
  auto mesh = DecodeMesh(*blob);
  std::string().swap(*blob);
  if (!mesh.ok()) return mesh.status();
  WriteOptions wo;
  wo.format = f;
  wo.binary = binary;
  wo.gzip = gzip;
  auto bytes = WriteMeshToBytes(*mesh, f, wo);
  if (!bytes.ok()) return bytes.status();
  ResultFile r;
  r.bytes = *std::move(bytes);
  r.format = FormatName(f);
  r.vertices = int64_t(mesh->points.size());
  r.tets = int64_t(mesh->tets.size());
  r.triangles = int64_t(mesh->triangles.size());
  return r;
}

}  // namespace tetflow::server
