// The server's Prometheus metrics (prometheus-cpp's registry and text format): jobs by state,
// queue depth, running jobs, job and step durations, bytes in and out, RPCs by method and code,
// HTTP requests by route and code, engine threads busy. Fed by the job manager's event observer,
// a gRPC interceptor, the HTTP side and a wrapper around the job runner; served at /metrics.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

#include "server/job_manager.h"
#include "tetflow/v1/tetflow.pb.h"
#include <grpcpp/support/server_interceptor.h>
#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

namespace tetflow::server {

class Metrics {
 public:
  Metrics();

  // The job manager's event observer (called with its lock held: only counters move here).
  void OnJobEvent(const v1::Job& job, const v1::JobEvent& event);
  // `inner`, counting each running job's engine threads (its option "threads", else
  // `default_threads`, else every core as the engine does) in tetflow_engine_threads_busy.
  JobRunner CountEngineThreads(JobRunner inner, int default_threads);
  // For grpc::ServerBuilder::experimental().SetInterceptorCreators: RPCs by method and code,
  // message bytes received and sent.
  std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> GrpcInterceptorFactory();
  // One HTTP request: its route pattern ("/api/jobs/:id"), status and body bytes.
  void OnHttpRequest(const std::string& route, int status, int64_t bytes_in, int64_t bytes_out);
  void OnHttpBytesSent(int64_t bytes);  // streamed bodies (events), as they are written

  // The text exposition format (version 0.0.4), with the gauges read now from `jobs`.
  std::string Scrape(JobManager& jobs);

  void OnGrpcCall(const std::string& method, int code, int64_t bytes_in, int64_t bytes_out);

 private:
  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Family<prometheus::Gauge>& jobs_by_state_;
  prometheus::Gauge& queue_depth_;
  prometheus::Gauge& running_;
  prometheus::Family<prometheus::Counter>& transitions_;
  prometheus::Family<prometheus::Histogram>& job_seconds_;
  prometheus::Family<prometheus::Histogram>& step_seconds_;
  prometheus::Family<prometheus::Counter>& bytes_received_;
  prometheus::Family<prometheus::Counter>& bytes_sent_;
  prometheus::Family<prometheus::Counter>& grpc_requests_;
  prometheus::Family<prometheus::Counter>& http_requests_;
  prometheus::Gauge& threads_busy_;
  prometheus::Gauge& threads_total_;
  std::mutex scrape_mu_;  // one scrape at a time
};

}  // namespace tetflow::server
