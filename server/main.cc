// tetflow-server: the gRPC job server. See server/README.md.
#include <pthread.h>
#include <signal.h>

#include <cstdio>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/flags/usage_config.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "server/server.h"

ABSL_FLAG(std::string, listen, "127.0.0.1:50051",
          "HOST:PORT to listen on (loopback by default; 0.0.0.0:PORT for all interfaces; port 0 picks one)");
ABSL_FLAG(std::string, data, "", "data directory of the SQLite store: jobs.db and blobs/ (meshes); required unless --store");
ABSL_FLAG(std::string, store, "",
          "the job store: empty = SQLite in --data; a postgresql:// URI or a libpq connection string "
          "('host=... dbname=...') = PostgreSQL, shared by every server given the same database "
          "(one queue; any server answers about any job; meshes stored in the database)");
ABSL_FLAG(absl::Duration, lease, absl::Seconds(10),
          "PostgreSQL store: a job whose server has not renewed its lease for this long (it died) is "
          "re-queued by another server as a new attempt");
ABSL_FLAG(std::string, server_id, "", "PostgreSQL store: this server's name in job leases (default host:pid:random)");
ABSL_FLAG(int, max_running, 1, "jobs run concurrently");
ABSL_FLAG(int, max_queued, 64, "queued jobs accepted before SubmitJob answers RESOURCE_EXHAUSTED");
ABSL_FLAG(double, job_time_limit, 0, "seconds a job may run before it FAILS with DEADLINE_EXCEEDED; 0 = no limit");
ABSL_FLAG(int64_t, max_input_mb, 4096, "largest mesh accepted, MiB (arrays: 8 bytes/coordinate, 4/id)");
ABSL_FLAG(int64_t, max_decoded_mb, -1,
          "largest size, MiB, that a submitted file's compressed or encoded parts (gzip, VTU zlib "
          "and base64) may decode to; over it: RESOURCE_EXHAUSTED (-1 = --max_input_mb)");
ABSL_FLAG(std::string, on_interrupted, "requeue",
          "jobs found RUNNING at start (the last process died): requeue | fail");
ABSL_FLAG(double, grace, 30, "seconds running jobs get to finish on SIGTERM/SIGINT before they are re-queued");
ABSL_FLAG(std::string, tls_cert, "", "PEM certificate chain file (TLS on when set, with --tls_key)");
ABSL_FLAG(std::string, tls_key, "", "PEM private key file");
ABSL_FLAG(std::string, tokens, "",
          "bearer token file, lines 'TOKEN [TENANT]'; when set every call but health needs "
          "'authorization: Bearer TOKEN'");
ABSL_FLAG(int, job_threads, 0,
          "engine threads per job when the job does not set option 'threads' (0 = the engine's default, all cores)");
ABSL_FLAG(bool, quiet, false, "no per-job transition lines on stderr");
ABSL_FLAG(std::string, http, "",
          "HOST:PORT of the HTTP side: the dashboard page (/), JSON (/api/...), job events as "
          "Server-Sent Events, Prometheus /metrics; off when empty (port 0 picks one); the same "
          "tokens as gRPC, TLS with --tls_cert/--tls_key");
ABSL_FLAG(int, max_attempts, 3,
          "a job found RUNNING at start that has been started this many times is FAILED, not "
          "re-queued (a job that kills the server cannot crash-loop it); 0 = no limit");
ABSL_FLAG(absl::Duration, retain, absl::ZeroDuration(),
          "terminal jobs older than this (e.g. 168h) are deleted with their events and meshes; 0 = kept");
