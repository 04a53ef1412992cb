#include "server/job_manager.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <thread>
#include <exception>
#include <new>
#include <random>
#include <set>

#include <unistd.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/field_limits.h"

namespace tetflow::server {
namespace {

void SetNow(google::protobuf::Timestamp* ts) {
  const absl::Time now = absl::Now();
  const int64_t ns = absl::ToUnixNanos(now);
  ts->set_seconds(ns / 1000000000);
  ts->set_nanos(int32_t(ns % 1000000000));
}

double SecondsSince(const google::protobuf::Timestamp& ts) {
  if (ts.seconds() == 0 && ts.nanos() == 0) return 0;
  const absl::Time t = absl::FromUnixSeconds(ts.seconds()) + absl::Nanoseconds(ts.nanos());
  return absl::ToDoubleSeconds(absl::Now() - t);
}

void SetError(v1::Error* e, const absl::Status& s) {
  e->set_code(int32_t(s.code()));
  e->set_message(std::string(s.message()));
}

// Runs `f`, turning an exception into a status: one job's failure (out of memory, a bug)
// must not end the process that serves everyone else's.
template <typename F>
absl::Status Isolated(const char* what, F&& f) {
  try {
    return f();
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(
        absl::StrCat(what, " ran out of memory (std::bad_alloc); the server keeps serving"));
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat(what, " failed with an exception: ", e.what()));
  } catch (...) {
    return absl::InternalError(absl::StrCat(what, " failed with an unknown exception"));
  }
}

}  // namespace

// The job a request_id already names, when `again` submits the same thing.
absl::StatusOr<StoredJob> SameSubmit(const StoredJob& existing, const StoredJob& again) {
  if (!existing.fingerprint.empty() && !again.fingerprint.empty() &&
      existing.fingerprint != again.fingerprint)
    return absl::AlreadyExistsError(absl::StrCat(
        "request_id '", again.job.request_id(), "' was already used for job ",
        existing.job.job_id(), " with another mesh or other options; use a new request_id"));
  return existing;
}

bool IsTerminal(v1::JobState s) {
  return s == v1::SUCCEEDED || s == v1::FAILED || s == v1::CANCELLED;
}

JobManager::JobManager(JobStore* store, JobRunner runner, JobManagerOptions options)
    : store_(store), runner_(std::move(runner)), options_(options), shared_(store->shared()) {
  server_id_ = options_.server_id;
  if (server_id_.empty()) {
    char host[256] = {0};
    if (::gethostname(host, sizeof(host) - 1) != 0) host[0] = 0;
    server_id_ = absl::StrFormat("%s:%d:%08x", host, int(::getpid()), uint32_t(std::random_device()()));
  }
}

JobManager::~JobManager() { Shutdown(absl::ZeroDuration()); }

void JobManager::Log(const v1::Job& job, v1::JobState from, const std::string& what) const {
  if (!options_.log) return;
  std::fprintf(stderr, "tetflow-server: job %s %s -> %s%s%s\n", job.job_id().c_str(),
               from == v1::JOB_STATE_UNSPECIFIED ? "new" : v1::JobState_Name(from).c_str(), v1::JobState_Name(job.state()).c_str(),
               what.empty() ? "" : ": ", what.c_str());
}

absl::Status JobManager::AppendLocked(StoredJob& job, v1::JobEvent event, const std::string* publish) {
  const int64_t seq = job.job.last_sequence() + 1;
  event.set_job_id(job.job.job_id());
  event.set_sequence(seq);
  SetNow(event.mutable_time());
  v1::Job before = job.job;
  job.job.set_last_sequence(seq);
  absl::Status s = publish ? store_->AppendEventAndPublish(event, job, *publish, "result")
                            : store_->AppendEvent(event, &job);
  if (!s.ok()) {
    job.job = std::move(before);
    return s;
  }
  // A shared store's jobs are tracked here only while this server runs them: the others' events
  // reach watchers through the store (PollStoreForEvent).
  if (IsTerminal(job.job.state()) || (shared_ && job.job.state() != v1::RUNNING)) last_seq_.erase(job.job.job_id());
  else last_seq_[job.job.job_id()] = seq;
  if (observer_) observer_(job.job, event);
  event_cv_.notify_all();
  return absl::OkStatus();
}

