// The production job runner: the only place the server calls the engine.
#include <cstdio>

#include "absl/strings/str_cat.h"
#include "core/pipeline/options.h"
#include "core/pipeline/pipeline.h"
#include "core/pipeline/schedule.h"
#include "server/mesh_convert.h"
#include "server/server.h"

namespace tetflow::server {

JobRunner MakeEngineRunner(JobStore* store, int default_threads) {
  return [store, default_threads](v1::Job& job, const StepSink& on_step, const CancelledFn& cancelled,
                 std::string* result) -> absl::Status {
    ImproveOptions options;
    if (default_threads > 0 && job.options().count("threads") == 0) options.threads = default_threads;
    for (const auto& [name, value] : job.options())
      if (absl::Status s = SetOption(options, name, value); !s.ok()) return s;
    auto blob = store->GetBlob(job.job_id(), "input");
    if (!blob.ok()) return blob.status();
    auto mesh = DecodeMesh(*blob);
    std::string().swap(*blob);
    if (!mesh.ok()) return mesh.status();
    ProgressEstimate progress(options);
    auto r = Improve(
        *mesh, options,
        [&](const StepReport& report) {
          v1::StepEvent e;
          StepReportToProto(report, &e);
          progress.Observe(report.step, report.iteration, report.step_seconds, report.elapsed_seconds,
                           report.counters, report.surface_only);
          e.set_progress(progress.fraction());
          e.set_remaining_seconds(progress.remaining_seconds());
          on_step(e);
        },
        cancelled);
    if (!r.ok()) return r.status();
    StatsToProto(r->initial, job.mutable_initial_stats());
    StatsToProto(r->final, job.mutable_final_stats());
    *result = EncodeMesh(*mesh);
    return absl::OkStatus();
  };
}

absl::StatusOr<std::unique_ptr<TetflowServer>> StartWithEngine(const ServerConfig& config) {
  const int threads = config.job_threads;
  return TetflowServer::Start(config, [threads](JobStore* s) { return MakeEngineRunner(s, threads); });
}

}  // namespace tetflow::server
