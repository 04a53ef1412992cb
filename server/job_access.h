// What a tenant may read of the jobs, shared by the gRPC service and the HTTP side so that both
// answer the same: its job (NOT_FOUND for another tenant's), its events followed live, its
// result as a file.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/job_manager.h"
#include "server/job_store.h"
#include "tetflow/v1/tetflow.pb.h"

namespace tetflow::server {

// The owner's job, or NOT_FOUND (also for another tenant's job); INVALID_ARGUMENT for an empty id.
absl::StatusOr<StoredJob> VisibleJob(JobStore& store, const std::string& owner, const std::string& job_id);

// Delivers the job's events with sequence > after_sequence in order: the stored ones, then live
// ones as they are appended, up to and including the event that makes the job terminal (then
// OK). `deliver` returning false ends with CANCELLED ("watcher went away"). While waiting,
// `poll` is called every 250 ms; a non-OK status from it ends the follow with that status.
// NOT_FOUND when the job is deleted meanwhile.
absl::Status FollowJobEvents(JobManager& jobs, const std::string& job_id, int64_t after_sequence,
                             const std::function<bool(const v1::JobEvent&)>& deliver,
                             const std::function<absl::Status()>& poll);

struct ResultFile {
  std::string bytes;
  std::string format;  // FormatName(): "mesh", "msh", ...
  int64_t vertices = 0, tets = 0, triangles = 0;
};
// The result of a SUCCEEDED job as one file (FAILED_PRECONDITION otherwise). `format` is a
// format name ("" = "mesh"); tetgen (two files) is INVALID_ARGUMENT.
absl::StatusOr<ResultFile> ReadResultFile(JobStore& store, const StoredJob& job, const std::string& format,
                                          bool binary, bool gzip);

}  // namespace tetflow::server
