// The job manager: a bounded queue, a fixed number of worker threads (the concurrent jobs),
// per-job time limit and cancellation, and the event log of every job. Independent of gRPC:
// the service threads call it; the workers call the runner (production: the engine).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "server/job_store.h"
#include "tetflow/v1/tetflow.pb.h"

namespace tetflow::server {

using StepSink = std::function<void(const v1::StepEvent&)>;
using CancelledFn = std::function<bool()>;
// Runs one job: reads its input, improves it, and returns the result blob in *result. May fill
// job.initial_stats / job.final_stats. Must poll `cancelled` at least once a second and return
// absl::CancelledError soon after it turns true.
using JobRunner = std::function<absl::Status(v1::Job& job, const StepSink& on_step,
                                             const CancelledFn& cancelled, std::string* result)>;

struct JobManagerOptions {
  int max_running = 1;           // jobs run at the same time (worker threads)
  int max_queued = 64;           // QUEUED jobs accepted before RESOURCE_EXHAUSTED
  double time_limit_seconds = 0; // per run; 0 = none; over it the job FAILS (DEADLINE_EXCEEDED)
  // At Start(), jobs found RUNNING (the previous process died) are re-queued; when false they
  // are marked FAILED with reason "interrupted".
  bool requeue_interrupted = true;
  // A job found RUNNING at Start() that has already started this many times (each start
  // counts, the crashed ones included) is FAILED instead of re-queued, so that a job that
  // takes the process down cannot crash-loop the service.
  int max_attempts = 3;
  // Terminal jobs whose end is older than this are deleted with their events and meshes
  // (zero: kept until deleted).
  absl::Duration retain = absl::ZeroDuration();
  // Keep a job's input once it is terminal (by default it is dropped: only the result is
  // fetched then, and the input may be gigabytes).
  bool keep_inputs = false;
  // Per tenant (0 = no limit): stored jobs (any state), QUEUED + RUNNING jobs, bytes of
  // stored meshes. Over one: RESOURCE_EXHAUSTED naming it.
  int64_t tenant_max_jobs = 0;
  int64_t tenant_max_active = 0;
  int64_t tenant_max_bytes = 0;
  bool log = true;               // one stderr line per transition
  // A shared store (JobStore::shared(): several servers on one database). The queue is then
  // the store's: an idle worker claims the oldest QUEUED job under a lease that this server
  // renews while it runs; a RUNNING job whose lease expired (its server died) is re-queued by
  // any server as a new attempt (max_attempts and requeue_interrupted apply as at a restart).
  std::string server_id;                       // names this server's leases; "" = host:pid:random
  absl::Duration lease = absl::Seconds(10);    // how long a silent server keeps its jobs
  absl::Duration claim_poll = absl::Milliseconds(250);  // an idle worker looks for work this often
  // Watchers of a job that another server runs are woken by the store's change notifications;
  // in case one is lost (its connection dropped), the job is also read from the store this often.
  absl::Duration watch_poll = absl::Seconds(2);
};

bool IsTerminal(v1::JobState s);

class JobManager {
 public:
  JobManager(JobStore* store, JobRunner runner, JobManagerOptions options);
  ~JobManager();  // Shutdown(0) when still running
  JobManager(const JobManager&) = delete;
  JobManager& operator=(const JobManager&) = delete;

  // Recovers unfinished jobs from the store and starts the workers.
  absl::Status Start();

  // RESOURCE_EXHAUSTED when the queue is full, UNAVAILABLE when shutting down.
  absl::Status CheckAccepting() const;
  // The tenant's quotas, counting `incoming_bytes` more stored and one more job.
  absl::Status CheckQuota(const std::string& owner, int64_t incoming_bytes) const;
  // `job` has job_id, request_id, options, input fields set and its input blob stored.
  // Stores it as QUEUED and queues it. With a request_id already used by this owner, returns
  // the existing job and *created = false, or ALREADY_EXISTS when both have a fingerprint and
  // they differ (another mesh or other options).
  // `input_bytes`: the size of its stored input, for the tenant's byte quota.
  absl::StatusOr<StoredJob> Submit(StoredJob job, bool* created, int64_t input_bytes = 0);
  // Cancels a queued job at once, a running one through the runner's cancellation check
  // (the returned record is then still RUNNING). A terminal job is returned unchanged.
  absl::StatusOr<StoredJob> Cancel(const std::string& job_id);
  // Cancels when needed and removes the job and its data.
  absl::Status Delete(const std::string& job_id);
  // Blocks until the job has an event with sequence > after_sequence or `deadline` passes. Returns
  // true when there may be new events: also (after at most 100 ms) for a job that is already
  // terminal or deleted, which a caller that read it from the store as running must read again.
  bool WaitForEvent(const std::string& job_id, int64_t after_sequence, absl::Time deadline);