absl::Status JobManager::TransitionLocked(StoredJob& job, v1::JobState to, const std::string& reason,
                                          absl::Status error, const std::string* publish) {
  const v1::JobState from = job.job.state();
  const double ran = from == v1::RUNNING ? SecondsSince(job.job.start_time()) : 0;
  job.job.set_state(to);
  v1::JobEvent ev;
  v1::StateChange* sc = ev.mutable_state_change();
  sc->set_state(to);
  sc->set_reason(reason);
  if (!error.ok()) {
    SetError(sc->mutable_error(), error);
    SetError(job.job.mutable_error(), error);
  }
  if (to == v1::RUNNING) {
    SetNow(job.job.mutable_start_time());
    job.job.set_attempts(job.job.attempts() + 1);
  }
  if (to == v1::QUEUED) {
    job.job.clear_start_time();
    job.job.clear_current_step();
    job.job.clear_current_iteration();
    job.job.clear_current_stats();
    job.job.clear_progress();  // a re-run starts from the input again
    job.job.clear_remaining_seconds();
  }
  if (IsTerminal(to)) job.job.clear_remaining_seconds();
  if (to == v1::SUCCEEDED) job.job.set_progress(1);
  if (IsTerminal(to)) SetNow(job.job.mutable_end_time());
  absl::Status s = AppendLocked(job, std::move(ev), publish);
  if (!s.ok()) {
    job.job.set_state(from);
    return s;
  }
  if (IsTerminal(to) && !options_.keep_inputs)
    if (absl::Status d = store_->DeleteBlob(job.job.job_id(), "input"); !d.ok())
      std::fprintf(stderr, "tetflow-server: job %s: dropping its input: %s\n", job.job.job_id().c_str(),
                   d.ToString().c_str());
  std::string what = reason;
  if (to == v1::RUNNING)
    what += absl::StrFormat(" (attempt %d, queued %.3fs)", job.job.attempts(),
                            SecondsSince(job.job.create_time()));
  if (IsTerminal(to) || (from == v1::RUNNING && to == v1::QUEUED))
    what += absl::StrFormat(" (ran %.3fs, total %.3fs)", ran, SecondsSince(job.job.create_time()));
  if (!error.ok()) what += absl::StrCat(" [", error.ToString(), "]");
  Log(job.job, from, what);
  return absl::OkStatus();
}

absl::Status JobManager::Start() {
  std::unique_lock<std::mutex> lock(mu_);
  if (started_) return absl::FailedPreconditionError("job manager already started");
  started_ = true;
  if (shared_) {
    changes_ = store_->SubscribeChanges([this](const StoreChange& c) { OnStoreChange(c); });
    // Other servers may be running the RUNNING jobs: only an expired lease says one is not.
    for (int i = 0; i < std::max(1, options_.max_running); ++i)
      workers_.emplace_back([this] { SharedWorker(); });
    keeper_ = std::thread([this] { LeaseKeeper(); });
    if (options_.retain > absl::ZeroDuration()) janitor_ = std::thread([this] { Janitor(); });
    if (options_.log)
      std::fprintf(stderr, "tetflow-server: shared job store: server id %s, lease %s\n", server_id_.c_str(),
                   absl::FormatDuration(options_.lease).c_str());
    return absl::OkStatus();
  }
  // Recover: jobs left QUEUED or RUNNING by the previous process, in submission order.
  std::string token;
  do {
    auto page = store_->ListJobs(std::nullopt, {v1::QUEUED, v1::RUNNING}, token, 500);
    if (!page.ok()) return page.status();
    for (StoredJob& j : page->jobs) {
      if (j.job.state() == v1::RUNNING) {
        if (absl::Status s = RecoverInterruptedLocked(j, "interrupted: re-queued after restart"); !s.ok())
          return s;
      }
      if (j.job.state() == v1::QUEUED) {
        last_seq_[j.job.job_id()] = j.job.last_sequence();
        queue_.push_back(j.job.job_id());
      }
    }
    token = page->next_page_token;
  } while (!token.empty());
  for (int i = 0; i < std::max(1, options_.max_running); ++i)
    workers_.emplace_back([this] { Worker(); });
  if (options_.retain > absl::ZeroDuration()) janitor_ = std::thread([this] { Janitor(); });
  return absl::OkStatus();
}

