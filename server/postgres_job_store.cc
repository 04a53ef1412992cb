#include "server/postgres_job_store.h"

#include <endian.h>
#include <fcntl.h>
#include <libpq-fe.h>
#include <poll.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstring>
#include <thread>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "server/store_keys.h"

namespace tetflow::server {
namespace {

// A statement parameter: text-format numbers, binary strings and bytea.
struct Param {
  std::string value;
  bool binary;
};
Param Bin(std::string s) { return {std::move(s), true}; }
Param Num(int64_t v) { return {absl::StrCat(v), false}; }

int64_t Millis(absl::Duration d) { return std::max<int64_t>(1, absl::ToInt64Milliseconds(d)); }

// Every schema object of version 1 (created in one transaction, under the advisory lock).
constexpr char kSchemaV1[] = R"sql(
CREATE TABLE jobs (
  seq BIGSERIAL PRIMARY KEY,
  job_id TEXT NOT NULL UNIQUE,
  owner TEXT NOT NULL,
  request_id TEXT NOT NULL,
  state INTEGER NOT NULL,
  data BYTEA NOT NULL,
  fingerprint TEXT NOT NULL DEFAULT '',
  lease_owner TEXT,
  lease_expires TIMESTAMPTZ,
  cancel_requested BOOLEAN NOT NULL DEFAULT false);
CREATE UNIQUE INDEX jobs_request ON jobs (owner, request_id) WHERE request_id <> '';
CREATE INDEX jobs_owner_state ON jobs (owner, state, seq);
CREATE INDEX jobs_state_seq ON jobs (state, seq);
CREATE TABLE events (
  job_id TEXT NOT NULL REFERENCES jobs (job_id) ON DELETE CASCADE,
  seq BIGINT NOT NULL,
  data BYTEA NOT NULL,
  PRIMARY KEY (job_id, seq));
CREATE TABLE blobs (
  job_id TEXT NOT NULL,
  name TEXT NOT NULL,
  chunk INTEGER NOT NULL,
  data BYTEA NOT NULL,
  created TIMESTAMPTZ NOT NULL DEFAULT now(),
  PRIMARY KEY (job_id, name, chunk));
)sql";

// Any number that names this store's migrations (pg_advisory_xact_lock's key).
constexpr int64_t kMigrationLock = 0x7465746666c6f77;

constexpr char kJobColumns[] = "owner, data, fingerprint";

// The channel of every change; the payload is "job_id sequence state" (job ids have no spaces).
constexpr char kChannel[] = "tetflow_events";

}  // namespace

bool IsPostgresConninfo(const std::string& store) {
  return absl::StartsWith(store, "postgresql://") || absl::StartsWith(store, "postgres://") ||
         absl::StrContains(store, '=');
}

// A PGresult freed on scope exit.
class PostgresJobStore::Result {
 public:
  explicit Result(PGresult* r) : r_(r) {}
  Result(Result&& o) noexcept : r_(std::exchange(o.r_, nullptr)) {}
  Result& operator=(Result&& o) noexcept {
    std::swap(r_, o.r_);
    return *this;
  }
  ~Result() { PQclear(r_); }
  int rows() const { return PQntuples(r_); }
  bool null(int r, int c) const { return PQgetisnull(r_, r, c); }
  std::string bytes(int r, int c) const {
    return std::string(PQgetvalue(r_, r, c), size_t(PQgetlength(r_, r, c)));
  }
  // A BIGINT column (binary: 8 bytes, big-endian).
  int64_t int64(int r, int c) const {
    uint64_t v = 0;
    if (PQgetlength(r_, r, c) == 8) std::memcpy(&v, PQgetvalue(r_, r, c), 8);
    return int64_t(be64toh(v));
  }
  bool boolean(int r, int c) const { return PQgetlength(r_, r, c) == 1 && PQgetvalue(r_, r, c)[0] != 0; }
  absl::StatusOr<StoredJob> job(int r, int first_col) const {
    StoredJob j;
    j.owner = bytes(r, first_col);
    j.fingerprint = bytes(r, first_col + 2);
    if (!j.job.ParseFromString(bytes(r, first_col + 1)))
      return absl::DataLossError("job store: unreadable job record");
    return j;
  }

 private:
  PGresult* r_;
};

namespace {

absl::StatusOr<pg_conn*> Connect(const std::string& conninfo) {
  // connect_timeout first: the connection string given may override it.
  const char* keys[] = {"connect_timeout", "application_name", "dbname", nullptr};
  const char* values[] = {"10", "tetflow-server", conninfo.c_str(), nullptr};
  pg_conn* conn = PQconnectdbParams(keys, values, /*expand_dbname=*/1);
  if (conn == nullptr) return absl::ResourceExhaustedError("PostgreSQL job store: out of memory");
  if (PQstatus(conn) != CONNECTION_OK) {
    std::string msg(absl::StripTrailingAsciiWhitespace(PQerrorMessage(conn)));
    PQfinish(conn);
    return absl::UnavailableError(absl::StrCat("PostgreSQL job store: cannot connect: ", msg));
  }
  return conn;
}

}  // namespace

