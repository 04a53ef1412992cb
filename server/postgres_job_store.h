// The shared store: jobs, events and meshes in one PostgreSQL database, so that several
// tetflow servers share one queue and any of them answers about any job. Through libpq (the C
// client library that PostgreSQL itself ships and Debian packages as libpq-dev): the store
// needs a handful of parameterised statements, binary bytea and SQLSTATE codes, which libpq
// gives directly; libpqxx would add a C++ layer (and a second package) over the same calls.
#pragma once

#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "server/job_store.h"

struct pg_conn;

namespace tetflow::server {

// Whether `store` names a PostgreSQL database: a postgresql:// or postgres:// URI, or a libpq
// keyword/value connection string ("host=... dbname=...").
bool IsPostgresConninfo(const std::string& store);

class PostgresJobStore : public JobStore {
 public:
  // Meshes are stored as rows of this many bytes (bytea): a row stays far below PostgreSQL's
  // 1 GiB field limit and a mesh of any size is written and read a chunk at a time.
  static constexpr size_t kChunkBytes = size_t(1) << 20;
  // The schema this build writes; a database with a newer one is refused.
  static constexpr int kSchemaVersion = 1;

  // Connects and creates or migrates the schema (under an advisory lock: servers starting
  // together do it once). The error names the database (without its password).
  // `connections`: the pool's size; each call holds one for its duration (watchers' reads do
  // not wait behind a mesh upload).
  static absl::StatusOr<std::unique_ptr<PostgresJobStore>> Open(const std::string& conninfo,
                                                               int connections = 4);
  ~PostgresJobStore() override;

  absl::StatusOr<StoredJob> CreateJob(const StoredJob& job, bool* created) override;
  absl::StatusOr<StoredJob> GetJob(const std::string& job_id) override;
  absl::StatusOr<StoredJob> FindByRequestId(const std::string& owner,
                                            const std::string& request_id) override;
  absl::Status UpdateJob(const StoredJob& job) override;
  absl::Status AppendEvent(const v1::JobEvent& event, const StoredJob* job) override;
  // One transaction: the event first (a stale writer stops there), then the blob's rename.
  absl::Status AppendEventAndPublish(const v1::JobEvent& event, const StoredJob& job, const std::string& staged,
                                     const std::string& name) override;
  absl::StatusOr<std::vector<v1::JobEvent>> ReadEvents(const std::string& job_id,
                                                        int64_t after_sequence,
                                                        int limit) override;
  absl::StatusOr<JobPage> ListJobs(const std::optional<std::string>& owner,
                                   const std::vector<v1::JobState>& states,
                                   const std::string& page_token, int page_size) override;
  absl::Status DeleteJob(const std::string& job_id) override;
  absl::Status PutBlob(const std::string& job_id, const std::string& name,
                       const std::string& data) override;
  // Chunk rows are fetched one at a time (libpq's single-row mode): reading a mesh holds it
  // once (GetBlob's string) or not at all (ReadBlob), plus one chunk.
  absl::StatusOr<std::string> GetBlob(const std::string& job_id, const std::string& name) override;
  absl::Status ReadBlob(const std::string& job_id, const std::string& name,
                        const std::function<absl::Status(absl::string_view)>& sink) override;
  absl::Status DeleteBlob(const std::string& job_id, const std::string& name) override;
  absl::StatusOr<TenantUsage> Usage(const std::string& owner) override;
  // Other servers may be between storing an input and its job row: only blobs older than an
  // hour without a job are removed.
  absl::StatusOr<int> RemoveUnreferencedBlobs() override;

  bool shared() const override { return true; }
  absl::StatusOr<std::string> ClaimNext(const std::string& server_id, absl::Duration lease) override;
  absl::StatusOr<std::vector<HeldLease>> RenewLeases(const std::string& server_id,
                                                     absl::Duration lease) override;
  absl::Status ReleaseLease(const std::string& job_id, const std::string& server_id) override;
  absl::StatusOr<std::vector<std::string>> ExpiredLeases() override;
  absl::Status RequestCancel(const std::string& job_id) override;
  absl::StatusOr<int64_t> CountQueued() override;
  // LISTEN on one connection of its own (every event and delete is NOTIFYed on one channel
  // with "job_id sequence state" as payload, just after its commit). A lost connection is re-made every half second;
  // once it is back, fn gets the "look again" change.
  std::unique_ptr<ChangeSubscription> SubscribeChanges(StoreChangeFn fn) override;
  // Session advisory locks (on the tenant's name; on the queue), each held on one pooled
  // connection.
  absl::StatusOr<std::unique_ptr<StoreLock>> LockTenant(const std::string& owner) override;
  absl::StatusOr<std::unique_ptr<StoreLock>> LockQueue() override;

  // The schema version stored in the database.
  absl::StatusOr<int> SchemaVersion();

 private:
  class Result;
  class Borrowed;  // a pool connection, returned on scope exit
  class AdvisoryLock;
  class Listener;
  PostgresJobStore(std::string conninfo, std::string where)
      : conninfo_(std::move(conninfo)), where_(std::move(where)) {}
  absl::Status Migrate(pg_conn* conn_);

  std::mutex pool_mu_;
  std::condition_variable pool_cv_;
  std::vector<pg_conn*> all_, idle_;  // each connection is used by one thread at a time
  const std::string conninfo_;  // for the listening connection
  const std::string where_;     // the database, for messages
};

}  // namespace tetflow::server