absl::Status JobManager::RecoverInterruptedLocked(StoredJob& j, const std::string& requeue_reason) {
  if (!options_.requeue_interrupted)
    return TransitionLocked(j, v1::FAILED, "interrupted", absl::AbortedError("interrupted"));
  if (options_.max_attempts > 0 && j.job.attempts() >= options_.max_attempts)
    return TransitionLocked(
        j, v1::FAILED, "interrupted too often",
        absl::AbortedError(absl::StrFormat(
            "interrupted: the server stopped during each of the %d attempts of this job "
            "(max_attempts %d); not re-queued",
            j.job.attempts(), options_.max_attempts)));
  return TransitionLocked(j, v1::QUEUED, requeue_reason, absl::OkStatus());
}

absl::Status JobManager::CheckQuota(const std::string& owner, int64_t incoming_bytes) const {
  const JobManagerOptions& o = options_;
  if (o.tenant_max_jobs <= 0 && o.tenant_max_active <= 0 && o.tenant_max_bytes <= 0)
    return absl::OkStatus();
  auto u = store_->Usage(owner);
  if (!u.ok()) return u.status();
  const std::string who = owner.empty() ? std::string("this server's") : absl::StrCat("tenant '", owner, "''s");
  if (o.tenant_max_jobs > 0 && u->jobs + 1 > o.tenant_max_jobs)
    return absl::ResourceExhaustedError(absl::StrCat(
        who, " quota of ", o.tenant_max_jobs, " stored jobs is used (", u->jobs,
        "): delete finished jobs first"));
  if (o.tenant_max_active > 0 && u->active + 1 > o.tenant_max_active)
    return absl::ResourceExhaustedError(absl::StrCat(
        who, " quota of ", o.tenant_max_active, " queued + running jobs is used (", u->active,
        "): wait for some to end"));
  if (o.tenant_max_bytes > 0 && u->bytes + incoming_bytes > o.tenant_max_bytes)
    return absl::ResourceExhaustedError(absl::StrCat(
        who, " quota of ", o.tenant_max_bytes, " stored bytes would be passed (", u->bytes,
        " stored + ", incoming_bytes, " new): delete finished jobs first"));
  return absl::OkStatus();
}

void JobManager::Janitor() {
  const absl::Duration every =
      std::clamp(options_.retain / 4, absl::Milliseconds(200), absl::Seconds(60));
  std::unique_lock<std::mutex> lock(mu_);
  while (!stopping_) {
    lock.unlock();
    ExpireOnce();
    lock.lock();
    janitor_cv_.wait_for(lock, absl::ToChronoNanoseconds(every), [&] { return stopping_.load(); });
  }
}

void JobManager::ExpireOnce() {
  const absl::Time cutoff = absl::Now() - options_.retain;
  std::vector<std::string> expired;
  std::string token;
  do {
    auto page = store_->ListJobs(std::nullopt, {v1::SUCCEEDED, v1::FAILED, v1::CANCELLED}, token, 500);
    if (!page.ok()) {
      std::fprintf(stderr, "tetflow-server: retention: %s\n", page.status().ToString().c_str());
      return;
    }
    for (const StoredJob& j : page->jobs) {
      const auto& e = j.job.end_time();
      if (absl::FromUnixSeconds(e.seconds()) + absl::Nanoseconds(e.nanos()) < cutoff)
        expired.push_back(j.job.job_id());
    }
    token = page->next_page_token;
  } while (!token.empty() && !stopping_);
  for (const std::string& id : expired) {
    if (stopping_) return;
    if (absl::Status s = Delete(id); !s.ok() && !absl::IsNotFound(s))
      std::fprintf(stderr, "tetflow-server: retention: job %s: %s\n", id.c_str(), s.ToString().c_str());
  }
}

absl::Status JobManager::CheckAccepting() const {
  if (stopping_) return absl::UnavailableError("server is shutting down: not accepting jobs");
  const int n = queued();
  if (n >= options_.max_queued)
    return absl::ResourceExhaustedError(absl::StrCat(
        "job queue is full (", n, " queued, limit ", options_.max_queued, "): retry later"));
  return absl::OkStatus();
}

