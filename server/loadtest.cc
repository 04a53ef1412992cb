// tetflow-loadtest: N concurrent small jobs with M watchers each against an in-process server
// on loopback (or --target ADDR), or against --servers in-process servers sharing one
// PostgreSQL --store (each job submitted to one server and watched on the others). Checks that
// every watcher got every event (dense sequence, ending in SUCCEEDED) and prints throughput,
// event latency (stored -> received) and memory figures. Not a test: a command.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include <grpcpp/grpcpp.h>

#include "core/mesh/example_meshes.h"
#include "server/mesh_convert.h"
#include "server/server.h"
#include <numeric>
#include <cstring>
#include <cstdlib>

ABSL_FLAG(int, jobs, 32, "concurrent jobs per round");
ABSL_FLAG(int, watchers, 8, "watchers per job");
ABSL_FLAG(int, rounds, 3, "rounds (memory is sampled after each)");
ABSL_FLAG(int, grid, 3, "each job's mesh: CubeGrid(n), 6 n^3 tets");
ABSL_FLAG(int, max_running, 2, "server: concurrent jobs");
ABSL_FLAG(std::string, target, "", "existing server to load (default: start one in-process)");
ABSL_FLAG(std::string, store, "",
          "PostgreSQL conninfo for the in-process servers (default: SQLite in a temporary directory)");
ABSL_FLAG(int, servers, 1, "in-process servers; more than one needs --store (they share its queue)");
ABSL_FLAG(std::string, iterations, "1", "engine outer_iterations per job");
ABSL_FLAG(int, big_grid, 0,
          "instead of the load: submit one CubeGrid(n) mesh (n=80: 3.07 M tets) in 1 MiB chunks, "
          "report the submit time, then delete the job");

namespace {

using Clock = std::chrono::steady_clock;
using tetflow::v1::Tetflow;
namespace v1 = tetflow::v1;

long RssKb(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(key, 0) == 0) return std::stol(line.substr(std::strlen(key)));
  return -1;
}

double Pct(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, size_t(p * (v.size() - 1) + 0.5))];
}

