// The durable record of jobs: their metadata, their event logs and their meshes. Behind an
// interface so that a store shared by several servers can replace the embedded one later.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "tetflow/v1/tetflow.pb.h"

namespace tetflow::server {

// A job as stored: the public record plus what clients never see.
struct StoredJob {
  v1::Job job;
  std::string owner;  // tenant that submitted it ("" when auth is off)
  // What was submitted (the stored input and the options), so that a request_id reused for
  // another mesh or other options is refused rather than answered with the old job.
  std::string fingerprint;
};

// What one tenant holds in the store (for quotas).
struct TenantUsage {
  int64_t jobs = 0;    // stored jobs, any state
  int64_t active = 0;  // QUEUED or RUNNING
  int64_t bytes = 0;   // bytes of their stored meshes (inputs and results)
};

// A job this server holds the lease of, as the store sees it now.
struct HeldLease {
  std::string job_id;
  bool cancel_requested = false;  // another server was asked to cancel it
};

// Held while a bound (a tenant's quota, the queue's length) is checked and a job stored (see
// JobStore::LockTenant and LockQueue); released when destroyed.
class StoreLock {
 public:
  virtual ~StoreLock() = default;
};

// A change to one job in a shared store, as any server stored it: event `sequence` (and the
// job's state with it), or kDeleted when the job was removed. job_id "" means that changes may
// have been missed (the store's listening connection was lost and is back): look again.
struct StoreChange {
  static constexpr int64_t kDeleted = std::numeric_limits<int64_t>::max();
  std::string job_id;
  int64_t sequence = 0;
  v1::JobState state = v1::JOB_STATE_UNSPECIFIED;
};
using StoreChangeFn = std::function<void(const StoreChange&)>;
// Delivers changes until destroyed (the destructor waits for a call in progress to return).
class ChangeSubscription {
 public:
  virtual ~ChangeSubscription() = default;
};

struct JobPage {
  std::vector<StoredJob> jobs;
  std::string next_page_token;  // empty on the last page
};

class JobStore {
 public:
  virtual ~JobStore() = default;

  // Inserts a new job. If `job.request_id` is non-empty and (owner, request_id) already exists,
  // nothing is written and the existing job is returned with *created = false.
  virtual absl::StatusOr<StoredJob> CreateJob(const StoredJob& job, bool* created) = 0;
  virtual absl::StatusOr<StoredJob> GetJob(const std::string& job_id) = 0;
  // The job this owner submitted with `request_id`, or NotFound.
  virtual absl::StatusOr<StoredJob> FindByRequestId(const std::string& owner,
                                                    const std::string& request_id) = 0;
  // Replaces the job's record (matched by job_id).
  virtual absl::Status UpdateJob(const StoredJob& job) = 0;
  // Appends `event` (its sequence must be job.last_sequence + 1) and, in the same transaction,
  // writes `job` when given. Atomic: either both are stored or neither. A shared store answers
  // ABORTED when that sequence is already stored (another server wrote the job since it was
  // read: the caller's copy is stale) and NOT_FOUND when the job was deleted.
  virtual absl::Status AppendEvent(const v1::JobEvent& event, const StoredJob* job) = 0;
  // AppendEvent(event, &job) and, in the same transaction, makes the blob `staged` (stored
  // before with PutBlob) the job's blob `name`, replacing the one there. Fenced like
  // AppendEvent: a writer whose copy is stale (another server took the job over and stored
  // that sequence) gets ABORTED and changes nothing, so a server that stalled past its lease
  // cannot overwrite the result of the attempt that took over. Shared stores only (the
  // embedded store's one server writes its result, then its outcome).
  virtual absl::Status AppendEventAndPublish(const v1::JobEvent& /*event*/, const StoredJob& /*job*/,
                                             const std::string& /*staged*/, const std::string& /*name*/) {
    return absl::UnimplementedError("this job store has no shared queue");
  }
  // Events of a job with sequence > after_sequence, ascending, at most `limit`.
  virtual absl::StatusOr<std::vector<v1::JobEvent>> ReadEvents(const std::string& job_id,
                                                                int64_t after_sequence,
                                                                int limit) = 0;
  // Jobs of `owner` (all owners when owner is nullopt), in submission order, filtered by state
  // (empty = all).
  virtual absl::StatusOr<JobPage> ListJobs(const std::optional<std::string>& owner,
                                           const std::vector<v1::JobState>& states,
                                           const std::string& page_token, int page_size) = 0;
  // Removes the job, its events and its blobs.
  virtual absl::Status DeleteJob(const std::string& job_id) = 0;