  // Stops accepting and starting jobs; lets running jobs finish for up to `grace`, then
  // interrupts them: they are stored QUEUED again (re-run at the next start). Joins workers.
  void Shutdown(absl::Duration grace);
  bool stopping() const { return stopping_.load(); }

  // Called after every event is stored (state changes and steps), with the manager's lock held:
  // keep it short and do not call back into the manager. Set before Start().
  using EventObserver = std::function<void(const v1::Job& job, const v1::JobEvent& event)>;
  void SetEventObserver(EventObserver observer) { observer_ = std::move(observer); }

  int queued() const;
  int running() const;
  JobStore* store() const { return store_; }
  const JobManagerOptions& options() const { return options_; }

 private:
  // kLost: another server took the job over (its lease expired) or deleted it; the outcome
  // of this run is dropped.
  enum class Stop : int { kNone = 0, kCancel, kDelete, kTimeLimit, kShutdown, kLost };
  struct Running {
    StoredJob job;
    std::atomic<int> stop{0};
    absl::Time deadline = absl::InfiniteFuture();
  };

  void Worker();
  // Shared store: claims jobs from the store instead of the in-memory queue.
  void SharedWorker();
  // Shared store: renews this server's leases (and sees cancel requests and take-overs) and
  // re-queues jobs of servers whose leases expired.
  void LeaseKeeper();
  void RenewOnce();
  void RequeueExpiredOnce();
  // A job found RUNNING that nobody runs (the process died): re-queued, or FAILED by policy.
  absl::Status RecoverInterruptedLocked(StoredJob& j, const std::string& requeue_reason);
  // Shared store: whether the store shows news for a watcher (or the deadline passed: false).
  bool PollStoreForEvent(const std::string& job_id, int64_t after_sequence, absl::Time deadline);
  // Shared store: a change any server stored (the store's notification thread).
  void OnStoreChange(const StoreChange& change);
  // Deletes terminal jobs older than options_.retain, every little while, until shutdown.
  void Janitor();
  void ExpireOnce();
  void RunOne(const std::string& job_id);
  // Appends a state-change (or step) event and stores `job` with it; updates the in-memory
  // sequence map and wakes watchers. Called with mu_ held.
  // `publish` (shared store): the staged blob that becomes the job's result with this event.
  absl::Status AppendLocked(StoredJob& job, v1::JobEvent event, const std::string* publish = nullptr);
  absl::Status TransitionLocked(StoredJob& job, v1::JobState to, const std::string& reason,
                                absl::Status error, const std::string* publish = nullptr);
  void Log(const v1::Job& job, v1::JobState from, const std::string& what) const;

  JobStore* const store_;
  const JobRunner runner_;
  const JobManagerOptions options_;
  EventObserver observer_;

  mutable std::mutex mu_;
  std::condition_variable work_cv_;   // queue or stopping changed
  std::condition_variable event_cv_;  // an event was appended / a job ended
  std::condition_variable idle_cv_;   // a running job finished
  std::deque<std::string> queue_;
  std::map<std::string, std::shared_ptr<Running>> running_;
  std::map<std::string, int64_t> last_seq_;  // non-terminal jobs: latest event sequence
  std::vector<std::thread> workers_;
  std::thread janitor_;
  const bool shared_;       // store_->shared()
  std::string server_id_;   // shared store: the lease owner name
  std::thread keeper_;      // shared store: LeaseKeeper
  // Shared store: the latest change notified per job, kept while the job is watched here and
  // for a few seconds after a notification (it covers a change stored between a watcher's
  // read of the store and its wait).
  struct Remote {
    int watchers = 0;
    int64_t sequence = 0;      // the latest event notified (StoreChange::kDeleted: deleted)
    absl::Time noticed;        // of that notification
    absl::Time last_read;      // the last safety-net read of the store for its watchers
  };
  std::map<std::string, Remote> remote_;
  uint64_t missed_changes_ = 0;  // bumped when notifications may have been lost
  absl::Time next_prune_;
  std::unique_ptr<ChangeSubscription> changes_;
  std::condition_variable keeper_cv_;
  std::atomic<bool> keeper_done_{false};  // the workers are joined: the keeper may end
  std::condition_variable janitor_cv_;
  std::atomic<bool> stopping_{false};
  bool started_ = false;
  bool joined_ = false;
};

}  // namespace tetflow::server
