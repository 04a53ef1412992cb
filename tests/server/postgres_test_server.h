// A real PostgreSQL server for the tests, started by the test itself: Debian's postgresql
// binaries, initdb in a fresh temporary directory as an unprivileged user (user postgres when
// the test runs as root), listening only on a Unix socket in that directory, stopped (and the
// directory removed) when the object goes. Every step is bounded by `timeout`.
#pragma once

#include <fcntl.h>
#include <pwd.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

namespace tetflow::testing {

class PostgresTestServer {
 public:
  // The directory holding initdb, pg_ctl, createdb and psql: $TETFLOW_PG_BINDIR, else the
  // newest Debian /usr/lib/postgresql/N/bin; "" when there is none.
  static std::string FindBinDir() {
    namespace fs = std::filesystem;
    if (const char* e = std::getenv("TETFLOW_PG_BINDIR"); e && *e) return e;
    std::vector<fs::path> found;
    std::error_code ec;
    for (const auto& d : fs::directory_iterator("/usr/lib/postgresql", ec))
      if (fs::exists(d.path() / "bin" / "initdb") && fs::exists(d.path() / "bin" / "pg_ctl"))
        found.push_back(d.path() / "bin");
    if (found.empty()) return "";
    std::sort(found.begin(), found.end(), [](const fs::path& a, const fs::path& b) {
      return std::atoi(a.parent_path().filename().c_str()) < std::atoi(b.parent_path().filename().c_str());
    });
    return found.back().string();
  }

  // Starts a server; on failure returns null and says why in *why (with the tail of its log).
  static std::unique_ptr<PostgresTestServer> Start(std::string* why) {
    std::unique_ptr<PostgresTestServer> s(new PostgresTestServer());
    s->bin_ = FindBinDir();
    if (s->bin_.empty()) {
      *why = "PostgreSQL server binaries (initdb, pg_ctl) not found (Debian package postgresql, "
             "installed by scripts/install-deps; or set TETFLOW_PG_BINDIR)";
      return nullptr;
    }
    // A short path: the socket's path must stay under 108 bytes.
    std::string tmpl = (std::filesystem::temp_directory_path() / "tetflow-pg-XXXXXX").string();
    if (::mkdtemp(tmpl.data()) == nullptr) {
      *why = "mkdtemp failed";
      return nullptr;
    }
    s->dir_ = tmpl;
    if (::geteuid() == 0) {
      // initdb refuses root: the cluster belongs to the package's unprivileged user.
      const struct passwd* pw = ::getpwnam("postgres");
      if (pw == nullptr) {
        *why = "running as root and there is no user 'postgres' to own the test cluster";
        return nullptr;
      }
      if (::chown(s->dir_.c_str(), pw->pw_uid, pw->pw_gid) != 0) {
        *why = "cannot chown the test cluster's directory to postgres";
        return nullptr;
      }
      s->as_user_ = "runuser -u postgres -- ";
    }
    ::chmod(s->dir_.c_str(), 0700);
    s->StartWatchdog();  // from here on, whatever is in the directory
    if (!s->Sh(s->as_user_ + "'" + s->bin_ + "/initdb' -D '" + s->dir_ + "/data' -A trust -U tetflow -E UTF8 "
               "--no-sync --no-instructions",
               "initdb")) {
      *why = "initdb failed: " + s->Tail("initdb");
      return nullptr;
    }
    // Unix socket only (no TCP port to collide with); durability off: a test cluster.
    if (!s->Sh(s->as_user_ + "'" + s->bin_ + "/pg_ctl' -D '" + s->dir_ + "/data' -l '" + s->dir_ +
                   "/server.log' -w -t 50 -o \"-k '" + s->dir_ +
                   "' -c listen_addresses='' -c fsync=off -c synchronous_commit=off -c full_page_writes=off "
                   "-c max_connections=50\" start",
               "pg_ctl_start")) {
      *why = "pg_ctl start failed: " + s->Tail("pg_ctl_start") + " | server.log: " + s->Tail("server.log", true);
      s->started_ = true;  // it may be half up: stop it
      return nullptr;
    }
    s->started_ = true;
    return s;
  }

  ~PostgresTestServer() {
    if (started_)
      Sh(as_user_ + "'" + bin_ + "/pg_ctl' -D '" + dir_ + "/data' -m immediate -w -t 30 stop", "pg_ctl_stop");
    if (!dir_.empty() && std::getenv("TETFLOW_KEEP_PG") == nullptr) {
      std::error_code ec;
      std::filesystem::remove_all(dir_, ec);
    }
    if (watchdog_fd_ >= 0) {
      ::close(watchdog_fd_);  // the watchdog finds nothing left to stop and ends
      ::waitpid(watchdog_, nullptr, 0);
    }
  }