class PostgresJobStore::Borrowed {
 public:
  explicit Borrowed(PostgresJobStore* s) : s_(s) {
    std::unique_lock<std::mutex> lock(s_->pool_mu_);
    s_->pool_cv_.wait(lock, [&] { return !s_->idle_.empty(); });
    c_ = s_->idle_.back();
    s_->idle_.pop_back();
  }
  ~Borrowed() {
    std::lock_guard<std::mutex> lock(s_->pool_mu_);
    s_->idle_.push_back(c_);
    s_->pool_cv_.notify_one();
  }
  Borrowed(const Borrowed&) = delete;
  Borrowed& operator=(const Borrowed&) = delete;
  pg_conn* get() const { return c_; }

 private:
  PostgresJobStore* s_;
  pg_conn* c_;
};

absl::StatusOr<std::unique_ptr<PostgresJobStore>> PostgresJobStore::Open(const std::string& conninfo,
                                                                         int connections) {
  auto first = Connect(conninfo);
  if (!first.ok()) return first.status();
  pg_conn* conn = *first;
  const char* host = PQhost(conn);
  std::string where = absl::StrCat("PostgreSQL database '", PQdb(conn), "' on ",
                                   host && host[0] == '/' ? absl::StrCat("socket ", host)
                                                          : absl::StrCat(host ? host : "?", ":", PQport(conn)));
  std::unique_ptr<PostgresJobStore> s(new PostgresJobStore(conninfo, std::move(where)));
  s->all_.push_back(conn);
  if (absl::Status m = s->Migrate(conn); !m.ok()) return m;
  for (int i = 1; i < std::max(1, connections); ++i) {
    auto c = Connect(conninfo);
    if (!c.ok()) return c.status();
    s->all_.push_back(*c);
  }
  s->idle_ = s->all_;
  return s;
}

PostgresJobStore::~PostgresJobStore() {
  for (pg_conn* c : all_) PQfinish(c);
}

namespace {

absl::Status ResultError(pg_conn* conn, const PGresult* r, const std::string& where, const char* what);

// Runs `sql` on `conn` with `params`; binary results. SQLSTATE class 23 (integrity) is told
// apart, so that callers can say "already there" or "gone".
absl::StatusOr<PGresult*> Exec(pg_conn* conn, const std::string& where, const char* what,
                               const char* sql, const std::vector<Param>& params) {
  if (PQstatus(conn) != CONNECTION_OK) PQreset(conn);  // a restarted database, a dropped link
  if (PQstatus(conn) != CONNECTION_OK)
    return absl::UnavailableError(absl::StrCat("job store (", where, "): ", what, ": not connected: ",
                                               absl::StripTrailingAsciiWhitespace(PQerrorMessage(conn))));
  std::vector<const char*> vals;
  std::vector<int> lens, fmts;
  for (const Param& p : params) {
    vals.push_back(p.value.c_str());
    lens.push_back(int(p.value.size()));
    fmts.push_back(p.binary ? 1 : 0);
  }
  PGresult* r = params.empty() ? PQexecParams(conn, sql, 0, nullptr, nullptr, nullptr, nullptr, 1)
                               : PQexecParams(conn, sql, int(params.size()), nullptr, vals.data(),
                                              lens.data(), fmts.data(), 1);
  const ExecStatusType st = r ? PQresultStatus(r) : PGRES_FATAL_ERROR;
  if (st == PGRES_COMMAND_OK || st == PGRES_TUPLES_OK) return r;
  absl::Status s = ResultError(conn, r, where, what);
  PQclear(r);
  return s;
}

// The error of a failed statement (`r` may be null).
absl::Status ResultError(pg_conn* conn, const PGresult* r, const std::string& where, const char* what) {
  const char* state = r ? PQresultErrorField(r, PG_DIAG_SQLSTATE) : nullptr;
  const std::string code = state ? state : "";
  const std::string msg = absl::StrCat(
      "job store (", where, "): ", what, ": ",
      absl::StripTrailingAsciiWhitespace(r ? PQresultErrorMessage(r) : PQerrorMessage(conn)));
  if (code == "23505") return absl::AlreadyExistsError(msg);
  if (code == "23503") return absl::NotFoundError(msg);
  if (PQstatus(conn) != CONNECTION_OK || absl::StartsWith(code, "08")) return absl::UnavailableError(msg);
  return absl::InternalError(msg);
}

}  // namespace

