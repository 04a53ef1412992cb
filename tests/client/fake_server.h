// An in-process tetflow.v1 service for the client library's tests: it stores what it is sent,
// serves scripted events and results, and can be told to fail calls with UNAVAILABLE, to drop a
// watch mid-stream, or be stopped and restarted on the same port (its state survives).
#pragma once

#include <atomic>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "grpcpp/grpcpp.h"
#include "tetflow/v1/tetflow.grpc.pb.h"

namespace tetflow::testing {

struct FakeState {
  std::mutex mu;
  std::condition_variable cv;
  // Submissions as received (header, then the chunks' arrays appended).
  struct Submission {
    v1::SubmitHeader header;
    std::vector<double> coordinates;
    std::vector<int32_t> tet_vertices, tet_labels;
    std::string file_data;
    int chunks = 0;
  };
  std::vector<Submission> submissions;  // every attempt, including failed ones
  std::map<std::string, std::string> job_by_request;
  std::map<std::string, v1::Job> jobs;
  std::map<std::string, std::vector<v1::JobEvent>> events;
  std::vector<int64_t> watch_after;     // after_sequence of every WatchJob call
  std::vector<std::string> auth_seen;   // authorization metadata of every call
  std::string required_token;           // non-empty: UNAUTHENTICATED without it
  int fail_submits = 0;                 // next N submits fail with UNAVAILABLE (after reading)
  int fail_gets = 0;                    // next N GetJob calls fail with UNAVAILABLE
  int drop_watch_after = 0;             // > 0: the next watch ends UNAVAILABLE after N events
  bool stopping = false;
  // Result served by FetchResult.
  std::vector<double> result_coordinates;
  std::vector<int32_t> result_tets, result_labels;
  std::string result_file;
};

class FakeTetflow final : public v1::Tetflow::Service {
 public:
  explicit FakeTetflow(std::shared_ptr<FakeState> st) : st_(std::move(st)) {}

  grpc::Status SubmitJob(grpc::ServerContext* ctx, grpc::ServerReader<v1::SubmitJobRequest>* reader,
                         v1::Job* out) override;
  grpc::Status GetJob(grpc::ServerContext* ctx, const v1::GetJobRequest* req, v1::Job* out) override;
  grpc::Status ListJobs(grpc::ServerContext* ctx, const v1::ListJobsRequest* req,
                        v1::ListJobsResponse* out) override;
  grpc::Status WatchJob(grpc::ServerContext* ctx, const v1::WatchJobRequest* req,
                        grpc::ServerWriter<v1::JobEvent>* writer) override;
  grpc::Status CancelJob(grpc::ServerContext* ctx, const v1::CancelJobRequest* req,
                         v1::Job* out) override;
  grpc::Status FetchResult(grpc::ServerContext* ctx, const v1::FetchResultRequest* req,
                           grpc::ServerWriter<v1::FetchResultResponse>* writer) override;
  grpc::Status DeleteJob(grpc::ServerContext* ctx, const v1::DeleteJobRequest* req,
                         v1::DeleteJobResponse* out) override;

 private:
  grpc::Status Auth(grpc::ServerContext* ctx);
  std::shared_ptr<FakeState> st_;
};

// A running fake on 127.0.0.1; Stop() + Start() keeps the port and the state.
class FakeServer {
 public:
  FakeServer() : state(std::make_shared<FakeState>()) {}
  ~FakeServer() { Stop(); }
  void Start();
  void Stop();
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }

  // Appends an event to a job (sequence = next), waking watchers.
  void AddStep(const std::string& job_id, const std::string& step, double q_min);
  void AddState(const std::string& job_id, v1::JobState state, const std::string& reason = "");

  std::shared_ptr<FakeState> state;

 private:
  int port_ = 0;
  std::unique_ptr<FakeTetflow> service_;
  std::unique_ptr<grpc::Server> server_;
};

}  // namespace tetflow::testing
