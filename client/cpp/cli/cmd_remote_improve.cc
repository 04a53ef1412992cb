// `tetflow improve-remote IN OUT --server ADDR [--json] [--quiet] [engine options]` (and `tetflow
// improve --server ADDR ...`, which delegates here): submit, watch, fetch in one go. Prints what
// the local `improve` prints: one line per step (one JSON object per step with --json) on
// stdout, progress and the closing "wrote OUT" line on stderr.
#include <unistd.h>

#include <iostream>

#include "client/cpp/cli/remote_common.h"
#include "client/cpp/cli/remote_improve.h"

namespace tetflow::cli {

int RunRemoteImprove(const std::vector<std::string>& args) {
  const std::vector<std::string> booleans = {"read-locally", "binary", "compress", "keep", "quiet",
                                             "allow-degenerate"};
  ParsedArgs p = ParseArgs(args, RemoteBooleanFlags(booleans));
  auto usage = [&](bool help) {
    std::fprintf(help ? stdout : stderr,
                 "usage: tetflow improve IN OUT --server ADDR [--json] [--quiet] [--out-format F] "
                 "[--binary] [--keep] [--OPTION VALUE | --set OPTION=VALUE ...]\n"
                 "  (the job is deleted from the server after the result is fetched, unless "
                 "--keep)\n%s",
                 ConnectionUsage());
    return help ? kOk : kUsage;
  };
  if (p.has("help")) return usage(true);
  if (p.positional.empty() || p.positional.size() > 2) return usage(false);
  int rc = kOk;
  auto c = ConnectFromArgs(p, "improve", &rc);
  if (!c) return rc;
  auto reparsed = ReparseWithServerBooleans(*c, args, booleans);  // `--topology IN`: IN stays
  if (!reparsed.ok()) return ReportError("improve", reparsed.status());
  p = std::move(*reparsed);
  if (p.positional.size() != 2) return usage(false);
  const std::string in = p.positional[0];
  const std::string out = p.positional[1];
  if (access(in.c_str(), R_OK) != 0) {
    std::fprintf(stderr, "tetflow improve: %s: cannot read\n", in.c_str());
    return kIoError;
  }
  auto opts = EngineOptionsFromArgs(
      p, {"name", "format", "read-locally", "out-format", "binary", "compress", "keep", "quiet",
         "allow-degenerate"});
  if (!opts.ok()) return ReportError("improve", opts.status());
  WriteOptions wo;
  if (p.has("out-format")) {
    auto f = ParseFormatName(p.get("out-format"));
    if (!f.ok()) return ReportError("improve", f.status());
    wo.format = *f;
  }
  wo.binary = p.has("binary");
  wo.compress = p.has("compress");
  client::SubmitOptions so;
  so.engine_options = *opts;
  so.name = p.get("name");
  so.format = p.get("format");
  so.read_locally = p.has("read-locally");
  auto job = c->SubmitFile(in, so);
  if (!job.ok()) return ReportError("improve", job.status());
  const bool json = p.has("json"), quiet = p.has("quiet");
  if (!quiet)
    std::fprintf(stderr, "tetflow improve: job %s on %s\n", job->job_id().c_str(),
                 c->options().address.c_str());
  int steps = 0, rounds = 0;
  auto done = WatchAndPrint(*c, job->job_id(), json, 0, WatchStyle::kImprove, quiet, &steps, &rounds);
  if (!done.ok()) return ReportError("improve", done.status());
  rc = ExitCodeForJob("improve", *done);
  if (rc != kOk) return rc;
  absl::Status s = c->FetchResultToFile(job->job_id(), out, wo);
  if (!s.ok()) return ReportError("improve", s);
  if (!quiet) {
    std::fprintf(stderr, "tetflow: wrote %s (%lld vertices, %lld tets, %d steps in %d rounds)\n",
                 out.c_str(), static_cast<long long>(done->final_stats().vertices()),
                 static_cast<long long>(done->final_stats().tets()), steps, rounds);
  }
  if (!p.has("keep")) c->Delete(job->job_id()).IgnoreError();
  return kOk;
}

namespace {
TETFLOW_REGISTER_COMMAND("improve-remote", "improve-remote IN OUT --server ADDR [options]",
                         "improve a mesh on a server: submit, watch, fetch", RunRemoteImprove);
}  // namespace

}  // namespace tetflow::cli
