// The gRPC service tetflow.v1.Tetflow over the job manager and the store.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>

#include "server/auth.h"
#include "server/idle_watchdog.h"
#include "server/job_manager.h"
#include "server/job_store.h"
#include "tetflow/v1/tetflow.grpc.pb.h"

namespace tetflow::server {

struct ServiceLimits {
  int64_t max_input_bytes = int64_t(4) << 30;
  int64_t max_decoded_bytes = int64_t(4) << 30;
  // A submit whose next message does not arrive within this, and a fetch whose client takes no
  // message for this long, are cancelled (zero: no limit).
  absl::Duration submit_idle = absl::Seconds(60);
  // A submit may carry at most this many messages plus one per 256 bytes received (a stream of
  // empty chunks is refused instead of read forever).
  int64_t submit_free_messages = 64;
  std::string version = "0.1.0";
};

class TetflowService final : public v1::Tetflow::Service {
 public:
  TetflowService(JobManager* jobs, const TokenAuth* auth, ServiceLimits limits)
      : jobs_(jobs), store_(jobs->store()), auth_(auth), limits_(std::move(limits)) {}

  // After this, watchers end with UNAVAILABLE (the server is going away).
  void Close() { closing_ = true; }
  // What GetServerInfo answers (also the HTTP side's /api/info).
  v1::ServerInfo Info() const;

  grpc::Status SubmitJob(grpc::ServerContext* ctx, grpc::ServerReader<v1::SubmitJobRequest>* reader,
                         v1::Job* response) override;
  grpc::Status GetJob(grpc::ServerContext* ctx, const v1::GetJobRequest* req, v1::Job* resp) override;
  grpc::Status ListJobs(grpc::ServerContext* ctx, const v1::ListJobsRequest* req,
                        v1::ListJobsResponse* resp) override;
  grpc::Status WatchJob(grpc::ServerContext* ctx, const v1::WatchJobRequest* req,
                        grpc::ServerWriter<v1::JobEvent>* writer) override;
  grpc::Status CancelJob(grpc::ServerContext* ctx, const v1::CancelJobRequest* req,
                         v1::Job* resp) override;
  grpc::Status FetchResult(grpc::ServerContext* ctx, const v1::FetchResultRequest* req,
                           grpc::ServerWriter<v1::FetchResultResponse>* writer) override;
  grpc::Status DeleteJob(grpc::ServerContext* ctx, const v1::DeleteJobRequest* req,
                         v1::DeleteJobResponse* resp) override;
  grpc::Status DescribeOptions(grpc::ServerContext* ctx, const v1::DescribeOptionsRequest* req,
                               v1::DescribeOptionsResponse* resp) override;
  grpc::Status GetServerInfo(grpc::ServerContext* ctx, const v1::GetServerInfoRequest* req,
                             v1::ServerInfo* resp) override;

 private:
  grpc::Status SubmitJobImpl(grpc::ServerContext* ctx, grpc::ServerReader<v1::SubmitJobRequest>* reader,
                             v1::Job* response);
  grpc::Status FetchResultImpl(grpc::ServerContext* ctx, const v1::FetchResultRequest* req,
                               grpc::ServerWriter<v1::FetchResultResponse>* writer);
  // The caller's job, or NOT_FOUND (also for another tenant's job).
  absl::StatusOr<StoredJob> Visible(const std::string& owner, const std::string& job_id);

  JobManager* const jobs_;
  JobStore* const store_;
  const TokenAuth* const auth_;
  const ServiceLimits limits_;
  std::atomic<bool> closing_{false};
  IdleWatchdog idle_;  // cancels submits that stop sending and fetches that stop reading
};

// absl::Status -> grpc::Status, same code and message.
grpc::Status ToGrpc(const absl::Status& s);

}  // namespace tetflow::server