  // Blobs (meshes) by job and name ("input", "result"). Written atomically (temporary file,
  // fsync, rename): a reader never sees half a blob.
  virtual absl::Status PutBlob(const std::string& job_id, const std::string& name,
                               const std::string& data) = 0;
  virtual absl::StatusOr<std::string> GetBlob(const std::string& job_id,
                                              const std::string& name) = 0;
  // The blob in pieces, in order, each handed to `sink` (whose error stops the read and is
  // returned): a store that holds meshes in chunks needs no copy of the whole mesh for it.
  virtual absl::Status ReadBlob(const std::string& job_id, const std::string& name,
                                const std::function<absl::Status(absl::string_view)>& sink) {
    auto b = GetBlob(job_id, name);
    if (!b.ok()) return b.status();
    return sink(*b);
  }
  // Removes one blob; OK when it did not exist.
  virtual absl::Status DeleteBlob(const std::string& job_id, const std::string& name) = 0;
  virtual absl::StatusOr<TenantUsage> Usage(const std::string& owner) = 0;
  // Removes blobs of jobs that have no record (left by a crash between storing a submitted
  // input and its job row). Call only while no submit is in flight (at start). Returns how many
  // jobs' blobs were removed.
  virtual absl::StatusOr<int> RemoveUnreferencedBlobs() = 0;

  // The shared queue, for stores that several servers use at once (PostgreSQL). The embedded
  // store is not shared: its one server keeps the queue in memory and never calls these.
  // In a shared store a job is run by whoever holds its lease; the lease's clock is the
  // store's, so servers' clocks need not agree.
  virtual bool shared() const { return false; }
  // Claims the oldest QUEUED job whose lease is free or expired for `server_id` until now +
  // `lease`; "" when there is none. The job stays QUEUED until its claimer stores RUNNING.
  virtual absl::StatusOr<std::string> ClaimNext(const std::string& /*server_id*/, absl::Duration /*lease*/) {
    return absl::UnimplementedError("this job store has no shared queue");
  }
  // Extends every lease `server_id` still holds to now + `lease` and returns those jobs; a
  // running job missing from the answer was taken over or deleted by another server.
  virtual absl::StatusOr<std::vector<HeldLease>> RenewLeases(const std::string& /*server_id*/,
                                                             absl::Duration /*lease*/) {
    return absl::UnimplementedError("this job store has no shared queue");
  }
  // Ends `server_id`'s lease of `job_id` now (a run it dropped), so that the job is re-queued.
  virtual absl::Status ReleaseLease(const std::string& /*job_id*/, const std::string& /*server_id*/) {
    return absl::UnimplementedError("this job store has no shared queue");
  }
  // RUNNING jobs whose lease has expired (their server died or hung).
  virtual absl::StatusOr<std::vector<std::string>> ExpiredLeases() {
    return absl::UnimplementedError("this job store has no shared queue");
  }
  // Asks the server running `job_id` to cancel it (seen at its next lease renewal).
  virtual absl::Status RequestCancel(const std::string& /*job_id*/) {
    return absl::UnimplementedError("this job store has no shared queue");
  }
  // Serialises one tenant's quota check and job insert across servers, until the returned
  // lock is destroyed. The embedded store has one server, whose own lock suffices: null.
  virtual absl::StatusOr<std::unique_ptr<StoreLock>> LockTenant(const std::string& /*owner*/) {
    return std::unique_ptr<StoreLock>();
  }
  // Serialises the queue-length check and the job insert of all servers' submits (taken before
  // a tenant's lock). Null for the embedded store, as LockTenant.
  virtual absl::StatusOr<std::unique_ptr<StoreLock>> LockQueue() { return std::unique_ptr<StoreLock>(); }
  // Calls `fn`, on a thread of the store's, for every event stored and every job deleted by any
  // server, so that watchers of jobs run elsewhere are woken instead of polling. Null when the
  // store cannot (the embedded one: its one server sees its own writes).
  virtual std::unique_ptr<ChangeSubscription> SubscribeChanges(StoreChangeFn /*fn*/) { return nullptr; }
  // QUEUED jobs of all servers (for the queue bound).
  virtual absl::StatusOr<int64_t> CountQueued() {
    return absl::UnimplementedError("this job store has no shared queue");
  }
};

}  // namespace tetflow::server