absl::StatusOr<StoredJob> JobManager::Submit(StoredJob job, bool* created, int64_t input_bytes) {
  *created = false;
  std::lock_guard<std::mutex> lock(mu_);
  if (!job.job.request_id().empty()) {
    auto existing = store_->FindByRequestId(job.owner, job.job.request_id());
    if (existing.ok()) return SameSubmit(*existing, job);
    if (!absl::IsNotFound(existing.status())) return existing.status();
  }
  if (stopping_) return absl::UnavailableError("server is shutting down: not accepting jobs");
  // Under mu_: concurrent submits cannot both pass the last free slot of the queue or of a
  // tenant's quota; with a shared store, under the store's queue lock and the tenant's lock
  // too (other servers' submits), held until the job is stored.
  std::unique_ptr<StoreLock> queue_lock;
  if (shared_) {
    auto l = store_->LockQueue();
    if (!l.ok()) return l.status();
    queue_lock = *std::move(l);
  }
  int64_t waiting = int64_t(queue_.size());
  if (shared_) {
    auto n = store_->CountQueued();
    if (!n.ok()) return n.status();
    waiting = *n;
  }
  if (waiting >= options_.max_queued)
    return absl::ResourceExhaustedError(absl::StrCat(
        "job queue is full (", waiting, " queued, limit ", options_.max_queued, "): retry later"));
  std::unique_ptr<StoreLock> tenant;
  if (shared_ && (options_.tenant_max_jobs > 0 || options_.tenant_max_active > 0 || options_.tenant_max_bytes > 0)) {
    auto l = store_->LockTenant(job.owner);
    if (!l.ok()) return l.status();
    tenant = *std::move(l);
  }
  if (absl::Status q = CheckQuota(job.owner, input_bytes); !q.ok()) return q;
  // Stored QUEUED from the start: should the process die before the first event is written,
  // the job is still recovered (and run) at the next start.
  job.job.set_state(v1::QUEUED);
  job.job.set_last_sequence(0);
  SetNow(job.job.mutable_create_time());
  auto stored = store_->CreateJob(job, created);
  // The stored row (QUEUED) is counted by the next submit's checks from here: the locks need
  // not be held through the submit event's commit.
  tenant.reset();
  queue_lock.reset();
  if (!stored.ok()) return stored;
  if (!*created) return SameSubmit(*stored, job);
  StoredJob j = *std::move(stored);
  j.job.set_state(v1::JOB_STATE_UNSPECIFIED);  // so the event and the log read "new -> QUEUED"
  if (absl::Status s = TransitionLocked(j, v1::QUEUED, "submitted", absl::OkStatus()); !s.ok()) {
    store_->DeleteJob(j.job.job_id()).IgnoreError();
    return s;
  }
  if (!shared_) queue_.push_back(j.job.job_id());  // shared: claimable in the store now
  work_cv_.notify_one();
  return j;
}

absl::StatusOr<StoredJob> JobManager::Cancel(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  if (auto it = running_.find(job_id); it != running_.end()) {
    int expected = int(Stop::kNone);
    it->second->stop.compare_exchange_strong(expected, int(Stop::kCancel));
    return it->second->job;
  }
  auto j = store_->GetJob(job_id);
  if (!j.ok()) return j.status();
  if (shared_) {
    // A queued job is cancelled here; one that another server runs (or claims meanwhile: the
    // cancel event then loses the race for its sequence) is asked to stop, which its server
    // sees at its next lease renewal.
    if (j->job.state() == v1::QUEUED) {
      absl::Status s = TransitionLocked(*j, v1::CANCELLED, "cancelled while queued",
                                        absl::CancelledError("cancelled by client"));
      if (s.ok()) return j;
      if (!absl::IsAborted(s)) return s;
      j = store_->GetJob(job_id);
      if (!j.ok()) return j.status();
    }
    if (j->job.state() == v1::RUNNING)
      if (absl::Status s = store_->RequestCancel(job_id); !s.ok()) return s;
    return j;
  }
  if (j->job.state() == v1::QUEUED) {
    for (auto q = queue_.begin(); q != queue_.end(); ++q)
      if (*q == job_id) {
        queue_.erase(q);
        break;
      }
    if (absl::Status s = TransitionLocked(*j, v1::CANCELLED, "cancelled while queued",
                                          absl::CancelledError("cancelled by client"));
        !s.ok())
      return s;
  }
  return j;
}

