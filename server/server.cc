#include "server/server.h"

#include <cstdio>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/match.h"
#include "server/http_server.h"
#include "server/postgres_job_store.h"
#include "server/sqlite_job_store.h"
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/resource_quota.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server_builder.h>

namespace tetflow::server {
namespace {

absl::StatusOr<std::string> ReadFile(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open ", what));
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

constexpr char kServiceName[] = "tetflow.v1.Tetflow";

}  // namespace

absl::StatusOr<std::unique_ptr<TetflowServer>> TetflowServer::Start(const ServerConfig& config,
                                                                    const RunnerFactory& make_runner) {
  const bool postgres = !config.store.empty();
  if (postgres && !IsPostgresConninfo(config.store))
    return absl::InvalidArgumentError(
        "--store must be a postgresql:// URI or a libpq connection string (host=... dbname=...); "
        "leave it out for the SQLite store in --data");
  if (!postgres && config.data_dir.empty()) return absl::InvalidArgumentError("--data DIR is required");
  std::unique_ptr<TetflowServer> s(new TetflowServer());
  s->config_ = config;
  if (!config.tokens_file.empty()) {
    auto a = TokenAuth::FromFile(config.tokens_file);
    if (!a.ok()) return a.status();
    s->auth_ = *std::move(a);
  } else {
    s->auth_ = config.auth;
  }
  std::shared_ptr<grpc::ServerCredentials> creds = grpc::InsecureServerCredentials();
  if (!config.tls_cert_file.empty() || !config.tls_key_file.empty()) {
    if (config.tls_cert_file.empty() || config.tls_key_file.empty())
      return absl::InvalidArgumentError("TLS needs both --tls_cert and --tls_key");
    auto cert = ReadFile(config.tls_cert_file, "TLS certificate");
    if (!cert.ok()) return cert.status();
    auto key = ReadFile(config.tls_key_file, "TLS key");
    if (!key.ok()) return key.status();
    grpc::SslServerCredentialsOptions ssl;
    ssl.pem_key_cert_pairs.push_back({*key, *cert});
    creds = grpc::SslServerCredentials(ssl);
  }

  if (postgres) {
    auto store = PostgresJobStore::Open(config.store);
    if (!store.ok()) return store.status();
    s->store_ = *std::move(store);
  } else {
    auto store = SqliteJobStore::Open(config.data_dir);
    if (!store.ok()) return store.status();
    s->store_ = *std::move(store);
  }
  if (auto n = s->store_->RemoveUnreferencedBlobs(); !n.ok()) return n.status();
  else if (*n > 0) std::fprintf(stderr, "tetflow-server: removed the stored inputs of %d unrecorded submits\n", *n);
  s->metrics_ = std::make_unique<Metrics>();
  s->jobs_ = std::make_unique<JobManager>(
      s->store_.get(), s->metrics_->CountEngineThreads(make_runner(s->store_.get()), config.job_threads), config.jobs);
  s->jobs_->SetEventObserver([m = s->metrics_.get()](const v1::Job& j, const v1::JobEvent& e) { m->OnJobEvent(j, e); });
  if (absl::Status st = s->jobs_->Start(); !st.ok()) return st;
  ServiceLimits limits;
  limits.max_input_bytes = config.max_input_bytes;
  limits.max_decoded_bytes = config.max_decoded_bytes;
  limits.submit_idle = absl::Seconds(config.submit_idle_seconds);
  s->service_ = std::make_unique<TetflowService>(s->jobs_.get(), &s->auth_, limits);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(config.listen, creds, &s->port_);
  // One careless or hostile client must not take every thread, stream or connection.
  grpc::ResourceQuota quota("tetflow-server");
  if (config.max_threads > 0) quota.SetMaxThreads(config.max_threads);
  builder.SetResourceQuota(quota);
  if (config.max_concurrent_streams > 0)
    builder.AddChannelArgument(GRPC_ARG_MAX_CONCURRENT_STREAMS, config.max_concurrent_streams);
  if (config.keepalive_seconds > 0) {
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, config.keepalive_seconds * 1000);
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, config.keepalive_timeout_seconds * 1000);
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  }
  // Clients' pings: at most one per 10 s without data, else the connection is dropped.
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10000);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 3);
  if (config.max_connection_idle_seconds > 0)
    builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_IDLE_MS, config.max_connection_idle_seconds * 1000);
  if (config.max_connection_age_seconds > 0) {
    builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_MS, config.max_connection_age_seconds * 1000);
    builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_GRACE_MS, 60 * 1000);
  }
  builder.RegisterService(s->service_.get());
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(s->metrics_->GrpcInterceptorFactory());
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
  // Submit messages are chunked, so the default 4 MiB limit is enough; allow a little slack.
  builder.SetMaxReceiveMessageSize(16 << 20);
  s->server_ = builder.BuildAndStart();
  if (!s->server_ || s->port_ == 0) {
    s->jobs_->Shutdown(absl::ZeroDuration());
    return absl::UnavailableError(absl::StrCat("cannot listen on ", config.listen));
  }
  if (!config.http_listen.empty()) {
    HttpOptions ho;
    ho.listen = config.http_listen;
    ho.tls_cert_file = config.tls_cert_file;
    ho.tls_key_file = config.tls_key_file;
    auto http = HttpFrontend::Start(ho, s->jobs_.get(), &s->auth_, s->metrics_.get(), s->service_->Info());
    if (!http.ok()) {
      s->server_->Shutdown();
      s->jobs_->Shutdown(absl::ZeroDuration());
      return http.status();
    }
    s->http_ = *std::move(http);
  }
  {
    // Tokens and meshes in clear text to anyone on the network: say so loudly.
    const std::string host = config.listen.substr(0, config.listen.rfind(':'));
    const bool loopback = host == "127.0.0.1" || host == "localhost" || host == "[::1]" ||
                          host == "::1" || absl::StartsWith(host, "127.") || absl::StartsWith(host, "unix:");
    const bool tls = !config.tls_cert_file.empty();
    if (!loopback && (!s->auth_.enabled() || !tls))
      std::fprintf(stderr,
                   "tetflow-server: WARNING: listening on %s (beyond loopback) %s: %s\n",
                   config.listen.c_str(),
                   !s->auth_.enabled() && !tls ? "without --tokens and without TLS"
                   : !s->auth_.enabled()       ? "without --tokens"
                                               : "without TLS",
                   !s->auth_.enabled() ? "anyone who can reach the port can submit, read and delete jobs"
                                       : "bearer tokens and meshes cross the network in clear text");
  }
  auto* health = s->server_->GetHealthCheckService();
  health->SetServingStatus("", true);
  health->SetServingStatus(kServiceName, true);
  std::fprintf(stderr, "tetflow-server: listening on %s (port %d), data %s, %d running / %d queued max%s%s\n",
               s->address().c_str(), s->port_, postgres ? "in PostgreSQL (shared)" : config.data_dir.c_str(),
               config.jobs.max_running,
               config.jobs.max_queued, s->auth_.enabled() ? ", token auth" : "",
               config.tls_cert_file.empty() ? "" : ", TLS");
  return s;
}