ABSL_FLAG(bool, keep_inputs, false, "keep a job's input mesh once it is terminal (dropped by default)");
ABSL_FLAG(int64_t, tenant_max_jobs, 0, "stored jobs per tenant, any state (0 = no limit)");
ABSL_FLAG(int64_t, tenant_max_active, 0, "queued + running jobs per tenant (0 = no limit)");
ABSL_FLAG(int64_t, tenant_max_mb, 0, "MiB of stored meshes per tenant (0 = no limit)");
ABSL_FLAG(int, max_threads, 256, "threads serving gRPC calls (gRPC ResourceQuota)");
ABSL_FLAG(int, max_concurrent_streams, 64, "concurrent calls per client connection");
ABSL_FLAG(int, keepalive, 60, "seconds between the server's keepalive pings on a connection (0 = off)");
ABSL_FLAG(int, max_connection_idle, 1800, "seconds a connection without calls is kept (0 = forever)");
ABSL_FLAG(int, max_connection_age, 0, "seconds after which a connection is recycled (0 = never)");
ABSL_FLAG(int, submit_idle, 60,
          "seconds a submit may wait between two messages, and a fetch for its client to take one, "
          "before it is cancelled");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "tetflow-server (--data DIR | --store postgresql://...) [--listen HOST:PORT] [options]");
  // --help lists the flags of this file (absl's default looks for a file named after the binary).
  absl::FlagsUsageConfig usage;
  usage.contains_help_flags = [](absl::string_view file) { return absl::EndsWith(file, "server/main.cc"); };
  usage.contains_helpshort_flags = usage.contains_help_flags;
  absl::SetFlagsUsageConfig(usage);
  absl::ParseCommandLine(argc, argv);

  // Block the stop signals in every thread (they inherit the mask); this thread waits for them.
  sigset_t stop;
  sigemptyset(&stop);
  sigaddset(&stop, SIGTERM);
  sigaddset(&stop, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop, nullptr);
  // A file-size limit (RLIMIT_FSIZE) gives EFBIG on the write instead of killing the server.
  signal(SIGXFSZ, SIG_IGN);

  tetflow::server::ServerConfig c;
  c.listen = absl::GetFlag(FLAGS_listen);
  c.data_dir = absl::GetFlag(FLAGS_data);
  c.store = absl::GetFlag(FLAGS_store);
  c.jobs.lease = absl::GetFlag(FLAGS_lease);
  c.jobs.server_id = absl::GetFlag(FLAGS_server_id);
  if (c.jobs.lease < absl::Seconds(1)) {
    std::fprintf(stderr, "tetflow-server: --lease must be at least 1s\n");
    return 2;
  }
  c.jobs.max_running = absl::GetFlag(FLAGS_max_running);
  c.jobs.max_queued = absl::GetFlag(FLAGS_max_queued);
  c.jobs.time_limit_seconds = absl::GetFlag(FLAGS_job_time_limit);
  c.jobs.log = !absl::GetFlag(FLAGS_quiet);
  c.jobs.max_attempts = absl::GetFlag(FLAGS_max_attempts);
  c.jobs.retain = absl::GetFlag(FLAGS_retain);
  c.jobs.keep_inputs = absl::GetFlag(FLAGS_keep_inputs);
  c.jobs.tenant_max_jobs = absl::GetFlag(FLAGS_tenant_max_jobs);
  c.jobs.tenant_max_active = absl::GetFlag(FLAGS_tenant_max_active);
  c.jobs.tenant_max_bytes = absl::GetFlag(FLAGS_tenant_max_mb) << 20;
  c.max_threads = absl::GetFlag(FLAGS_max_threads);
  c.max_concurrent_streams = absl::GetFlag(FLAGS_max_concurrent_streams);
  c.keepalive_seconds = absl::GetFlag(FLAGS_keepalive);
  c.max_connection_idle_seconds = absl::GetFlag(FLAGS_max_connection_idle);
  c.max_connection_age_seconds = absl::GetFlag(FLAGS_max_connection_age);
  c.submit_idle_seconds = absl::GetFlag(FLAGS_submit_idle);
  c.job_threads = absl::GetFlag(FLAGS_job_threads);
  c.max_input_bytes = absl::GetFlag(FLAGS_max_input_mb) << 20;
  c.max_decoded_bytes = absl::GetFlag(FLAGS_max_decoded_mb) < 0 ? c.max_input_bytes
                                                                 : absl::GetFlag(FLAGS_max_decoded_mb) << 20;
  c.tls_cert_file = absl::GetFlag(FLAGS_tls_cert);
  c.tls_key_file = absl::GetFlag(FLAGS_tls_key);
  c.tokens_file = absl::GetFlag(FLAGS_tokens);
  c.http_listen = absl::GetFlag(FLAGS_http);
  const std::string oi = absl::GetFlag(FLAGS_on_interrupted);
  if (oi != "requeue" && oi != "fail") {
    std::fprintf(stderr, "tetflow-server: --on_interrupted must be requeue or fail, not '%s'\n", oi.c_str());
    return 2;
  }
  c.jobs.requeue_interrupted = oi == "requeue";
  if (c.jobs.max_running < 1 || c.jobs.max_queued < 1) {
    std::fprintf(stderr, "tetflow-server: --max_running and --max_queued must be >= 1\n");
    return 2;
  }

  auto server = tetflow::server::StartWithEngine(c);
  if (!server.ok()) {
    std::fprintf(stderr, "tetflow-server: %s\n", server.status().ToString().c_str());
    return 1;
  }
  // The test harness and scripts read this line to learn the port.
  std::printf("listening on %s\n", (*server)->address().c_str());
  if ((*server)->http_port() > 0) std::printf("http listening on %s\n", (*server)->http_address().c_str());
  std::fflush(stdout);

  int sig = 0;
  sigwait(&stop, &sig);
  std::fprintf(stderr, "tetflow-server: got %s\n", sig == SIGTERM ? "SIGTERM" : "SIGINT");
  (*server)->Shutdown(absl::Seconds(absl::GetFlag(FLAGS_grace)));
  server->reset();
  return 0;
}