absl::Status JobManager::Delete(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  if (auto it = running_.find(job_id); it != running_.end())
    it->second->stop.store(int(Stop::kDelete));  // the worker drops its outcome
  for (auto q = queue_.begin(); q != queue_.end(); ++q)
    if (*q == job_id) {
      queue_.erase(q);
      break;
    }
  last_seq_.erase(job_id);
  event_cv_.notify_all();
  if (options_.log) std::fprintf(stderr, "tetflow-server: job %s deleted\n", job_id.c_str());
  return store_->DeleteJob(job_id);
}

bool JobManager::WaitForEvent(const std::string& job_id, int64_t after_sequence,
                              absl::Time deadline) {
  if (shared_) return PollStoreForEvent(job_id, after_sequence, deadline);
  std::unique_lock<std::mutex> lock(mu_);
  // Terminal (and deleted) jobs leave last_seq_: their disappearance is news as well.
  const bool tracked = last_seq_.count(job_id) > 0;
  if (!tracked) {
    // Every job that is neither terminal nor deleted is tracked, so this one ended (or went)
    // after the caller read the store: that is news, the caller must read again. The short
    // wait bounds how often a caller whose store still shows the job running re-reads it.
    event_cv_.wait_until(lock, absl::ToChronoTime(std::min(deadline, absl::Now() + absl::Milliseconds(100))));
    return true;
  }
  auto ready = [&] {
    auto it = last_seq_.find(job_id);
    if (it == last_seq_.end()) return tracked;
    return it->second > after_sequence;
  };
  while (!ready()) {
    const absl::Duration left = deadline - absl::Now();
    if (left <= absl::ZeroDuration()) return false;
    event_cv_.wait_for(lock, absl::ToChronoNanoseconds(left));
  }
  return true;
}

bool JobManager::PollStoreForEvent(const std::string& job_id, int64_t after_sequence, absl::Time deadline) {
  std::unique_lock<std::mutex> lock(mu_);
  Remote& r = remote_[job_id];  // std::map: stays in place while watched
  if (r.watchers++ == 0) r.last_read = absl::Now();  // the caller has just read the store
  struct Leave {
    Remote& r;
    ~Leave() {
      if (--r.watchers == 0) r.noticed = absl::Now();  // pruned after a while
    }
  } leave{r};
  const uint64_t missed = missed_changes_;
  // A job this server runs wakes its watchers at once; another server's is notified by the
  // store; a lost notification is caught by the read every watch_poll (one per job, for all
  // its watchers here).
  auto news = [&] {
    if (stopping_.load() || r.sequence > after_sequence || missed_changes_ != missed) return true;
    auto it = last_seq_.find(job_id);
    return it != last_seq_.end() && it->second > after_sequence;
  };
  for (;;) {
    const absl::Time until = std::min(deadline, r.last_read + options_.watch_poll);
    if (event_cv_.wait_until(lock, absl::ToChronoTime(until), news)) return true;
    if (absl::Now() >= deadline) return false;
    r.last_read = absl::Now();
    lock.unlock();
    auto j = store_->GetJob(job_id);
    lock.lock();
    if (!j.ok() || j->job.last_sequence() > after_sequence || IsTerminal(j->job.state())) {
      if (j.ok()) r.sequence = std::max(r.sequence, j->job.last_sequence());
      event_cv_.notify_all();  // the other watchers of this job
      return true;
    }
  }
}

void JobManager::OnStoreChange(const StoreChange& c) {
  std::lock_guard<std::mutex> lock(mu_);
  if (c.job_id.empty()) {
    ++missed_changes_;
    event_cv_.notify_all();
    work_cv_.notify_all();  // a submit may have been missed too
    return;
  }
  const absl::Time now = absl::Now();
  Remote& r = remote_[c.job_id];
  r.sequence = std::max(r.sequence, c.sequence);
  r.noticed = now;
  // An event this server stored has woken the watchers already (AppendLocked).
  const auto local = last_seq_.find(c.job_id);
  if (r.watchers > 0 && (local == last_seq_.end() || local->second < c.sequence)) event_cv_.notify_all();
  // A job queued by any server: an idle worker claims it now rather than at its next poll.
  if (c.state == v1::QUEUED) work_cv_.notify_one();
  if (remote_.size() > 256 && now >= next_prune_) {
    next_prune_ = now + absl::Seconds(1);
    for (auto it = remote_.begin(); it != remote_.end();)
      it = it->second.watchers == 0 && it->second.noticed < now - absl::Seconds(10) ? remote_.erase(it) : std::next(it);
  }
}