int TetflowServer::http_port() const { return http_ ? http_->port() : 0; }

std::string TetflowServer::http_address() const {
  if (!http_) return "";
  std::string host = config_.http_listen.substr(0, config_.http_listen.rfind(':'));
  if (host.empty() || host == "0.0.0.0" || host == "[::]") host = "127.0.0.1";
  return absl::StrCat(host, ":", http_->port());
}

std::string TetflowServer::address() const {
  std::string host = config_.listen.substr(0, config_.listen.rfind(':'));
  if (host.empty() || host == "0.0.0.0" || host == "[::]") host = "127.0.0.1";
  return absl::StrCat(host, ":", port_);
}

void TetflowServer::Shutdown(absl::Duration grace) {
  if (shut_down_) return;
  shut_down_ = true;
  if (auto* health = server_->GetHealthCheckService()) {
    health->SetServingStatus("", false);
    health->SetServingStatus(kServiceName, false);
  }
  std::fprintf(stderr, "tetflow-server: shutting down (%d running, %d queued; grace %s)\n",
               jobs_->running(), jobs_->queued(), absl::FormatDuration(grace).c_str());
  jobs_->Shutdown(grace);
  service_->Close();
  if (http_) http_->Stop();
  server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
  server_->Wait();
  std::fprintf(stderr, "tetflow-server: stopped\n");
}

TetflowServer::~TetflowServer() {
  if (server_) Shutdown(absl::ZeroDuration());
}

}  // namespace tetflow::server
