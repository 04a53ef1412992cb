// The whole server in one object, for main() and for tests (in-process on "127.0.0.1:0").
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "server/auth.h"
#include "server/job_manager.h"
#include "server/job_store.h"
#include "server/metrics.h"
#include "server/tetflow_service.h"
#include <grpcpp/server.h>

namespace tetflow::server {

class HttpFrontend;

struct ServerConfig {
  std::string listen = "127.0.0.1:50051";  // HOST:PORT; port 0 picks a free one
  std::string data_dir;                    // the SQLite store lives here (required without `store`)
  // Empty: the embedded SQLite store in data_dir. A postgresql:// URI or a libpq connection
  // string ("host=... dbname=..."): the shared PostgreSQL store, which several servers use.
  std::string store;
  JobManagerOptions jobs;
  int64_t max_input_bytes = int64_t(4) << 30;
  int64_t max_decoded_bytes = int64_t(4) << 30;  // what a file's gzip/zlib/base64 may decode to
  std::string tls_cert_file, tls_key_file;  // both or neither
  std::string tokens_file;                  // empty = no authentication
  int job_threads = 0;  // engine threads for a job that does not set option "threads" (0 = engine default)
  TokenAuth auth;                           // used when tokens_file is empty (tests)
  // HOST:PORT of the HTTP side (dashboard page, /api JSON and event streams, /metrics);
  // empty = off. Port 0 picks one. Same tokens as gRPC; TLS with the same certificate.
  std::string http_listen;
  // gRPC resource limits (0 = gRPC's default / none).
  int max_threads = 256;              // ResourceQuota: threads serving calls, all kinds
  int max_concurrent_streams = 64;    // per connection
  int keepalive_seconds = 60;         // server pings an idle connection this often...
  int keepalive_timeout_seconds = 20; // ...and drops it when the ping is not answered
  int max_connection_idle_seconds = 1800;  // a connection with no call for this long is closed
  int max_connection_age_seconds = 0;      // connections are recycled after this (0 = never)
  int submit_idle_seconds = 60;       // a submit whose next message takes longer is cancelled
};

class TetflowServer {
 public:
  // Opens the store, recovers unfinished jobs, starts workers and the gRPC server. `runner`
  // runs one job; production passes MakeEngineRunner(store) via StartWithEngine().
  using RunnerFactory = std::function<JobRunner(JobStore*)>;
  static absl::StatusOr<std::unique_ptr<TetflowServer>> Start(const ServerConfig& config,
                                                              const RunnerFactory& make_runner);
  ~TetflowServer();

  int port() const { return port_; }
  // "127.0.0.1:PORT" style address to dial.
  std::string address() const;
  // The HTTP side's port (0 when off) and "HOST:PORT" to dial.
  int http_port() const;
  std::string http_address() const;
  Metrics& metrics() { return *metrics_; }
  JobManager& jobs() { return *jobs_; }
  JobStore& store() { return *store_; }

  // Graceful stop: health NOT_SERVING, no new jobs, running jobs get up to `grace` to finish
  // (then they are interrupted and stored QUEUED again), then the gRPC server stops.
  void Shutdown(absl::Duration grace);

 private:
  TetflowServer() = default;
  ServerConfig config_;
  std::unique_ptr<JobStore> store_;
  std::unique_ptr<Metrics> metrics_;  // outlives the job manager, which reports to it
  std::unique_ptr<JobManager> jobs_;
  TokenAuth auth_;
  std::unique_ptr<TetflowService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<HttpFrontend> http_;
  int port_ = 0;
  bool shut_down_ = false;
};

// The production runner: input blob -> pipeline::Improve -> result blob.
// `default_threads` > 0 applies to jobs whose options do not name "threads".
JobRunner MakeEngineRunner(JobStore* store, int default_threads = 0);
absl::StatusOr<std::unique_ptr<TetflowServer>> StartWithEngine(const ServerConfig& config);

}  // namespace tetflow::server
