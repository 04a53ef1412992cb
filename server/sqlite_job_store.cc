#include "server/sqlite_job_store.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/store_keys.h"

namespace tetflow::server {
namespace {

namespace fs = std::filesystem;

// A prepared statement freed on scope exit.
class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) : db_(db) {
    rc_ = sqlite3_prepare_v2(db, sql, -1, &s_, nullptr);
  }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  bool ok() const { return rc_ == SQLITE_OK; }
  sqlite3_stmt* get() { return s_; }
  void Text(int i, const std::string& v) { sqlite3_bind_text(s_, i, v.data(), int(v.size()), SQLITE_TRANSIENT); }
  void Blob(int i, const std::string& v) { sqlite3_bind_blob(s_, i, v.data(), int(v.size()), SQLITE_TRANSIENT); }
  void Int(int i, int64_t v) { sqlite3_bind_int64(s_, i, v); }
  int Step() { return sqlite3_step(s_); }
  std::string ColBlob(int c) {
    const void* p = sqlite3_column_blob(s_, c);
    return std::string(static_cast<const char*>(p), size_t(sqlite3_column_bytes(s_, c)));
  }
  std::string ColText(int c) {
    const unsigned char* p = sqlite3_column_text(s_, c);
    return p ? std::string(reinterpret_cast<const char*>(p), size_t(sqlite3_column_bytes(s_, c))) : "";
  }
  int64_t ColInt(int c) { return sqlite3_column_int64(s_, c); }
  absl::Status Error(const char* what) const {
    return absl::InternalError(absl::StrCat("job store: ", what, ": ", sqlite3_errmsg(db_)));
  }

 private:
  sqlite3* db_;
  sqlite3_stmt* s_ = nullptr;
  int rc_;
};

// Columns owner_col, data_col and data_col + 1 (the fingerprint).
absl::StatusOr<StoredJob> RowToJob(Stmt& st, int owner_col, int data_col) {
  StoredJob j;
  j.owner = st.ColText(owner_col);
  j.fingerprint = st.ColText(data_col + 1);
  const std::string data = st.ColBlob(data_col);
  if (!j.job.ParseFromString(data)) return absl::DataLossError("job store: unreadable job record");
  return j;
}

