// tetflow_client: a thin C++ client over the tetflow.v1 gRPC stub.
//
// Callers see meshes, jobs and events; never a chunk. Inside: meshes are streamed in ~1 MiB
// chunks, unary calls and submits are retried with exponential backoff on UNAVAILABLE (a submit
// keeps one request_id, so a retry never makes a second job), and a watch that loses its stream
// reconnects with the last sequence number it saw, so no event is lost or repeated.
//
//   auto client = tetflow::client::Client::Connect({.address = "localhost:50051", .token = t});
//   auto job = (*client)->SubmitFile("in.mesh", {{"outer_iterations", "2"}});
//   auto done = (*client)->Wait(job->job_id(), [](const tetflow::v1::JobEvent& e) { ... });
//   (*client)->FetchResultToFile(job->job_id(), "out.vtu");
#pragma once

#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/io/mesh_io.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "core/mesh/segmented_mesh.h"
#include "core/pipeline/pipeline.h"
#include "core/quality/stats.h"
#include "tetflow/v1/tetflow.grpc.pb.h"
#include "tetflow/v1/tetflow.pb.h"

namespace tetflow::client {

struct ConnectOptions {
  std::string address;            // host:port
  std::string token;              // bearer token; empty = none
  bool tls = false;               // TLS with the system roots (or tls_ca_pem)
  std::string tls_ca_pem;         // PEM of the CA to trust; non-empty implies tls
  double deadline_seconds = 60;   // per unary call (submit and fetch: per MiB, at least this)
  double retry_seconds = 30;      // how long UNAVAILABLE is retried before giving up
  double initial_backoff_seconds = 0.1;
  double max_backoff_seconds = 2.0;
  size_t chunk_bytes = 1 << 20;   // bytes per streamed message
};

// What Submit*() sends along with the mesh.
struct SubmitOptions {
  std::map<std::string, std::string> engine_options;  // by name, see DescribeOptions
  std::string name;        // free text shown in listings
  std::string request_id;  // empty = a fresh random id (retries inside reuse it)
  std::string format;      // SubmitFile: format name; empty = from the file name
  // SubmitFile: read the file here (core/io) and send arrays instead of the file's bytes.
  // Automatic for formats the server cannot take as bytes (TetGen .node/.ele).
  bool read_locally = false;
};

// A mesh fetched into memory, with the header the server sent first.
struct FetchedMesh {
  SegmentedMesh mesh;
  v1::ResultHeader header;
};

// Statistics between the wire and core (the same record core/quality computes).
QualityStats StatsFromProto(const v1::QualityStats& p);
v1::QualityStats StatsToProto(const QualityStats& s);
// A step event as the engine's StepReport (the fields the wire carries; the others stay 0).
StepReport StepFromProto(const v1::StepEvent& e);

bool IsTerminal(v1::JobState s);
std::string StateName(v1::JobState s);  // "QUEUED", "RUNNING", ...
absl::StatusOr<v1::JobState> ParseStateName(absl::string_view name);

// A fresh random request id (32 hex digits).
std::string NewRequestId();

// grpc::Status -> absl::Status: same code, the server's message.
absl::Status FromGrpc(const grpc::Status& s);

// Exponential backoff with jitter within a time budget (exposed for tests).
class Backoff {
 public:
  Backoff(double budget_seconds, double initial_seconds, double max_seconds);
  // Sleeps and returns true, or returns false when the budget is spent.
  bool Wait();
  void Reset();

 private:
  std::chrono::steady_clock::time_point deadline_;
  double budget_, initial_, max_, delay_;
};

class Client;

// An iterator over a job's events: Next() blocks for the next one, reconnecting by sequence
// when the server goes away; returns false after the terminal event (or on error: see status()).
class EventStream {
 public:
  bool Next(v1::JobEvent* event);
  const absl::Status& status() const { return status_; }
  int64_t last_sequence() const { return last_sequence_; }
  // Stops a Next() blocked in another thread.
  void Cancel();
  ~EventStream();

