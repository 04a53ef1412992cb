// `tetflow cancel JOB --server ADDR [--wait] [--json]`: cancels a queued or running job.
#include <iostream>

#include "client/cpp/cli/remote_common.h"

namespace tetflow::cli {
namespace {

int RunCancel(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, RemoteBooleanFlags({"wait"}));
  if (p.has("help") || p.positional.size() != 1) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow cancel JOB --server ADDR [--wait] [--json]\n%s", ConnectionUsage());
    return p.has("help") ? kOk : kUsage;
  }
  int rc = kOk;
  auto c = ConnectFromArgs(p, "cancel", &rc);
  if (!c) return rc;
  auto job = c->Cancel(p.positional[0]);
  if (!job.ok()) return ReportError("cancel", job.status());
  if (p.has("wait") && !client::IsTerminal(job->state())) {
    job = c->Wait(p.positional[0]);
    if (!job.ok()) return ReportError("cancel", job.status());
  }
  if (p.has("json")) {
    std::cout << JobToJson(*job).dump() << std::endl;
  } else {
    std::cout << job->job_id() << " " << client::StateName(job->state()) << std::endl;
  }
  return kOk;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("cancel", "cancel JOB --server ADDR", "cancel a queued or running job",
                         RunCancel);

}  // namespace tetflow::cli