absl::Status FsyncPath(const std::string& path, bool directory) {
  int fd = ::open(path.c_str(), directory ? O_RDONLY | O_DIRECTORY : O_RDONLY);
  if (fd < 0) return absl::InternalError(absl::StrCat(path, ": open: ", std::strerror(errno)));
  int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) return absl::InternalError(absl::StrCat(path, ": fsync: ", std::strerror(errno)));
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::unique_ptr<SqliteJobStore>> SqliteJobStore::Open(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(fs::path(dir) / "blobs", ec);
  if (ec) return absl::InternalError(absl::StrCat(dir, ": cannot create data directory: ", ec.message()));
  // Meshes and job records are the tenants' data: owner-only.
  ::chmod(dir.c_str(), 0700);
  ::chmod((fs::path(dir) / "blobs").c_str(), 0700);
  const std::string lock_path = (fs::path(dir) / "lock").string();
  const int lock_fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (lock_fd < 0)
    return absl::InternalError(absl::StrCat(lock_path, ": cannot open: ", std::strerror(errno)));
  if (::flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
    char pid[32] = {0};
    const ssize_t n = ::pread(lock_fd, pid, sizeof(pid) - 1, 0);
    ::close(lock_fd);
    return absl::FailedPreconditionError(absl::StrCat(
        dir, ": the data directory is in use by another tetflow-server",
        n > 0 ? absl::StrCat(" (pid ", absl::StripAsciiWhitespace(absl::string_view(pid, size_t(n))), ")") : "",
        "; two servers on one directory would run each other's jobs: stop it or use another --data"));
  }
  {
    const std::string pid = absl::StrCat(::getpid(), "\n");
    if (::ftruncate(lock_fd, 0) != 0 || ::pwrite(lock_fd, pid.data(), pid.size(), 0) < 0) {
      // The pid is only for the message above; the lock is what matters.
    }
  }
  const std::string path = (fs::path(dir) / "jobs.db").string();
  // Created 0600 before SQLite opens it (its -wal and -shm files take the same mode).
  if (const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600); fd >= 0) ::close(fd);
  ::chmod(path.c_str(), 0600);
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                      nullptr) != SQLITE_OK) {
    std::string msg = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    ::close(lock_fd);
    return absl::InternalError(absl::StrCat(path, ": cannot open: ", msg));
  }
  std::unique_ptr<SqliteJobStore> s(new SqliteJobStore(dir, db, lock_fd));
  sqlite3_busy_timeout(db, 5000);
  // WAL + synchronous=NORMAL: a committed transaction survives a process crash (kill -9);
  // FULL would also survive power loss at the price of an fsync per event.
  for (const char* sql : {
           "PRAGMA journal_mode=WAL",
           "PRAGMA synchronous=NORMAL",
           "PRAGMA foreign_keys=ON",
           "CREATE TABLE IF NOT EXISTS jobs ("
           " seq INTEGER PRIMARY KEY AUTOINCREMENT,"
           " job_id TEXT NOT NULL UNIQUE,"
           " owner TEXT NOT NULL,"
           " request_id TEXT NOT NULL,"
           " state INTEGER NOT NULL,"
           " data BLOB NOT NULL)",
           "CREATE UNIQUE INDEX IF NOT EXISTS jobs_request ON jobs(owner, request_id)"
           " WHERE request_id <> ''",
           "CREATE INDEX IF NOT EXISTS jobs_owner_state ON jobs(owner, state, seq)",
           "CREATE TABLE IF NOT EXISTS events ("
           " job_id TEXT NOT NULL REFERENCES jobs(job_id) ON DELETE CASCADE,"
           " seq INTEGER NOT NULL,"
           " data BLOB NOT NULL,"
           " PRIMARY KEY (job_id, seq)) WITHOUT ROWID",
       }) {
    if (absl::Status st = s->Exec(sql); !st.ok()) return st;
  }
  // Stores made before the fingerprint column get it (empty: not compared).
  {
    Stmt q(db, "SELECT 1 FROM pragma_table_info('jobs') WHERE name = 'fingerprint'");
    if (!q.ok()) return q.Error("prepare");
    if (q.Step() != SQLITE_ROW)
      if (absl::Status st = s->Exec("ALTER TABLE jobs ADD COLUMN fingerprint TEXT NOT NULL DEFAULT ''");
          !st.ok())
        return st;
  }
  return s;
}

SqliteJobStore::~SqliteJobStore() {
  sqlite3_close(db_);
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the flock
}

absl::Status SqliteJobStore::Exec(const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : "?";
    sqlite3_free(err);
    return absl::InternalError(absl::StrCat("job store: '", sql, "': ", msg));
  }
  return absl::OkStatus();
}

absl::StatusOr<StoredJob> SqliteJobStore::CreateJob(const StoredJob& job, bool* created) {
  std::lock_guard<std::mutex> lock(mu_);
  *created = false;
  if (!job.job.request_id().empty()) {
    Stmt q(db_, "SELECT owner, data, fingerprint FROM jobs WHERE owner = ?1 AND request_id = ?2");
    if (!q.ok()) return q.Error("prepare");
    q.Text(1, job.owner);
    q.Text(2, job.job.request_id());
    if (q.Step() == SQLITE_ROW) return RowToJob(q, 0, 1);
  }
  Stmt ins(db_, "INSERT INTO jobs (job_id, owner, request_id, state, data, fingerprint) "
                "VALUES (?1,?2,?3,?4,?5,?6)");
  if (!ins.ok()) return ins.Error("prepare");
  ins.Text(1, job.job.job_id());
  ins.Text(2, job.owner);
  ins.Text(3, job.job.request_id());
  ins.Int(4, job.job.state());
  ins.Blob(5, job.job.SerializeAsString());
  ins.Text(6, job.fingerprint);
  if (ins.Step() != SQLITE_DONE) return ins.Error("insert job");
  *created = true;
  return job;
}