 private:
  friend class Client;
  EventStream(Client* client, std::string job_id, int64_t after_sequence);
  bool Reconnect();
  Client* client_;
  std::string job_id_;
  int64_t last_sequence_ = 0;
  bool done_ = false;
  Backoff backoff_;
  bool cancelled_ = false;
  absl::Status status_;
  std::mutex mu_;
  std::unique_ptr<grpc::ClientContext> context_;
  std::unique_ptr<grpc::ClientReader<v1::JobEvent>> reader_;
};

class Client {
 public:
  static absl::StatusOr<std::unique_ptr<Client>> Connect(const ConnectOptions& options);
  // Over an existing channel (tests, in-process servers).
  Client(std::shared_ptr<grpc::Channel> channel, const ConnectOptions& options);

  // --- submit
  absl::StatusOr<v1::Job> Submit(const SegmentedMesh& mesh, const SubmitOptions& options = {});
  absl::StatusOr<v1::Job> Submit(const std::vector<double>& coordinates,
                                 const std::vector<int32_t>& tet_vertices,
                                 const std::vector<int32_t>& tet_labels,
                                 const SubmitOptions& options = {});
  absl::StatusOr<v1::Job> SubmitFile(const std::string& path, const SubmitOptions& options = {});

  // --- jobs
  absl::StatusOr<v1::Job> GetJob(const std::string& job_id);
  absl::StatusOr<std::vector<v1::Job>> ListJobs(const std::vector<v1::JobState>& states = {});
  absl::StatusOr<v1::Job> Cancel(const std::string& job_id);
  absl::Status Delete(const std::string& job_id);

  // --- events
  std::unique_ptr<EventStream> Watch(const std::string& job_id, int64_t after_sequence = 0);
  // Calls `on_event` for every event (after `after_sequence`) until the job is terminal, then
  // returns the job. `on_event` returning false stops early (the job as it is then).
  using EventCallback = std::function<bool(const v1::JobEvent&)>;
  absl::StatusOr<v1::Job> Wait(const std::string& job_id, const EventCallback& on_event = nullptr,
                               int64_t after_sequence = 0);

  // --- results
  absl::StatusOr<FetchedMesh> FetchResult(const std::string& job_id);
  // Format from the path's extension unless given; written atomically (temp + rename).
  absl::Status FetchResultToFile(const std::string& job_id, const std::string& path,
                                 const WriteOptions& options = {});
  // The file's bytes in a format the server writes ("mesh", "msh", "vtu", ...).
  absl::StatusOr<std::string> FetchResultBytes(const std::string& job_id, const std::string& format,
                                               bool binary = false, bool gzip = false,
                                               v1::ResultHeader* header = nullptr);

  // --- server
  absl::StatusOr<v1::DescribeOptionsResponse> DescribeOptions();
  absl::StatusOr<v1::ServerInfo> GetServerInfo();
  // grpc.health.v1 Check of `service` ("" = the whole server, "tetflow.v1.Tetflow"): "SERVING",
  // "NOT_SERVING" (e.g. shutting down), ... One attempt within the call deadline, no retries: an
  // unreachable server is UNAVAILABLE at once. Needs no token.
  absl::StatusOr<std::string> Health(const std::string& service = "");

  const ConnectOptions& options() const { return options_; }
  v1::Tetflow::Stub& stub() { return *stub_; }

 private:
  friend class EventStream;
  void Prepare(grpc::ClientContext& ctx, double deadline_seconds) const;
  // Runs `call` (returning grpc::Status) until it succeeds, fails with something other than
  // UNAVAILABLE, or the retry budget is spent.
  grpc::Status Retry(const std::function<grpc::Status()>& call) const;
  // One unary RPC under Retry, each attempt with a fresh context and the per-call deadline.
  grpc::Status Unary(const std::function<grpc::Status(grpc::ClientContext*)>& call) const;
  absl::StatusOr<v1::Job> SubmitStream(v1::SubmitHeader header,
                                       const std::function<bool(v1::MeshChunk&)>& next_chunk,
                                       const std::function<void()>& rewind);
  ConnectOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Tetflow::Stub> stub_;
};


}  // namespace tetflow::client
