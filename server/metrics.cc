#include "server/metrics.h"

#include <omp.h>

#include <cstdlib>
#include <map>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/time/time.h"
#include <google/protobuf/message_lite.h>
#include <prometheus/text_serializer.h>

namespace tetflow::server {
namespace {

using prometheus::BuildCounter;
using prometheus::BuildGauge;
using prometheus::BuildHistogram;
using prometheus::Histogram;

absl::Time FromProto(const google::protobuf::Timestamp& t) {
  return absl::FromUnixSeconds(t.seconds()) + absl::Nanoseconds(t.nanos());
}

// Seconds from 10 ms to about an hour and a half, x 3 per bucket.
Histogram::BucketBoundaries DurationBuckets() {
  Histogram::BucketBoundaries b;
  for (double s = 0.01; s < 6000; s *= 3) b.push_back(s);
  return b;
}

const char* StateLabel(v1::JobState s) {
  switch (s) {
    case v1::QUEUED: return "QUEUED";
    case v1::RUNNING: return "RUNNING";
    case v1::SUCCEEDED: return "SUCCEEDED";
    case v1::FAILED: return "FAILED";
    case v1::CANCELLED: return "CANCELLED";
    default: return "UNSPECIFIED";
  }
}

const char* CodeName(int code) {
  static const char* kNames[] = {"OK", "CANCELLED", "UNKNOWN", "INVALID_ARGUMENT", "DEADLINE_EXCEEDED",
                                 "NOT_FOUND", "ALREADY_EXISTS", "PERMISSION_DENIED", "RESOURCE_EXHAUSTED",
                                 "FAILED_PRECONDITION", "ABORTED", "OUT_OF_RANGE", "UNIMPLEMENTED",
                                 "INTERNAL", "UNAVAILABLE", "DATA_LOSS", "UNAUTHENTICATED"};
  return code >= 0 && code <= 16 ? kNames[code] : "UNKNOWN";
}

class MetricsInterceptor final : public grpc::experimental::Interceptor {
 public:
  MetricsInterceptor(Metrics* m, std::string method)
      : metrics_(m), method_(std::move(method)),
        // Only this service's messages are known to be protobuf messages (the health service
        // receives raw byte buffers).
        protobuf_(absl::StartsWith(method_, "/tetflow.v1.Tetflow/")) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* b) override {
    using H = grpc::experimental::InterceptionHookPoints;
    if (b->QueryInterceptionHookPoint(H::PRE_SEND_MESSAGE)) {
      if (grpc::ByteBuffer* buf = b->GetSerializedSendMessage()) sent_ += int64_t(buf->Length());
    }
    if (protobuf_ && b->QueryInterceptionHookPoint(H::POST_RECV_MESSAGE)) {
      // The generated request classes derive from MessageLite alone, so the object's address is
      // its MessageLite's.
      if (void* m = b->GetRecvMessage())
        received_ += int64_t(static_cast<google::protobuf::MessageLite*>(m)->ByteSizeLong());
    }
    if (b->QueryInterceptionHookPoint(H::PRE_SEND_STATUS)) code_ = int(b->GetSendStatus().error_code());
    b->Proceed();
  }

  // The call is over when gRPC drops its interceptors; no status sent = the client went away.
  ~MetricsInterceptor() override {
    metrics_->OnGrpcCall(method_, code_ >= 0 ? code_ : int(grpc::StatusCode::CANCELLED), received_, sent_);
  }

 private:
  Metrics* const metrics_;
  const std::string method_;
  const bool protobuf_;
  int64_t received_ = 0, sent_ = 0;
  int code_ = -1;
};

class MetricsInterceptorFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit MetricsInterceptorFactory(Metrics* m) : metrics_(m) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(grpc::experimental::ServerRpcInfo* info) override {
    return new MetricsInterceptor(metrics_, info->method() ? info->method() : "");
  }

 private:
  Metrics* const metrics_;
};

}  // namespace