// n^3 unit cubes, 6 tets each (Kuhn), two labels in alternating slabs.
tetflow::SegmentedMesh Grid(int n) {
  return tetflow::MakeLabeledGrid(n, 1.0, [](int i, int, int) { return i % 2 ? 1 : 2; });
}

}  // namespace

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  const int n_jobs = absl::GetFlag(FLAGS_jobs), n_watch = absl::GetFlag(FLAGS_watchers);
  const std::map<std::string, std::string> job_options = {
      {"outer_iterations", absl::GetFlag(FLAGS_iterations)}, {"threads", std::string(1, '1')}};
  std::vector<std::unique_ptr<tetflow::server::TetflowServer>> servers;
  std::vector<std::string> addresses;
  if (!absl::GetFlag(FLAGS_target).empty()) addresses.push_back(absl::GetFlag(FLAGS_target));
  char tmpl[] = "/tmp/tetflow-loadtest-XXXXXX";
  const std::string data = mkdtemp(tmpl) ? std::string(tmpl) : std::string("/tmp/tetflow-loadtest");
  const std::string store = absl::GetFlag(FLAGS_store);
  const int n_servers = std::max(1, absl::GetFlag(FLAGS_servers));
  if (n_servers > 1 && store.empty()) {
    std::fprintf(stderr, "tetflow-loadtest: --servers > 1 needs --store (a shared PostgreSQL store)\n");
    return 2;
  }
  for (int i = 0; absl::GetFlag(FLAGS_target).empty() && i < n_servers; ++i) {
    tetflow::server::ServerConfig c;
    c.listen = "127.0.0.1:0";
    c.data_dir = data;
    c.store = store;
    c.jobs.max_running = absl::GetFlag(FLAGS_max_running);
    c.jobs.max_queued = std::max(64, n_jobs * 2);
    c.jobs.log = false;
    auto s = tetflow::server::StartWithEngine(c);
    if (!s.ok()) {
      std::fprintf(stderr, "tetflow-loadtest: %s\n", s.status().ToString().c_str());
      return 1;
    }
    servers.push_back(*std::move(s));
    addresses.push_back(servers.back()->address());
  }
  grpc::ChannelArguments ca;
  ca.SetMaxReceiveMessageSize(16 << 20);
  std::vector<std::unique_ptr<Tetflow::Stub>> stubs;
  for (const std::string& a : addresses)
    stubs.push_back(Tetflow::NewStub(grpc::CreateCustomChannel(a, grpc::InsecureChannelCredentials(), ca)));
  Tetflow::Stub* const stub = stubs[0].get();
  const std::string address = absl::StrJoin(addresses, ",");
  const tetflow::SegmentedMesh mesh = Grid(absl::GetFlag(FLAGS_grid));
  std::vector<v1::MeshChunk> chunks;
  tetflow::server::ForEachArrayChunk(mesh, 256 << 10, [&](const v1::MeshChunk& c) {
    chunks.push_back(c);
    return true;
  });
  std::printf("tetflow-loadtest: %s, %d jobs x %d watchers, %d rounds, %zu tets per job\n",
              address.c_str(), n_jobs, n_watch, absl::GetFlag(FLAGS_rounds), mesh.tets.size());
  if (const int big = absl::GetFlag(FLAGS_big_grid); big > 0) {
    const tetflow::SegmentedMesh m = Grid(big);
    const auto t0 = Clock::now();
    grpc::ClientContext ctx;
    v1::Job job;
    auto w = stub->SubmitJob(&ctx, &job);
    v1::SubmitJobRequest r;
    (*r.mutable_header()->mutable_options()) = {job_options.begin(), job_options.end()};
    w->Write(r);
    int64_t bytes = 0, messages = 0;
    tetflow::server::ForEachArrayChunk(m, 1 << 20, [&](const v1::MeshChunk& c) {
      *r.mutable_chunk() = c;
      bytes += int64_t(r.ByteSizeLong());
      ++messages;
      return w->Write(r);
    });
    w->WritesDone();
    grpc::Status st = w->Finish();
    const double secs = std::chrono::duration<double>(Clock::now() - t0).count();
    std::printf("big submit: %zu tets, %zu vertices, %lld messages, %.1f MB in %.2f s (%.1f MB/s): %s %s; RSS peak %ld kB\n",
                m.tets.size(), m.points.size(), (long long)messages, bytes / 1e6, secs, bytes / 1e6 / secs,
                st.ok() ? "OK" : st.error_message().c_str(), job.job_id().c_str(), RssKb("VmHWM:"));
    grpc::ClientContext dc;
    v1::DeleteJobRequest dr;
    dr.set_job_id(job.job_id());
    v1::DeleteJobResponse dresp;
    if (st.ok()) stub->DeleteJob(&dc, dr, &dresp);
    for (auto& s : servers) s->Shutdown(absl::ZeroDuration());
    return st.ok() ? 0 : 1;
  }
  const long rss0 = RssKb("VmRSS:");
  bool all_ok = true;
  for (int round = 1; round <= absl::GetFlag(FLAGS_rounds); ++round) {
    std::mutex mu;
    std::vector<double> submit_ms, job_s, first_event_ms, event_ms;
    std::atomic<int64_t> events{0};
    std::atomic<int> bad_watchers{0}, failed_jobs{0};
    const auto t0 = Clock::now();
    std::vector<std::thread> threads;
    for (int j = 0; j < n_jobs; ++j) {
      threads.emplace_back([&, j] {
        const auto s0 = Clock::now();
        grpc::ClientContext ctx;
        v1::Job job;
        auto w = stubs[size_t(j) % stubs.size()]->SubmitJob(&ctx, &job);
        v1::SubmitJobRequest r;
        r.mutable_header()->set_request_id(absl::StrCat("load-", round, "-", j, "-", data));
        r.mutable_header()->mutable_options()->insert(job_options.begin(), job_options.end());
        w->Write(r);
        for (const auto& c : chunks) {
          *r.mutable_chunk() = c;
          w->Write(r);
        }
        w->WritesDone();
        grpc::Status st = w->Finish();
        const double sub = std::chrono::duration<double, std::milli>(Clock::now() - s0).count();
        if (!st.ok()) {
          std::fprintf(stderr, "submit %d: %s\n", j, st.error_message().c_str());
          ++failed_jobs;
          return;
        }
        std::vector<std::thread> ws;
        std::vector<int64_t> counts(n_watch, 0);
        for (int k = 0; k < n_watch; ++k) {
          ws.emplace_back([&, k] {
            grpc::ClientContext wc;
            v1::WatchJobRequest req;
            req.set_job_id(job.job_id());
            // On the other servers when there are several: their events cross the database.
            auto rd = stubs[size_t(j + 1 + k) % stubs.size()]->WatchJob(&wc, req);
            v1::JobEvent e;
            int64_t expect = 1;
            bool dense = true, terminal_ok = false;
            std::vector<double> lat;
            while (rd->Read(&e)) {
              // Stored (the server's clock) -> received here (the same machine's clock).
              const double stored = double(e.time().seconds()) * 1e3 + e.time().nanos() / 1e6;
              const double now = std::chrono::duration<double, std::milli>(
                                     std::chrono::system_clock::now().time_since_epoch()).count();
              if (expect > 1) lat.push_back(now - stored);  // the first may be a replay
              if (expect == 1 && k == 0) {
                std::lock_guard<std::mutex> l(mu);
                first_event_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - s0).count());
              }
              dense &= e.sequence() == expect++;
              terminal_ok = e.has_state_change() && e.state_change().state() == v1::SUCCEEDED;
            }
            grpc::Status ws_st = rd->Finish();
            {
              std::lock_guard<std::mutex> l(mu);
              event_ms.insert(event_ms.end(), lat.begin(), lat.end());
            }
            counts[k] = expect - 1;
            if (!ws_st.ok() || !dense || !terminal_ok) ++bad_watchers;
          });
        }
        for (auto& t : ws) t.join();
        events += std::accumulate(counts.begin(), counts.end(), int64_t(0));
        if (std::count(counts.begin(), counts.end(), counts[0]) != n_watch) ++bad_watchers;
        std::lock_guard<std::mutex> l(mu);
        submit_ms.push_back(sub);
        job_s.push_back(std::chrono::duration<double>(Clock::now() - s0).count());
      });
    }
    for (auto& t : threads) t.join();
    const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
    std::printf(
        "round %d: %d jobs in %.2f s = %.2f jobs/s; events delivered %lld (%.0f/s); "
        "submit ms p50 %.1f p99 %.1f; first event ms p50 %.1f; event latency ms p50 %.1f p99 %.1f; "
        "job s p50 %.2f p99 %.2f max %.2f; "
        "bad watchers %d, failed jobs %d; RSS %ld kB (peak %ld kB)\n",
        round, n_jobs, wall, n_jobs / wall, (long long)events.load(), events.load() / wall,
        Pct(submit_ms, 0.5), Pct(submit_ms, 0.99), Pct(first_event_ms, 0.5), Pct(event_ms, 0.5),
        Pct(event_ms, 0.99), Pct(job_s, 0.5),
        Pct(job_s, 0.99), Pct(job_s, 1.0), bad_watchers.load(), failed_jobs.load(), RssKb("VmRSS:"),
        RssKb("VmHWM:"));
    std::fflush(stdout);
    all_ok &= bad_watchers == 0 && failed_jobs == 0;
  }
  std::printf("RSS start %ld kB, end %ld kB; %s\n", rss0, RssKb("VmRSS:"),
              all_ok ? "every watcher received every event" : "SOME EVENTS OR JOBS WERE LOST");
  for (auto& s : servers) s->Shutdown(absl::ZeroDuration());
  servers.clear();
  if (absl::GetFlag(FLAGS_target).empty()) std::filesystem::remove_all(data);
  return all_ok ? 0 : 1;
}