absl::StatusOr<StoredJob> SqliteJobStore::GetJob(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt q(db_, "SELECT owner, data, fingerprint FROM jobs WHERE job_id = ?1");
  if (!q.ok()) return q.Error("prepare");
  q.Text(1, job_id);
  int rc = q.Step();
  if (rc == SQLITE_ROW) return RowToJob(q, 0, 1);
  if (rc == SQLITE_DONE) return absl::NotFoundError(absl::StrCat("job '", job_id, "' not found"));
  return q.Error("get job");
}

absl::StatusOr<StoredJob> SqliteJobStore::FindByRequestId(const std::string& owner,
                                                          const std::string& request_id) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt q(db_, "SELECT owner, data, fingerprint FROM jobs WHERE owner = ?1 AND request_id = ?2");
  if (!q.ok()) return q.Error("prepare");
  q.Text(1, owner);
  q.Text(2, request_id);
  int rc = q.Step();
  if (rc == SQLITE_ROW) return RowToJob(q, 0, 1);
  if (rc == SQLITE_DONE)
    return absl::NotFoundError(absl::StrCat("no job with request_id '", request_id, "'"));
  return q.Error("find job");
}

absl::Status SqliteJobStore::UpdateJobLocked(const StoredJob& job) {
  Stmt up(db_, "UPDATE jobs SET state = ?2, data = ?3 WHERE job_id = ?1");
  if (!up.ok()) return up.Error("prepare");
  up.Text(1, job.job.job_id());
  up.Int(2, job.job.state());
  up.Blob(3, job.job.SerializeAsString());
  if (up.Step() != SQLITE_DONE) return up.Error("update job");
  if (sqlite3_changes(db_) != 1)
    return absl::NotFoundError(absl::StrCat("job '", job.job.job_id(), "' not found (deleted?)"));
  return absl::OkStatus();
}

absl::Status SqliteJobStore::UpdateJob(const StoredJob& job) {
  std::lock_guard<std::mutex> lock(mu_);
  return UpdateJobLocked(job);
}

absl::Status SqliteJobStore::AppendEvent(const v1::JobEvent& event, const StoredJob* job) {
  std::lock_guard<std::mutex> lock(mu_);
  if (absl::Status s = Exec("BEGIN IMMEDIATE"); !s.ok()) return s;
  auto fail = [&](absl::Status s) {
    Exec("ROLLBACK").IgnoreError();
    return s;
  };
  Stmt ins(db_, "INSERT INTO events (job_id, seq, data) VALUES (?1, ?2, ?3)");
  if (!ins.ok()) return fail(ins.Error("prepare"));
  ins.Text(1, event.job_id());
  ins.Int(2, event.sequence());
  ins.Blob(3, event.SerializeAsString());
  if (ins.Step() != SQLITE_DONE) return fail(ins.Error("insert event"));
  if (job != nullptr)
    if (absl::Status s = UpdateJobLocked(*job); !s.ok()) return fail(s);
  return Exec("COMMIT");
}

absl::StatusOr<std::vector<v1::JobEvent>> SqliteJobStore::ReadEvents(const std::string& job_id,
                                                                      int64_t after_sequence,
                                                                      int limit) {
  std::lock_guard<std::mutex> lock(mu_);
  Stmt q(db_, "SELECT data FROM events WHERE job_id = ?1 AND seq > ?2 ORDER BY seq LIMIT ?3");
  if (!q.ok()) return q.Error("prepare");
  q.Text(1, job_id);
  q.Int(2, after_sequence);
  q.Int(3, limit);
  std::vector<v1::JobEvent> out;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    v1::JobEvent e;
    if (!e.ParseFromString(q.ColBlob(0))) return absl::DataLossError("job store: unreadable event");
    out.push_back(std::move(e));
  }
  if (rc != SQLITE_DONE) return q.Error("read events");
  return out;
}

