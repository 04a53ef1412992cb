// `tetflow watch JOB --server ADDR [--json] [--after N]`: a job's events until it ends, one line
// per step (a progress bar on a terminal) or one JSON object per line. The exit code tells how
// the job ended (0, kJobFailed, kJobCancelled).
#include "client/cpp/cli/remote_common.h"

namespace tetflow::cli {
namespace {

int RunWatch(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, RemoteBooleanFlags());
  if (p.has("help") || p.positional.size() != 1) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow watch JOB --server ADDR [--json] [--after SEQUENCE]\n%s",
                 ConnectionUsage());
    return p.has("help") ? kOk : kUsage;
  }
  int rc = kOk;
  auto c = ConnectFromArgs(p, "watch", &rc);
  if (!c) return rc;
  const int64_t after = p.has("after") ? std::atoll(p.get("after").c_str()) : 0;
  auto job = WatchAndPrint(*c, p.positional[0], p.has("json"), after);
  if (!job.ok()) return ReportError("watch", job.status());
  return ExitCodeForJob("watch", *job);
}

}  // namespace

TETFLOW_REGISTER_COMMAND("watch", "watch JOB --server ADDR [--json]",
                         "follow a job's progress, one line of statistics per step", RunWatch);

}  // namespace tetflow::cli