void JobManager::SharedWorker() {
  std::string last_error;
  for (;;) {
    if (stopping_) return;
    auto id = store_->ClaimNext(server_id_, options_.lease);
    if (id.ok() && !id->empty()) {
      last_error.clear();
      RunOne(*id);
      continue;
    }
    if (!id.ok() && id.status().ToString() != last_error) {
      last_error = id.status().ToString();  // once per distinct error, not every poll
      std::fprintf(stderr, "tetflow-server: claiming a job: %s\n", last_error.c_str());
    }
    std::unique_lock<std::mutex> lock(mu_);
    if (stopping_) return;
    // Woken early by a submit to this server or a notified one of another server's.
    work_cv_.wait_for(lock, absl::ToChronoNanoseconds(options_.claim_poll));
  }
}

void JobManager::LeaseKeeper() {
  // Renewals well inside the lease (a few may fail without losing it), and often enough that a
  // cancel or delete from another server stops the job within about a second.
  const absl::Duration every = std::clamp(options_.lease / 8, absl::Milliseconds(20), absl::Milliseconds(500));
  absl::Time next_sweep = absl::Now();
  std::unique_lock<std::mutex> lock(mu_);
  // Until the workers are joined, not just until stopping: jobs finishing in a shutdown's grace
  // keep their leases.
  while (!keeper_done_) {
    lock.unlock();
    RenewOnce();
    if (!stopping_ && absl::Now() >= next_sweep) {
      RequeueExpiredOnce();
      next_sweep = absl::Now() + options_.lease / 2;
    }
    lock.lock();
    keeper_cv_.wait_for(lock, absl::ToChronoNanoseconds(every), [&] { return keeper_done_.load(); });
  }
}

void JobManager::RenewOnce() {
  std::set<std::string> mine;  // running here before the renewal: only these can be lost
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& [id, r] : running_) mine.insert(id);
  }
  auto held = store_->RenewLeases(server_id_, options_.lease);
  if (!held.ok()) {
    std::fprintf(stderr, "tetflow-server: renewing leases: %s\n", held.status().ToString().c_str());
    return;
  }
  std::lock_guard<std::mutex> lock(mu_);
  std::set<std::string> still;
  for (const HeldLease& h : *held) {
    still.insert(h.job_id);
    if (!h.cancel_requested) continue;
    if (auto it = running_.find(h.job_id); it != running_.end()) {
      int expected = int(Stop::kNone);
      it->second->stop.compare_exchange_strong(expected, int(Stop::kCancel));
    }
  }
  for (const std::string& id : mine) {
    auto it = running_.find(id);
    if (it == running_.end() || still.count(id)) continue;
    int expected = int(Stop::kNone);
    if (it->second->stop.compare_exchange_strong(expected, int(Stop::kLost)))
      std::fprintf(stderr, "tetflow-server: job %s: lease lost (re-queued or deleted by another server): stopping it\n",
                   id.c_str());
  }
}

void JobManager::RequeueExpiredOnce() {
  auto expired = store_->ExpiredLeases();
  if (!expired.ok()) {
    std::fprintf(stderr, "tetflow-server: expired leases: %s\n", expired.status().ToString().c_str());
    return;
  }
  for (const std::string& id : *expired) {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_) return;
    if (running_.count(id)) continue;  // ours: the renewal failed, and the store will tell
    auto j = store_->GetJob(id);
    if (!j.ok() || j->job.state() != v1::RUNNING) continue;
    // Another server may re-queue it at the same moment: one of the two events is stored.
    absl::Status s = RecoverInterruptedLocked(*j, "lease expired (its server stopped): re-queued");
    if (!s.ok() && !absl::IsAborted(s) && !absl::IsNotFound(s))
      std::fprintf(stderr, "tetflow-server: job %s: re-queueing after its lease expired: %s\n", id.c_str(),
                   s.ToString().c_str());
  }
  work_cv_.notify_all();
}

void JobManager::Worker() {
  for (;;) {
    std::string id;
    {
      std::unique_lock<std::mutex> lock(mu_);
      work_cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      id = queue_.front();
      queue_.pop_front();
    }
    RunOne(id);
  }
}

