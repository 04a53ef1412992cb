// `tetflow improve-remote IN OUT --server ADDR [--json] [engine options]` (and `tetflow improve
// --server ADDR ...` once the local verb delegates): submit, watch, fetch in one go. Prints what
// the local `improve` prints: the input statistics, one line per step, the final statistics.
#include <unistd.h>

#include <iostream>

#include "client/cpp/cli/remote_common.h"
#include "client/cpp/cli/remote_improve.h"

namespace tetflow::cli {

int RunRemoteImprove(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, RemoteBooleanFlags({"read-locally", "binary", "compress", "keep"}));
  if (p.has("help") || p.positional.size() != 2) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow improve IN OUT --server ADDR [--json] [--out-format F] "
                 "[--binary] [--keep] [--OPTION VALUE | --set OPTION=VALUE ...]\n"
                 "  (the job is deleted from the server after the result is fetched, unless "
                 "--keep)\n%s",
                 ConnectionUsage());
    return p.has("help") ? kOk : kUsage;
  }
  const std::string& in = p.positional[0];
  const std::string& out = p.positional[1];
  if (access(in.c_str(), R_OK) != 0) {
    std::fprintf(stderr, "tetflow improve: %s: cannot read\n", in.c_str());
    return kIoError;
  }
  auto opts = EngineOptionsFromArgs(
      p, {"name", "format", "read-locally", "out-format", "binary", "compress", "keep"});
  if (!opts.ok()) return ReportError("improve", opts.status());
  WriteOptions wo;
  if (p.has("out-format")) {
    auto f = ParseFormatName(p.get("out-format"));
    if (!f.ok()) return ReportError("improve", f.status());
    wo.format = *f;
  }
  wo.binary = p.has("binary");
  wo.compress = p.has("compress");
  int rc = kOk;
  auto c = ConnectFromArgs(p, "improve", &rc);
  if (!c) return rc;
  client::SubmitOptions so;
  so.engine_options = *opts;
  so.name = p.get("name");
  so.format = p.get("format");
  so.read_locally = p.has("read-locally");
  auto job = c->SubmitFile(in, so);
  if (!job.ok()) return ReportError("improve", job.status());
  const bool json = p.has("json");
  if (!json) std::cerr << "tetflow improve: job " << job->job_id() << " on " << p.get("server") << "\n";
  auto done = WatchAndPrint(*c, job->job_id(), json);
  if (!done.ok()) return ReportError("improve", done.status());
  rc = ExitCodeForJob("improve", *done);
  if (rc != kOk) return rc;
  absl::Status s = c->FetchResultToFile(job->job_id(), out, wo);
  if (!s.ok()) return ReportError("improve", s);
  if (!json) {
    std::cout << "input:\n" << StatsToText(client::StatsFromProto(done->initial_stats()));
    std::cout << "result (" << out << "):\n"
              << StatsToText(client::StatsFromProto(done->final_stats()));
  }
  if (!p.has("keep")) c->Delete(job->job_id()).IgnoreError();
  return kOk;
}

namespace {
TETFLOW_REGISTER_COMMAND("improve-remote", "improve-remote IN OUT --server ADDR [options]",
                         "improve a mesh on a server: submit, watch, fetch", RunRemoteImprove);
}  // namespace

}  // namespace tetflow::cli