absl::StatusOr<JobPage> SqliteJobStore::ListJobs(const std::optional<std::string>& owner,
                                                 const std::vector<v1::JobState>& states,
                                                 const std::string& page_token, int page_size) {
  // A page token (store_keys.h) is resolved within the caller's own jobs.
  int64_t after = 0;
  if (!page_token.empty()) {
    std::string last_id;
    if (absl::Status s = DecodePageToken(page_token, &last_id); !s.ok()) return s;
    std::lock_guard<std::mutex> lock(mu_);
    Stmt q(db_, owner ? "SELECT seq FROM jobs WHERE job_id = ?1 AND owner = ?2"
                      : "SELECT seq FROM jobs WHERE job_id = ?1");
    if (!q.ok()) return q.Error("prepare");
    q.Text(1, last_id);
    if (owner) q.Text(2, *owner);
    if (q.Step() != SQLITE_ROW) return BadPageToken(page_token);
    after = q.ColInt(0);
  }
  std::string sql = "SELECT seq, owner, data, fingerprint FROM jobs WHERE seq > ?1";
  if (owner) sql += " AND owner = ?2";
  if (!states.empty()) {
    std::vector<std::string> s;
    for (v1::JobState st : states) s.push_back(absl::StrCat(int(st)));
    sql += absl::StrCat(" AND state IN (", absl::StrJoin(s, ","), ")");
  }
  sql += " ORDER BY seq LIMIT ?3";
  std::lock_guard<std::mutex> lock(mu_);
  Stmt q(db_, sql.c_str());
  if (!q.ok()) return q.Error("prepare");
  q.Int(1, after);
  if (owner) q.Text(2, *owner);
  q.Int(3, page_size + 1);
  JobPage page;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    if (int(page.jobs.size()) == page_size) {
      page.next_page_token = PageToken(page.jobs.back().job.job_id());
      break;
    }
    auto j = RowToJob(q, 1, 2);
    if (!j.ok()) return j.status();
    page.jobs.push_back(*std::move(j));
  }
  if (rc != SQLITE_DONE && rc != SQLITE_ROW) return q.Error("list jobs");
  return page;
}

absl::Status SqliteJobStore::DeleteJob(const std::string& job_id) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (absl::Status s = Exec("BEGIN IMMEDIATE"); !s.ok()) return s;
    Stmt de(db_, "DELETE FROM events WHERE job_id = ?1");
    de.Text(1, job_id);
    Stmt dj(db_, "DELETE FROM jobs WHERE job_id = ?1");
    dj.Text(1, job_id);
    if (!de.ok() || de.Step() != SQLITE_DONE || !dj.ok() || dj.Step() != SQLITE_DONE) {
      absl::Status s = dj.Error("delete job");
      Exec("ROLLBACK").IgnoreError();
      return s;
    }
    if (absl::Status s = Exec("COMMIT"); !s.ok()) return s;
  }
  if (SafeName(job_id)) {
    std::error_code ec;
    fs::remove_all(fs::path(dir_) / "blobs" / job_id, ec);
    if (ec) return absl::InternalError(absl::StrCat("job '", job_id, "': removing files: ", ec.message()));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> SqliteJobStore::BlobPath(const std::string& job_id,
                                                     const std::string& name) const {
  if (!SafeName(job_id) || !SafeName(name))
    return absl::InvalidArgumentError(absl::StrCat("bad blob name '", job_id, "/", name, "'"));
  return (fs::path(dir_) / "blobs" / job_id / name).string();
}

absl::Status SqliteJobStore::PutBlob(const std::string& job_id, const std::string& name,
                                     const std::string& data) {
  auto path = BlobPath(job_id, name);
  if (!path.ok()) return path.status();
  const fs::path dir = fs::path(*path).parent_path();
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return absl::InternalError(absl::StrCat(dir.string(), ": ", ec.message()));
  ::chmod(dir.c_str(), 0700);
  const std::string tmp = *path + ".tmp";
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) return absl::InternalError(absl::StrCat(tmp, ": open: ", std::strerror(errno)));
  // On any failure the temporary is closed and removed: a full disk leaves nothing behind.
  auto fail = [&](const char* what, int err) {
    if (fd >= 0) ::close(fd);
    ::unlink(tmp.c_str());
    const std::string msg = absl::StrCat("storing ", job_id, "/", name, ": ", what, ": ", std::strerror(err));
    return err == ENOSPC || err == EDQUOT || err == EFBIG
               ? absl::ResourceExhaustedError(msg)
               : absl::InternalError(msg);
  };
  size_t off = 0;
  while (off < data.size()) {
    ssize_t n = ::write(fd, data.data() + off, data.size() - off);
    if (n < 0) {
      if (errno == EINTR) continue;
      return fail("write", errno);
    }
    off += size_t(n);
  }
  if (::fsync(fd) != 0) return fail("fsync", errno);
  const int rc = ::close(fd);
  fd = -1;
  if (rc != 0) return fail("close", errno);
  if (::rename(tmp.c_str(), path->c_str()) != 0) return fail("rename", errno);
  return FsyncPath(dir.string(), true);
}