// The statements below go through this: one call, one statement (an implicit transaction).
#define TETFLOW_PG_RUN(var, what, sql, ...)                                \
  auto var##_r = Exec(conn_, where_, what, sql, std::vector<Param>{__VA_ARGS__}); \
  if (!var##_r.ok()) return var##_r.status();                             \
  Result var(*var##_r)

absl::Status PostgresJobStore::Migrate(pg_conn* conn_) {
  auto step = [&](const char* what, const char* sql, std::vector<Param> p = {}) -> absl::Status {
    auto r = Exec(conn_, where_, what, sql, p);
    if (!r.ok()) return r.status();
    PQclear(*r);
    return absl::OkStatus();
  };
  auto rollback = [&](absl::Status s) {
    step("rollback", "ROLLBACK").IgnoreError();
    return s;
  };
  if (auto s = step("settings", "SET client_min_messages = warning"); !s.ok()) return s;
  if (auto s = step("begin", "BEGIN"); !s.ok()) return s;
  if (auto s = step("migration lock", "SELECT pg_advisory_xact_lock($1::bigint)", {Num(kMigrationLock)}); !s.ok())
    return rollback(s);
  if (auto s = step("schema version table", "CREATE TABLE IF NOT EXISTS tetflow_schema (version INTEGER NOT NULL)");
      !s.ok())
    return rollback(s);
  auto v = Exec(conn_, where_, "schema version", "SELECT max(version)::bigint FROM tetflow_schema", {});
  if (!v.ok()) return rollback(v.status());
  Result vr(*v);
  const int64_t version = vr.null(0, 0) ? 0 : vr.int64(0, 0);
  if (version > kSchemaVersion)
    return rollback(absl::FailedPreconditionError(absl::StrCat(
        where_, " has tetflow schema version ", version, ", newer than this server's (", kSchemaVersion,
        "): upgrade this server")));
  if (version < 1) {
    // One statement each (the extended protocol takes one at a time).
    for (absl::string_view stmt : absl::StrSplit(kSchemaV1, ';')) {
      const std::string sql(absl::StripAsciiWhitespace(stmt));
      if (sql.empty()) continue;
      if (auto s = step("creating the schema", sql.c_str()); !s.ok()) return rollback(s);
    }
    if (auto s = step("schema version", "INSERT INTO tetflow_schema (version) VALUES ($1::integer)",
                      {Num(kSchemaVersion)});
        !s.ok())
      return rollback(s);
  }
  return step("commit", "COMMIT");
}

absl::StatusOr<int> PostgresJobStore::SchemaVersion() {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(r, "schema version", "SELECT max(version)::bigint FROM tetflow_schema");
  return r.null(0, 0) ? 0 : int(r.int64(0, 0));
}

absl::StatusOr<StoredJob> PostgresJobStore::CreateJob(const StoredJob& job, bool* created) {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  *created = false;
  // Held by "submitting" until the submit event is stored (which clears the lease): no server
  // claims a job whose first event is still being written. A submitter that dies there leaves
  // a job that becomes claimable when this expires.
  TETFLOW_PG_RUN(ins, "insert job",
                 "INSERT INTO jobs (job_id, owner, request_id, state, data, fingerprint, lease_owner, lease_expires) "
                 "VALUES ($1::text, $2::text, $3::text, $4::integer, $5::bytea, $6::text, 'submitting', "
                 "now() + interval '60 seconds') ON CONFLICT DO NOTHING RETURNING job_id",
                 Bin(job.job.job_id()), Bin(job.owner), Bin(job.job.request_id()), Num(job.job.state()),
                 Bin(job.job.SerializeAsString()), Bin(job.fingerprint));
  if (ins.rows() == 1) {
    *created = true;
    return job;
  }
  // A conflict: the same (owner, request_id), perhaps submitted to another server just now.
  if (!job.job.request_id().empty()) {
    TETFLOW_PG_RUN(q, "find job",
                   absl::StrCat("SELECT ", kJobColumns, " FROM jobs WHERE owner = $1::text AND request_id = $2::text").c_str(),
                   Bin(job.owner), Bin(job.job.request_id()));
    if (q.rows() == 1) return q.job(0, 0);
  }
  return absl::AlreadyExistsError(absl::StrCat("job '", job.job.job_id(), "' already exists"));
}

absl::StatusOr<StoredJob> PostgresJobStore::GetJob(const std::string& job_id) {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(q, "get job", "SELECT owner, data, fingerprint FROM jobs WHERE job_id = $1::text", Bin(job_id));
  if (q.rows() == 0) return absl::NotFoundError(absl::StrCat("job '", job_id, "' not found"));
  return q.job(0, 0);
}

absl::StatusOr<StoredJob> PostgresJobStore::FindByRequestId(const std::string& owner,
                                                            const std::string& request_id) {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(q, "find job",
                 "SELECT owner, data, fingerprint FROM jobs WHERE owner = $1::text AND request_id = $2::text",
                 Bin(owner), Bin(request_id));
  if (q.rows() == 0) return absl::NotFoundError(absl::StrCat("no job with request_id '", request_id, "'"));
  return q.job(0, 0);
}

absl::Status PostgresJobStore::UpdateJob(const StoredJob& job) {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(up, "update job",
                 "UPDATE jobs SET state = $2::integer, data = $3::bytea WHERE job_id = $1::text RETURNING job_id",
                 Bin(job.job.job_id()), Num(job.job.state()), Bin(job.job.SerializeAsString()));
  if (up.rows() != 1)
    return absl::NotFoundError(absl::StrCat("job '", job.job.job_id(), "' not found (deleted?)"));
  return absl::OkStatus();
}

namespace {

// The event and, with it, the job's record: one statement, so one transaction (or a part of
// the caller's). A lease lives while the job is RUNNING (or claimed and still QUEUED): storing
// QUEUED (a re-queue, the submit event) or a terminal state frees it. A cancel request
// outlives a re-queue (its next server cancels it at once) and ends with the job.
absl::Status StoreEvent(pg_conn* conn, const std::string& where, const v1::JobEvent& event, const StoredJob* job) {
  absl::StatusOr<PGresult*> r;
  if (job == nullptr) {
    r = Exec(conn, where, "insert event",
             "INSERT INTO events (job_id, seq, data) VALUES ($1::text, $2::bigint, $3::bytea)",
             {Bin(event.job_id()), Num(event.sequence()), Bin(event.SerializeAsString())});
  } else {
    r = Exec(conn, where, "store event",
             "WITH ev AS (INSERT INTO events (job_id, seq, data) VALUES ($1::text, $2::bigint, $3::bytea) "
             "RETURNING job_id), "
             "up AS (UPDATE jobs SET state = $4::integer, data = $5::bytea, "
             " lease_owner = CASE WHEN $4::integer = $6::integer THEN lease_owner END, "
             " lease_expires = CASE WHEN $4::integer = $6::integer THEN lease_expires END, "
             " cancel_requested = cancel_requested AND $4::integer IN ($6::integer, $7::integer) "
             "FROM ev WHERE jobs.job_id = ev.job_id RETURNING jobs.job_id) "
             "SELECT job_id FROM up",
             {Bin(event.job_id()), Num(event.sequence()), Bin(event.SerializeAsString()), Num(job->job.state()),
              Bin(job->job.SerializeAsString()), Num(v1::RUNNING), Num(v1::QUEUED)});
  }
  if (!r.ok()) {
    if (absl::IsAlreadyExists(r.status()))
      return absl::AbortedError(absl::StrCat("job '", event.job_id(), "': event ", event.sequence(),
                                             " was stored by another server meanwhile (the job was taken over)"));
    if (absl::IsNotFound(r.status()))
      return absl::NotFoundError(absl::StrCat("job '", event.job_id(), "' not found (deleted?)"));
    return r.status();
  }
  const int rows = PQntuples(*r);
  PQclear(*r);
  if (job != nullptr && rows != 1)
    return absl::NotFoundError(absl::StrCat("job '", event.job_id(), "' not found (deleted?)"));
  return absl::OkStatus();
}

// Tells the listening servers about a committed change. In a transaction of its own, after the
// change's: a NOTIFY in the change's transaction would hold PostgreSQL's notification lock
// through that commit's WAL flush, serialising every server's commits; this one writes no WAL
// of its own and commits without waiting for a flush. A notification lost in between (the
// server dies) is made up by the watchers' safety-net read.
void Notify(pg_conn* conn, const std::string& where, const std::string& job_id, int64_t seq, int state) {
  auto r = Exec(conn, where, "notify", "SELECT pg_notify('tetflow_events', $1::text)",
                {Bin(absl::StrCat(job_id, " ", seq, " ", state))});
  if (r.ok()) PQclear(*r);
}

}  // namespace

absl::Status PostgresJobStore::AppendEvent(const v1::JobEvent& event, const StoredJob* job) {
  Borrowed held(this);
  absl::Status s = StoreEvent(held.get(), where_, event, job);
  if (s.ok()) Notify(held.get(), where_, event.job_id(), event.sequence(), job ? int(job->job.state()) : 0);
  return s;
}

absl::Status PostgresJobStore::AppendEventAndPublish(const v1::JobEvent& event, const StoredJob& job,
                                                     const std::string& staged, const std::string& name) {
  const std::string& id = job.job.job_id();
  if (!SafeName(id) || !SafeName(staged) || !SafeName(name))
    return absl::InvalidArgumentError(absl::StrCat("bad blob name '", id, "/", staged, "' or '", name, "'"));
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  auto step = [&](const char* what, const char* sql, std::vector<Param> p, int* rows = nullptr) -> absl::Status {
    auto r = Exec(conn_, where_, what, sql, p);
    if (!r.ok()) return r.status();
    if (rows) *rows = PQntuples(*r);
    PQclear(*r);
    return absl::OkStatus();
  };
  if (auto s = step("store outcome", "BEGIN", {}); !s.ok()) return s;
  auto fail = [&](absl::Status s) {
    step("rollback", "ROLLBACK", {}).IgnoreError();
    return s;
  };
  // The event first: a stale writer collides on its sequence here, before any blob is touched.
  if (auto s = StoreEvent(conn_, where_, event, &job); !s.ok()) return fail(s);
  if (auto s = step("store outcome", "DELETE FROM blobs WHERE job_id = $1::text AND name = $2::text",
                    {Bin(id), Bin(name)});
      !s.ok())
    return fail(s);
  int renamed = 0;
  if (auto s = step("store outcome",
                    "UPDATE blobs SET name = $3::text WHERE job_id = $1::text AND name = $2::text RETURNING chunk",
                    {Bin(id), Bin(staged), Bin(name)}, &renamed);
      !s.ok())
    return fail(s);
  if (renamed == 0)
    return fail(absl::FailedPreconditionError(
        absl::StrCat("job '", id, "': no stored ", staged, " to publish as its ", name)));
  if (auto s = step("store outcome", "COMMIT", {}); !s.ok()) return fail(s);
  Notify(conn_, where_, id, event.sequence(), int(job.job.state()));
  return absl::OkStatus();
}

absl::StatusOr<std::vector<v1::JobEvent>> PostgresJobStore::ReadEvents(const std::string& job_id,
                                                                        int64_t after_sequence, int limit) {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(q, "read events",
                 "SELECT data FROM events WHERE job_id = $1::text AND seq > $2::bigint ORDER BY seq LIMIT $3::bigint",
                 Bin(job_id), Num(after_sequence), Num(limit));
  std::vector<v1::JobEvent> out(size_t(q.rows()));
  for (int i = 0; i < q.rows(); ++i)
    if (!out[size_t(i)].ParseFromString(q.bytes(i, 0))) return absl::DataLossError("job store: unreadable event");
  return out;
}

absl::StatusOr<JobPage> PostgresJobStore::ListJobs(const std::optional<std::string>& owner,
                                                   const std::vector<v1::JobState>& states,
                                                   const std::string& page_token, int page_size) {
  // A page token (store_keys.h) is resolved within the caller's own jobs.
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  int64_t after = 0;
  if (!page_token.empty()) {
    std::string last_id;
    if (absl::Status s = DecodePageToken(page_token, &last_id); !s.ok()) return s;
    TETFLOW_PG_RUN(q, "list jobs",
                   "SELECT seq FROM jobs WHERE job_id = $1::text AND ($2::text = '\x01' OR owner = $2::text)",
                   Bin(last_id), Bin(owner ? *owner : std::string("\x01")));
    if (q.rows() != 1) return BadPageToken(page_token);
    after = q.int64(0, 0);
  }
  std::string sql = "SELECT seq, owner, data, fingerprint FROM jobs WHERE seq > $1::bigint";
  std::vector<Param> params = {Num(after), Num(page_size + 1)};
  if (owner) {
    sql += " AND owner = $3::text";
    params.push_back(Bin(*owner));
  }
  if (!states.empty()) {
    std::vector<std::string> s;
    for (v1::JobState st : states) s.push_back(absl::StrCat(int(st)));
    sql += absl::StrCat(" AND state IN (", absl::StrJoin(s, ","), ")");
  }
  sql += " ORDER BY seq LIMIT $2::bigint";
  auto r = Exec(conn_, where_, "list jobs", sql.c_str(), params);
  if (!r.ok()) return r.status();
  Result q(*r);
  JobPage page;
  for (int i = 0; i < q.rows(); ++i) {
    if (int(page.jobs.size()) == page_size) {
      page.next_page_token = PageToken(page.jobs.back().job.job_id());
      break;
    }
    auto j = q.job(i, 1);
    if (!j.ok()) return j.status();
    page.jobs.push_back(*std::move(j));
  }
  return page;
}

absl::Status PostgresJobStore::DeleteJob(const std::string& job_id) {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  // Events go with the job (ON DELETE CASCADE); blobs in the same statement.
  TETFLOW_PG_RUN(d, "delete job",
                 "WITH b AS (DELETE FROM blobs WHERE job_id = $1::text), "
                 "j AS (DELETE FROM jobs WHERE job_id = $1::text RETURNING job_id) "
                 "SELECT job_id FROM j",
                 Bin(job_id));
  if (d.rows() > 0) Notify(conn_, where_, job_id, StoreChange::kDeleted, 0);
  return absl::OkStatus();
}

absl::Status PostgresJobStore::PutBlob(const std::string& job_id, const std::string& name,
                                       const std::string& data) {
  if (!SafeName(job_id) || !SafeName(name))
    return absl::InvalidArgumentError(absl::StrCat("bad blob name '", job_id, "/", name, "'"));
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  auto step = [&](const char* what, const char* sql, std::vector<Param> p) -> absl::Status {
    auto r = Exec(conn_, where_, what, sql, p);
    if (!r.ok()) return r.status();
    PQclear(*r);
    return absl::OkStatus();
  };
  // One transaction: a reader sees the old chunks or all the new ones, never a mix.
  if (auto s = step("store mesh", "BEGIN", {}); !s.ok()) return s;
  auto fail = [&](absl::Status s) {
    step("rollback", "ROLLBACK", {}).IgnoreError();
    return absl::Status(s.code(), absl::StrCat("storing ", job_id, "/", name, ": ", s.message()));
  };
  if (auto s = step("store mesh", "DELETE FROM blobs WHERE job_id = $1::text AND name = $2::text",
                    {Bin(job_id), Bin(name)});
      !s.ok())
    return fail(s);
  size_t off = 0;
  int chunk = 0;
  do {
    const size_t n = std::min(kChunkBytes, data.size() - off);
    if (auto s = step("store mesh",
                      "INSERT INTO blobs (job_id, name, chunk, data) VALUES ($1::text, $2::text, $3::integer, $4::bytea)",
                      {Bin(job_id), Bin(name), Num(chunk), Bin(data.substr(off, n))});
        !s.ok())
      return fail(s);
    off += n;
    ++chunk;
  } while (off < data.size());
  if (auto s = step("store mesh", "COMMIT", {}); !s.ok()) return fail(s);
  return absl::OkStatus();
}

absl::StatusOr<std::string> PostgresJobStore::GetBlob(const std::string& job_id, const std::string& name) {
  if (!SafeName(job_id) || !SafeName(name))
    return absl::InvalidArgumentError(absl::StrCat("bad blob name '", job_id, "/", name, "'"));
  std::string out;
  {
    // The size first (octet_length does not read the chunks), so that the string is allocated
    // once: appending with doubling would hold up to twice the mesh while it grows.
    Borrowed held(this);
    pg_conn* const conn_ = held.get();
    TETFLOW_PG_RUN(q, "mesh size",
                   "SELECT coalesce(sum(octet_length(data)), 0)::bigint FROM blobs WHERE job_id = $1::text AND name = $2::text",
                   Bin(job_id), Bin(name));
    out.reserve(size_t(std::max<int64_t>(0, q.int64(0, 0))));
  }
  absl::Status s = ReadBlob(job_id, name, [&](absl::string_view chunk) {
    out.append(chunk.data(), chunk.size());
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return out;
}

absl::Status PostgresJobStore::ReadBlob(const std::string& job_id, const std::string& name,
                                        const std::function<absl::Status(absl::string_view)>& sink) {
  if (!SafeName(job_id) || !SafeName(name))
    return absl::InvalidArgumentError(absl::StrCat("bad blob name '", job_id, "/", name, "'"));
  Borrowed held(this);
  pg_conn* const conn = held.get();
  if (PQstatus(conn) != CONNECTION_OK) PQreset(conn);
  const char* what = "read mesh";
  const char* vals[] = {job_id.c_str(), name.c_str()};
  const int lens[] = {int(job_id.size()), int(name.size())}, fmts[] = {1, 1};
  if (PQsendQueryParams(conn,
                        "SELECT data, chunk::bigint FROM blobs WHERE job_id = $1::text AND name = $2::text ORDER BY chunk",
                        2, nullptr, vals, lens, fmts, 1) != 1)
    return ResultError(conn, nullptr, where_, what);
  PQsetSingleRowMode(conn);
  // Every result is read, also after an error or a refusal of the sink: the connection goes
  // back to the pool idle.
  absl::Status s;
  int64_t next = 0;
  while (PGresult* r = PQgetResult(conn)) {
    Result row(r);
    const ExecStatusType st = PQresultStatus(r);
    if (st == PGRES_TUPLES_OK) continue;  // the end
    if (!s.ok()) continue;
    if (st != PGRES_SINGLE_TUPLE) {
      s = ResultError(conn, r, where_, what);
    } else if (row.int64(0, 1) != next) {
      s = absl::DataLossError(absl::StrCat("job '", job_id, "': stored ", name, " lacks chunk ", next));
    } else {
      ++next;
      s = sink(absl::string_view(PQgetvalue(r, 0, 0), size_t(PQgetlength(r, 0, 0))));
    }
  }
  if (s.ok() && next == 0) return absl::NotFoundError(absl::StrCat("job '", job_id, "' has no stored ", name));
  return s;
}

absl::Status PostgresJobStore::DeleteBlob(const std::string& job_id, const std::string& name) {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(d, "delete mesh", "DELETE FROM blobs WHERE job_id = $1::text AND name = $2::text", Bin(job_id),
                 Bin(name));
  return absl::OkStatus();
}

absl::StatusOr<TenantUsage> PostgresJobStore::Usage(const std::string& owner) {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(q, "usage",
                 "SELECT count(*)::bigint, (count(*) FILTER (WHERE state IN ($2::integer, $3::integer)))::bigint, "
                 "(SELECT coalesce(sum(octet_length(b.data)), 0)::bigint FROM blobs b "
                 "  WHERE b.job_id IN (SELECT job_id FROM jobs WHERE owner = $1::text)) "
                 "FROM jobs WHERE owner = $1::text",
                 Bin(owner), Num(v1::QUEUED), Num(v1::RUNNING));
  TenantUsage u;
  u.jobs = q.int64(0, 0);
  u.active = q.int64(0, 1);
  u.bytes = q.int64(0, 2);
  return u;
}

absl::StatusOr<int> PostgresJobStore::RemoveUnreferencedBlobs() {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(d, "removing unreferenced meshes",
                 "WITH d AS (DELETE FROM blobs b WHERE b.created < now() - interval '1 hour' AND NOT EXISTS "
                 "(SELECT 1 FROM jobs j WHERE j.job_id = b.job_id) RETURNING b.job_id) "
                 "SELECT count(DISTINCT job_id)::bigint FROM d");
  return int(d.int64(0, 0));
}

absl::StatusOr<std::string> PostgresJobStore::ClaimNext(const std::string& server_id, absl::Duration lease) {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  // SKIP LOCKED: servers claiming at once take different jobs instead of queueing on one row.
  TETFLOW_PG_RUN(q, "claim a job",
                 "UPDATE jobs SET lease_owner = $1::text, lease_expires = now() + $2::bigint * interval '1 millisecond' "
                 "WHERE seq = (SELECT seq FROM jobs WHERE state = $3::integer AND "
                 "  (lease_expires IS NULL OR lease_expires < now()) ORDER BY seq LIMIT 1 FOR UPDATE SKIP LOCKED) "
                 "RETURNING job_id",
                 Bin(server_id), Num(Millis(lease)), Num(v1::QUEUED));
  return q.rows() == 1 ? q.bytes(0, 0) : std::string();
}

absl::StatusOr<std::vector<HeldLease>> PostgresJobStore::RenewLeases(const std::string& server_id,
                                                                     absl::Duration lease) {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(q, "renew leases",
                 "UPDATE jobs SET lease_expires = now() + $2::bigint * interval '1 millisecond' "
                 "WHERE lease_owner = $1::text AND state IN ($3::integer, $4::integer) "
                 "RETURNING job_id, cancel_requested",
                 Bin(server_id), Num(Millis(lease)), Num(v1::QUEUED), Num(v1::RUNNING));
  std::vector<HeldLease> out(size_t(q.rows()));
  for (int i = 0; i < q.rows(); ++i) out[size_t(i)] = {q.bytes(i, 0), q.boolean(i, 1)};
  return out;
}

absl::Status PostgresJobStore::ReleaseLease(const std::string& job_id, const std::string& server_id) {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(q, "release lease",
                 "UPDATE jobs SET lease_expires = now() - interval '1 millisecond' "
                 "WHERE job_id = $1::text AND lease_owner = $2::text",
                 Bin(job_id), Bin(server_id));
  return absl::OkStatus();
}

absl::StatusOr<std::vector<std::string>> PostgresJobStore::ExpiredLeases() {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(q, "expired leases",
                 "SELECT job_id FROM jobs WHERE state = $1::integer AND (lease_expires IS NULL OR lease_expires < now()) "
                 "ORDER BY seq",
                 Num(v1::RUNNING));
  std::vector<std::string> out;
  for (int i = 0; i < q.rows(); ++i) out.push_back(q.bytes(i, 0));
  return out;
}

absl::Status PostgresJobStore::RequestCancel(const std::string& job_id) {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(q, "request cancel", "UPDATE jobs SET cancel_requested = true WHERE job_id = $1::text",
                 Bin(job_id));
  return absl::OkStatus();
}

// Key spaces of the advisory locks (the two-int form: apart from kMigrationLock): tenants (by
// the hash of their name) and the queue.
constexpr int kTenantLockSpace = 0x7466;
constexpr int kQueueLockSpace = 0x7471;

class PostgresJobStore::AdvisoryLock : public StoreLock {
 public:
  AdvisoryLock(PostgresJobStore* s, int space, std::string key)
      : held_(s), where_(s->where_), space_(space), key_(std::move(key)) {}
  absl::Status Take(const char* what) {
    auto r = Exec(held_.get(), where_, what, "SELECT pg_advisory_lock($1::integer, hashtext($2::text))",
                  {Num(space_), Bin(key_)});
    if (!r.ok()) return r.status();
    PQclear(*r);
    taken_ = true;
    return absl::OkStatus();
  }
  ~AdvisoryLock() override {
    if (!taken_) return;
    auto r = Exec(held_.get(), where_, "unlock", "SELECT pg_advisory_unlock($1::integer, hashtext($2::text))",
                  {Num(space_), Bin(key_)});
    if (r.ok()) PQclear(*r);
    // A failed unlock means a lost connection, which released the lock with the session.
  }

 private:
  Borrowed held_;
  const std::string where_;
  const int space_;
  const std::string key_;
  bool taken_ = false;
};

absl::StatusOr<std::unique_ptr<StoreLock>> PostgresJobStore::LockTenant(const std::string& owner) {
  auto lock = std::make_unique<AdvisoryLock>(this, kTenantLockSpace, owner);
  if (absl::Status s = lock->Take("tenant lock"); !s.ok()) return s;
  return std::unique_ptr<StoreLock>(std::move(lock));
}

absl::StatusOr<std::unique_ptr<StoreLock>> PostgresJobStore::LockQueue() {
  auto lock = std::make_unique<AdvisoryLock>(this, kQueueLockSpace, "queue");
  if (absl::Status s = lock->Take("queue lock"); !s.ok()) return s;
  return std::unique_ptr<StoreLock>(std::move(lock));
}

absl::StatusOr<int64_t> PostgresJobStore::CountQueued() {
  Borrowed held(this);
  pg_conn* const conn_ = held.get();
  TETFLOW_PG_RUN(q, "count queued", "SELECT count(*)::bigint FROM jobs WHERE state = $1::integer",
                 Num(v1::QUEUED));
  return q.int64(0, 0);
}

class PostgresJobStore::Listener : public ChangeSubscription {
 public:
  Listener(std::string conninfo, std::string where, StoreChangeFn fn)
      : conninfo_(std::move(conninfo)), where_(std::move(where)), fn_(std::move(fn)) {
    if (::pipe2(wake_, O_CLOEXEC | O_NONBLOCK) != 0) wake_[0] = wake_[1] = -1;
    thread_ = std::thread([this] { Run(); });
  }
  ~Listener() override {
    stop_ = true;
    if (wake_[1] >= 0) (void)!::write(wake_[1], "x", 1);
    thread_.join();
    for (int fd : wake_)
      if (fd >= 0) ::close(fd);
  }

 private:
  // Sleeps `ms`, or less when stopped.
  void Pause(int ms) {
    pollfd p{wake_[0], POLLIN, 0};
    ::poll(&p, 1, ms);
  }
  pg_conn* Listen() {
    auto c = Connect(conninfo_);
    if (!c.ok()) {
      Complain(c.status());
      return nullptr;
    }
    auto r = Exec(*c, where_, "listen for changes", absl::StrCat("LISTEN ", kChannel).c_str(), {});
    if (!r.ok()) {
      Complain(r.status());
      PQfinish(*c);
      return nullptr;
    }
    PQclear(*r);
    complained_ = false;
    return *c;
  }
  void Complain(const absl::Status& s) {
    if (complained_) return;
    complained_ = true;  // once per outage
    std::fprintf(stderr, "tetflow-server: change notifications (watchers poll meanwhile): %s\n", s.ToString().c_str());
  }
  void Run() {
    pg_conn* c = nullptr;
    while (!stop_) {
      if (c == nullptr) {
        c = Listen();
        if (c == nullptr) {
          Pause(500);
          continue;
        }
        fn_(StoreChange{});  // whatever happened while not listening: look again
      }
      // Quiet for 30 s: a query shows whether the link is still there (a half-open TCP link
      // stays silent forever); notifications arriving meanwhile are queued by libpq.
      pollfd fds[2] = {{wake_[0], POLLIN, 0}, {PQsocket(c), POLLIN, 0}};
      const int n = ::poll(fds, 2, 30000);
      if (stop_) break;
      bool alive = PQconsumeInput(c) == 1;
      if (alive && n == 0) {
        auto r = Exec(c, where_, "listening connection check", "SELECT 1", {});
        alive = r.ok();
        if (r.ok()) PQclear(*r);
      }
      while (PGnotify* note = PQnotifies(c)) {
        Deliver(note->extra);
        PQfreemem(note);
      }
      if (!alive || PQstatus(c) != CONNECTION_OK) {
        Complain(absl::UnavailableError(absl::StrCat(where_, ": listening connection lost: ",
                                                     absl::StripTrailingAsciiWhitespace(PQerrorMessage(c)))));
        PQfinish(c);
        c = nullptr;
      }
    }
    if (c) PQfinish(c);
  }
  void Deliver(const char* payload) {
    std::vector<absl::string_view> f = absl::StrSplit(payload, ' ');
    StoreChange ch;
    int state = 0;
    if (f.size() != 3 || f[0].empty() || !absl::SimpleAtoi(f[1], &ch.sequence) || !absl::SimpleAtoi(f[2], &state))
      return;  // not ours
    ch.job_id = std::string(f[0]);
    ch.state = v1::JobState_IsValid(state) ? v1::JobState(state) : v1::JOB_STATE_UNSPECIFIED;
    fn_(ch);
  }

  const std::string conninfo_, where_;
  const StoreChangeFn fn_;
  std::atomic<bool> stop_{false};
  bool complained_ = false;
  int wake_[2] = {-1, -1};
  std::thread thread_;
};

std::unique_ptr<ChangeSubscription> PostgresJobStore::SubscribeChanges(StoreChangeFn fn) {
  return std::make_unique<Listener>(conninfo_, where_, std::move(fn));
}

}  // namespace tetflow::server