void JobManager::RunOne(const std::string& job_id) {
  auto run = std::make_shared<Running>();
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto j = store_->GetJob(job_id);
    if (!j.ok()) {
      std::fprintf(stderr, "tetflow-server: job %s: cannot start: %s\n", job_id.c_str(),
                   j.status().ToString().c_str());
      return;
    }
    run->job = *std::move(j);
    if (run->job.job.state() != v1::QUEUED) return;  // cancelled meanwhile
    // A shutdown that began after this job was taken from the queue (or claimed) has already
    // stopped the running jobs: starting it now would run it past the shutdown. It stays
    // QUEUED (a claim's lease is handed back for the other servers).
    if (stopping_) {
      if (shared_) store_->ReleaseLease(job_id, server_id_).IgnoreError();
      return;
    }
    if (absl::Status s = TransitionLocked(run->job, v1::RUNNING, "started", absl::OkStatus()); !s.ok()) {
      std::fprintf(stderr, "tetflow-server: job %s: cannot start: %s\n", job_id.c_str(),
                   s.ToString().c_str());
      return;
    }
    if (options_.time_limit_seconds > 0)
      run->deadline = absl::Now() + absl::Seconds(options_.time_limit_seconds);
    running_[job_id] = run;
  }

  auto cancelled = [run] {
    if (run->stop.load() != int(Stop::kNone)) return true;
    if (absl::Now() > run->deadline) {
      int expected = int(Stop::kNone);
      run->stop.compare_exchange_strong(expected, int(Stop::kTimeLimit));
      return true;
    }
    return false;
  };
  const int attempt = run->job.job.attempts();
  auto on_step = [this, run, attempt](const v1::StepEvent& step) {
    v1::JobEvent ev;
    *ev.mutable_step() = step;
    ev.mutable_step()->set_attempt(attempt);
    TrimLabels(ev.mutable_step());
    std::lock_guard<std::mutex> lock(mu_);
    if (run->stop.load() == int(Stop::kDelete) || run->stop.load() == int(Stop::kLost)) return;
    run->job.job.set_current_step(step.step());
    run->job.job.set_current_iteration(step.iteration());
    run->job.job.set_progress(step.progress());
    run->job.job.set_remaining_seconds(step.remaining_seconds());
    *run->job.job.mutable_current_stats() = ev.step().stats();
    if (step.step() == "input") *run->job.job.mutable_initial_stats() = ev.step().stats();
    if (absl::Status s = AppendLocked(run->job, std::move(ev)); !s.ok()) {
      std::fprintf(stderr, "tetflow-server: job %s: storing step event: %s\n",
                   run->job.job.job_id().c_str(), s.ToString().c_str());
      // Another server wrote the job (took it over) or deleted it: this run is void.
      if (shared_ && (absl::IsAborted(s) || absl::IsNotFound(s))) run->stop.store(int(Stop::kLost));
    }
  };

  v1::Job work;
  {
    std::lock_guard<std::mutex> lock(mu_);
    work = run->job.job;
  }
  std::string result;
  absl::Status status =
      Isolated("the job", [&] { return runner_(work, on_step, cancelled, &result); });
  if (shared_ && status.ok() && run->stop.load() == int(Stop::kNone)) RenewOnce();  // still ours?
  const Stop stop = Stop(run->stop.load());
  // A shared store's result is stored under a name of this attempt's and becomes the job's
  // result with its outcome, in one transaction fenced like every event: should this server
  // have stalled past its lease here, the attempt that took over keeps its result.
  const std::string result_name = shared_ ? absl::StrCat("result-attempt", attempt) : "result";
  bool staged = false;
  if (status.ok() && stop != Stop::kDelete && stop != Stop::kLost) {
    status = Isolated("storing the result", [&] { return store_->PutBlob(job_id, result_name, result); });
    staged = shared_ && status.ok();
  }
  result.clear();
  result.shrink_to_fit();

  std::unique_lock<std::mutex> lock(mu_);
  running_.erase(job_id);
  idle_cv_.notify_all();
  if (stop == Stop::kDelete) {
    store_->DeleteJob(job_id).IgnoreError();  // a result written meanwhile
    return;
  }
  if (stop == Stop::kLost) {
    std::fprintf(stderr, "tetflow-server: job %s: run dropped: another server took the job over or deleted it\n",
                 job_id.c_str());
    // Should the lease still be this server's (a write of its own was answered as a conflict
    // after a lost connection), it must not be renewed forever: it expires now, and the job is
    // re-queued by the expiry sweep.
    store_->ReleaseLease(job_id, server_id_).IgnoreError();
    last_seq_.erase(job_id);
    event_cv_.notify_all();
    return;
  }
  StoredJob& j = run->job;
  if (work.has_initial_stats()) {
    *j.job.mutable_initial_stats() = work.initial_stats();
    TrimLabels(j.job.mutable_initial_stats());
  }
  if (work.has_final_stats()) TrimLabels(work.mutable_final_stats());
  v1::JobState to = v1::FAILED;
  std::string reason = "engine error";
  absl::Status error = status;
  if (status.ok()) {
    if (work.has_final_stats()) *j.job.mutable_final_stats() = work.final_stats();
    to = v1::SUCCEEDED, reason = "finished";
  } else if (stop == Stop::kShutdown) {
    to = v1::QUEUED, reason = "server shutdown: re-queued", error = absl::OkStatus();
  } else if (stop == Stop::kCancel) {
    to = v1::CANCELLED, reason = "cancelled while running", error = absl::CancelledError("cancelled by client");
  } else if (stop == Stop::kTimeLimit) {
    reason = "time limit";
    error = absl::DeadlineExceededError(
        absl::StrFormat("job time limit of %gs exceeded", options_.time_limit_seconds));
  }
  // The outcome must reach the store, or the job would stay RUNNING for its watchers: a full
  // disk may free up, so the write is retried for a while (outside the lock) before giving up
  // (the job is then RUNNING in the store and re-run at the next start).
  absl::Status s;
  const std::string* publish = staged && to == v1::SUCCEEDED ? &result_name : nullptr;
  for (int attempt = 0; attempt < 20; ++attempt) {
    s = TransitionLocked(j, to, reason, error, publish);
    if (s.ok() || stopping_) break;
    if (shared_ && (absl::IsAborted(s) || absl::IsNotFound(s))) break;  // taken over or deleted
    std::fprintf(stderr, "tetflow-server: job %s: storing outcome (try %d): %s\n", job_id.c_str(),
                 attempt + 1, s.ToString().c_str());
    lock.unlock();
    std::this_thread::sleep_for(std::chrono::milliseconds(250 * (attempt < 8 ? attempt + 1 : 8)));
    lock.lock();
  }
  if (!s.ok())
    std::fprintf(stderr, "tetflow-server: job %s: storing outcome: %s\n", job_id.c_str(),
                 s.ToString().c_str());
  if (staged && (!s.ok() || !publish)) store_->DeleteBlob(job_id, result_name).IgnoreError();
}