  // Restarts the server (fast shutdown: open connections are cut), with the same settings.
  bool Restart() {
    return Sh(as_user_ + "'" + bin_ + "/pg_ctl' -D '" + dir_ + "/data' -l '" + dir_ + "/server.log' -m fast -w -t 50 restart",
              "pg_ctl_restart");
  }
  // A libpq connection string for database `db` (the server's socket directory).
  std::string Conninfo(const std::string& db) const {
    return "host=" + dir_ + " port=5432 user=tetflow dbname=" + db;
  }
  // Creates an empty database; false (with the log in *why) on failure.
  bool CreateDatabase(const std::string& db, std::string* why = nullptr) {
    const bool ok = Sh("'" + bin_ + "/createdb' -h '" + dir_ + "' -p 5432 -U tetflow '" + db + "'", "createdb");
    if (!ok && why) *why = Tail("createdb");
    return ok;
  }
  // Runs one SQL command through psql; its output (first lines) in *out.
  bool Psql(const std::string& db, const std::string& sql, std::string* out = nullptr) {
    std::ofstream(dir_ + "/cmd.sql") << sql << "\n";
    const bool ok = Sh("'" + bin_ + "/psql' -X -q -A -t -v ON_ERROR_STOP=1 -h '" + dir_ + "' -p 5432 -U tetflow -d '" +
                           db + "' -f '" + dir_ + "/cmd.sql'",
                       "psql");
    if (out) *out = Tail("psql");
    return ok;
  }
  const std::string& dir() const { return dir_; }

 private:
  PostgresTestServer() = default;
  // Runs a shell command from the cluster's directory with a 60 s bound, output to NAME.out.
  bool Sh(const std::string& cmd, const std::string& name) {
    const std::string full = "cd '" + dir_ + "' && timeout 60 " + cmd + " > '" + dir_ + "/" + name + ".out' 2>&1";
    return std::system(full.c_str()) == 0;
  }
  std::string Tail(const std::string& name, bool raw = false) const {
    std::ifstream in(dir_ + "/" + name + (raw ? "" : ".out"));
    std::stringstream ss;
    ss << in.rdbuf();
    std::string s = ss.str();
    if (s.size() > 1500) s = s.substr(s.size() - 1500);
    while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
    return s;
  }

  // A test process killed from outside (a ctest timeout, SIGKILL) never runs the destructor:
  // a detached shell waits for the end of a pipe that only this process holds (close-on-exec,
  // so no child server keeps it), then stops the cluster and removes its directory.
  void StartWatchdog() {
    int p[2];
    if (::pipe2(p, O_CLOEXEC) != 0) return;
    const std::string cleanup =
        "cat >/dev/null; cd / && timeout 60 " + as_user_ + "'" + bin_ + "/pg_ctl' -D '" + dir_ +
        "/data' -m immediate -w -t 30 stop >/dev/null 2>&1" +
        (std::getenv("TETFLOW_KEEP_PG") ? std::string() : "; rm -rf '" + dir_ + "'");
    const pid_t pid = ::fork();
    if (pid == 0) {
      ::setsid();  // outlives a kill of the test's process group
      ::dup2(p[0], 0);
      // Not the test's stdout and stderr: ctest reads them until every holder has gone.
      if (const int null = ::open("/dev/null", O_WRONLY); null >= 0) {
        ::dup2(null, 1);
        ::dup2(null, 2);
      }
      ::execl("/bin/sh", "sh", "-c", cleanup.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
    ::close(p[0]);
    if (pid < 0) {
      ::close(p[1]);
      return;
    }
    watchdog_ = pid;
    watchdog_fd_ = p[1];
  }

  std::string bin_, dir_, as_user_;
  bool started_ = false;
  pid_t watchdog_ = -1;
  int watchdog_fd_ = -1;
};

}  // namespace tetflow::testing

#include <gtest/gtest.h>

namespace tetflow::testing {

// A test fixture with one PostgreSQL server per test binary and a fresh database per test
// (named after the test). Skips, with the reason, only when the binaries are absent; a server
// that is installed but does not start is a failure.
class PostgresTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (server_ == nullptr && why_.empty()) server_ = PostgresTestServer::Start(&why_).release();
  }
  static void TearDownTestSuite() {
    delete server_;
    server_ = nullptr;
    why_.clear();
  }
  void SetUp() override {
    if (server_ == nullptr) {
      if (PostgresTestServer::FindBinDir().empty()) GTEST_SKIP() << why_;
      FAIL() << "PostgreSQL did not start: " << why_;
    }
    std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    db_ = "t_" + name;
    std::string why;
    ASSERT_TRUE(server_->CreateDatabase(db_, &why)) << why;
  }
  std::string Conninfo() const { return server_->Conninfo(db_); }

  static inline PostgresTestServer* server_ = nullptr;
  static inline std::string why_;
  std::string db_;
};

}  // namespace tetflow::testing