absl::StatusOr<std::string> SqliteJobStore::GetBlob(const std::string& job_id,
                                                    const std::string& name) {
  auto path = BlobPath(job_id, name);
  if (!path.ok()) return path.status();
  std::ifstream in(*path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(*path, ": no such file"));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return absl::DataLossError(absl::StrCat(*path, ": read error"));
  return std::move(ss).str();
}

absl::Status SqliteJobStore::DeleteBlob(const std::string& job_id, const std::string& name) {
  auto path = BlobPath(job_id, name);
  if (!path.ok()) return path.status();
  if (::unlink(path->c_str()) != 0 && errno != ENOENT)
    return absl::InternalError(absl::StrCat(*path, ": unlink: ", std::strerror(errno)));
  return absl::OkStatus();
}

absl::StatusOr<TenantUsage> SqliteJobStore::Usage(const std::string& owner) {
  TenantUsage u;
  std::vector<std::string> ids;
  {
    std::lock_guard<std::mutex> lock(mu_);
    Stmt q(db_, "SELECT job_id, state FROM jobs WHERE owner = ?1");
    if (!q.ok()) return q.Error("prepare");
    q.Text(1, owner);
    int rc;
    while ((rc = q.Step()) == SQLITE_ROW) {
      ids.push_back(q.ColText(0));
      const int64_t st = q.ColInt(1);
      if (st == v1::QUEUED || st == v1::RUNNING) ++u.active;
    }
    if (rc != SQLITE_DONE) return q.Error("usage");
  }
  u.jobs = int64_t(ids.size());
  // The meshes' sizes from the files themselves (what the disk holds).
  for (const std::string& id : ids)
    for (const char* name : {"input", "result"}) {
      auto path = BlobPath(id, name);
      struct stat st;
      if (path.ok() && ::stat(path->c_str(), &st) == 0) u.bytes += int64_t(st.st_size);
    }
  return u;
}

absl::StatusOr<int> SqliteJobStore::RemoveUnreferencedBlobs() {
  std::error_code ec;
  std::vector<std::string> orphans;
  for (const auto& entry : fs::directory_iterator(fs::path(dir_) / "blobs", ec)) {
    const std::string id = entry.path().filename().string();
    auto j = GetJob(id);
    if (absl::IsNotFound(j.status())) orphans.push_back(id);
    else if (!j.ok()) return j.status();
  }
  if (ec) return absl::InternalError(absl::StrCat(dir_, "/blobs: ", ec.message()));
  for (const std::string& id : orphans) {
    fs::remove_all(fs::path(dir_) / "blobs" / id, ec);
    if (ec) return absl::InternalError(absl::StrCat(dir_, "/blobs/", id, ": ", ec.message()));
  }
  return int(orphans.size());
}

}  // namespace tetflow::server