Metrics::Metrics()
    : registry_(std::make_shared<prometheus::Registry>()),
      jobs_by_state_(BuildGauge().Name("tetflow_jobs").Help("Jobs in the store by state").Register(*registry_)),
      queue_depth_(BuildGauge()
                       .Name("tetflow_queue_depth")
                       .Help("Jobs waiting for a worker")
                       .Register(*registry_)
                       .Add({})),
      running_(BuildGauge().Name("tetflow_jobs_running").Help("Jobs running now").Register(*registry_).Add({})),
      transitions_(BuildCounter()
                       .Name("tetflow_job_transitions_total")
                       .Help("Jobs that entered a state, by state")
                       .Register(*registry_)),
      job_seconds_(BuildHistogram()
                       .Name("tetflow_job_duration_seconds")
                       .Help("Run time of finished jobs (last start to end), by outcome")
                       .Register(*registry_)),
      step_seconds_(BuildHistogram()
                        .Name("tetflow_step_duration_seconds")
                        .Help("Engine step durations, by step")
                        .Register(*registry_)),
      bytes_received_(BuildCounter()
                          .Name("tetflow_received_bytes_total")
                          .Help("Message / request body bytes received, by transport")
                          .Register(*registry_)),
      bytes_sent_(BuildCounter()
                      .Name("tetflow_sent_bytes_total")
                      .Help("Message / response body bytes sent, by transport")
                      .Register(*registry_)),
      grpc_requests_(BuildCounter()
                         .Name("tetflow_grpc_requests_total")
                         .Help("Finished gRPC calls by method and status code")
                         .Register(*registry_)),
      http_requests_(BuildCounter()
                         .Name("tetflow_http_requests_total")
                         .Help("HTTP requests by route and status code")
                         .Register(*registry_)),
      threads_busy_(BuildGauge()
                        .Name("tetflow_engine_threads_busy")
                        .Help("Engine threads of the jobs running now")
                        .Register(*registry_)
                        .Add({})),
      threads_total_(BuildGauge()
                         .Name("tetflow_engine_threads")
                         .Help("Engine threads a job gets by default (the machine's cores unless --job_threads)")
                         .Register(*registry_)
                         .Add({})) {
  for (const char* s : {"QUEUED", "RUNNING", "SUCCEEDED", "FAILED", "CANCELLED"}) {
    jobs_by_state_.Add({{"state", s}});
    transitions_.Add({{"state", s}});
  }
  for (const char* t : {"grpc", "http"}) {
    bytes_received_.Add({{"transport", t}});
    bytes_sent_.Add({{"transport", t}});
  }
  threads_total_.Set(omp_get_max_threads());
}

void Metrics::OnJobEvent(const v1::Job& job, const v1::JobEvent& e) {
  if (e.has_step()) {
    step_seconds_.Add({{"step", e.step().step()}}, DurationBuckets()).Observe(e.step().step_seconds());
    return;
  }
  const v1::JobState to = e.state_change().state();
  transitions_.Add({{"state", StateLabel(to)}}).Increment();
  if (IsTerminal(to) && job.has_start_time() && job.start_time().seconds() > 0) {
    const double s = absl::ToDoubleSeconds(FromProto(e.time()) - FromProto(job.start_time()));
    if (s >= 0) job_seconds_.Add({{"outcome", StateLabel(to)}}, DurationBuckets()).Observe(s);
  }
}

JobRunner Metrics::CountEngineThreads(JobRunner inner, int default_threads) {
  if (default_threads > 0) threads_total_.Set(default_threads);
  return [this, inner = std::move(inner), default_threads](v1::Job& job, const StepSink& on_step,
                                                           const CancelledFn& cancelled, std::string* result) {
    int threads = default_threads > 0 ? default_threads : omp_get_max_threads();
    auto it = job.options().find("threads");
    int t = 0;
    if (it != job.options().end() && absl::SimpleAtoi(it->second, &t) && t > 0) threads = t;
    threads_busy_.Increment(threads);
    struct Done {
      prometheus::Gauge& g;
      int n;
      ~Done() { g.Decrement(n); }
    } done{threads_busy_, threads};
    return inner(job, on_step, cancelled, result);
  };
}

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> Metrics::GrpcInterceptorFactory() {
  return std::make_unique<MetricsInterceptorFactory>(this);
}

void Metrics::OnGrpcCall(const std::string& method, int code, int64_t bytes_in, int64_t bytes_out) {
  grpc_requests_.Add({{"method", method}, {"code", CodeName(code)}}).Increment();
  bytes_received_.Add({{"transport", "grpc"}}).Increment(double(bytes_in));
  bytes_sent_.Add({{"transport", "grpc"}}).Increment(double(bytes_out));
}

void Metrics::OnHttpRequest(const std::string& route, int status, int64_t bytes_in, int64_t bytes_out) {
  http_requests_.Add({{"route", route}, {"code", std::to_string(status)}}).Increment();
  bytes_received_.Add({{"transport", "http"}}).Increment(double(bytes_in));
  bytes_sent_.Add({{"transport", "http"}}).Increment(double(bytes_out));
}

void Metrics::OnHttpBytesSent(int64_t bytes) { bytes_sent_.Add({{"transport", "http"}}).Increment(double(bytes)); }

std::string Metrics::Scrape(JobManager& jobs) {
  std::lock_guard<std::mutex> lock(scrape_mu_);
  std::map<std::string, int64_t> by_state;
  std::string token;
  do {
    auto page = jobs.store()->ListJobs(std::nullopt, {}, token, 1000);
    if (!page.ok()) break;
    for (const StoredJob& j : page->jobs) ++by_state[StateLabel(j.job.state())];
    token = page->next_page_token;
  } while (!token.empty());
  for (const char* s : {"QUEUED", "RUNNING", "SUCCEEDED", "FAILED", "CANCELLED"})
    jobs_by_state_.Add({{"state", s}}).Set(double(by_state[s]));
  queue_depth_.Set(jobs.queued());
  running_.Set(jobs.running());
  return prometheus::TextSerializer().Serialize(registry_->Collect());
}

}  // namespace tetflow::server
