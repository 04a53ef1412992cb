// The HTTP side of tetflow-server (`--http HOST:PORT`, off by default), on cpp-httplib:
//   /                         the dashboard page (server/http_page.*, embedded in the binary)
//   /api/info                 the server (ServerInfo as JSON)
//   /api/jobs                 the tenant's jobs (ListJobs as JSON; ?state=RUNNING,QUEUED&page_size=&page_token=)
//   /api/jobs/ID              one job (Job as JSON)
//   /api/jobs/ID/events       its stored events (?after=SEQ&limit=N), JSON
//   /api/jobs/ID/stream       its events as Server-Sent Events: `id:` = the gRPC sequence, resumed
//                             after Last-Event-ID (or ?after=SEQ); ends after the terminal event,
//                             204 once nothing is left to send
//   /api/jobs/ID/result       the result file (?format=mesh|msh|vtu|...&binary=1&gzip=1)
//   POST /api/jobs/ID/cancel  CancelJob
//   /metrics                  Prometheus text format
// JSON is the proto3 JSON mapping of the tetflow.v1 messages (field names as in the .proto;
// 64-bit integers as strings). The same bearer tokens and tenants as gRPC (`Authorization:
// Bearer TOKEN`; /metrics needs any valid token, the page's files none), and TLS with the
// gRPC certificate when it has one. Jobs are reached through the job manager and store the
// gRPC service uses (server/job_access.h).
#pragma once

#include <atomic>
#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "server/auth.h"
#include "server/job_manager.h"
#include "server/metrics.h"
#include "tetflow/v1/tetflow.pb.h"

namespace httplib {
class Server;
}

namespace tetflow::server {

struct HttpOptions {
  std::string listen;                       // HOST:PORT; port 0 picks one
  std::string tls_cert_file, tls_key_file;  // HTTPS when both are set
  int threads = 32;                         // connections served at once (each event stream holds one)
};

class HttpFrontend {
 public:
  // `info` is what /api/info answers. Everything passed must outlive the frontend.
  static absl::StatusOr<std::unique_ptr<HttpFrontend>> Start(const HttpOptions& options, JobManager* jobs,
                                                             const TokenAuth* auth, Metrics* metrics,
                                                             v1::ServerInfo info);
  ~HttpFrontend();
  int port() const { return port_; }
  bool tls() const { return tls_; }
  // Ends event streams and stops serving.
  void Stop();

 private:
  HttpFrontend() = default;
  void Routes();

  JobManager* jobs_ = nullptr;
  const TokenAuth* auth_ = nullptr;
  Metrics* metrics_ = nullptr;
  v1::ServerInfo info_;
  std::unique_ptr<httplib::Server> http_;
  std::thread thread_;
  std::atomic<bool> stopping_{false};
  int port_ = 0;
  bool tls_ = false;
};

}  // namespace tetflow::server
