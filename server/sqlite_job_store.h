// The embedded store: SQLite (WAL) for jobs and events, one directory of files per job for
// meshes. Survives kill -9: every write is a committed transaction or an atomic rename.
#pragma once

#include <memory>
#include <mutex>
#include <string>

#include "server/job_store.h"

struct sqlite3;

namespace tetflow::server {

class SqliteJobStore : public JobStore {
 public:
  // Opens (creating when absent) DIR/jobs.db and DIR/blobs/, owner-only (0700 / 0600), and
  // takes DIR/lock (flock) for the store's lifetime: a second store on the same directory, in
  // this process or another, fails with FAILED_PRECONDITION naming the holder's pid.
  static absl::StatusOr<std::unique_ptr<SqliteJobStore>> Open(const std::string& dir);
  ~SqliteJobStore() override;

  absl::StatusOr<StoredJob> CreateJob(const StoredJob& job, bool* created) override;
  absl::StatusOr<StoredJob> GetJob(const std::string& job_id) override;
  absl::StatusOr<StoredJob> FindByRequestId(const std::string& owner,
                                            const std::string& request_id) override;
  absl::Status UpdateJob(const StoredJob& job) override;
  absl::Status AppendEvent(const v1::JobEvent& event, const StoredJob* job) override;
  absl::StatusOr<std::vector<v1::JobEvent>> ReadEvents(const std::string& job_id,
                                                        int64_t after_sequence,
                                                        int limit) override;
  absl::StatusOr<JobPage> ListJobs(const std::optional<std::string>& owner,
                                   const std::vector<v1::JobState>& states,
                                   const std::string& page_token, int page_size) override;
  absl::Status DeleteJob(const std::string& job_id) override;
  absl::Status PutBlob(const std::string& job_id, const std::string& name,
                       const std::string& data) override;
  absl::StatusOr<std::string> GetBlob(const std::string& job_id, const std::string& name) override;
  absl::Status DeleteBlob(const std::string& job_id, const std::string& name) override;
  absl::StatusOr<TenantUsage> Usage(const std::string& owner) override;
  absl::StatusOr<int> RemoveUnreferencedBlobs() override;

 private:
  SqliteJobStore(std::string dir, sqlite3* db, int lock_fd)
      : dir_(std::move(dir)), db_(db), lock_fd_(lock_fd) {}
  absl::Status Exec(const char* sql);
  absl::Status UpdateJobLocked(const StoredJob& job);
  absl::StatusOr<std::string> BlobPath(const std::string& job_id, const std::string& name) const;

  const std::string dir_;
  std::mutex mu_;  // one connection, used by one thread at a time
  sqlite3* db_;
  int lock_fd_;  // DIR/lock, flocked
};

}  // namespace tetflow::server