void JobManager::Shutdown(absl::Duration grace) {
  {
    std::unique_lock<std::mutex> lock(mu_);
    if (joined_) return;
    stopping_ = true;
    work_cv_.notify_all();
    event_cv_.notify_all();
    const absl::Time until = absl::Now() + grace;
    while (!running_.empty()) {
      const absl::Duration left = until - absl::Now();
      if (left <= absl::ZeroDuration()) break;
      idle_cv_.wait_for(lock, absl::ToChronoNanoseconds(left));
    }
    for (auto& [id, r] : running_) {
      int expected = int(Stop::kNone);
      r->stop.compare_exchange_strong(expected, int(Stop::kShutdown));
    }
    joined_ = true;
    janitor_cv_.notify_all();
  }
  for (std::thread& t : workers_) t.join();
  workers_.clear();
  if (janitor_.joinable()) janitor_.join();
  {
    std::lock_guard<std::mutex> lock(mu_);
    keeper_done_ = true;
    keeper_cv_.notify_all();
  }
  if (keeper_.joinable()) keeper_.join();
  changes_.reset();  // joins the store's notification thread (which takes mu_)
}

int JobManager::queued() const {
  if (shared_) return int(store_->CountQueued().value_or(0));
  std::lock_guard<std::mutex> lock(mu_);
  return int(queue_.size());
}

int JobManager::running() const {
  std::lock_guard<std::mutex> lock(mu_);
  return int(running_.size());
}

}  // namespace tetflow::server
