// `tetflow submit FILE --server ADDR [--name N] [--request-id R] [--format F] [--read-locally]
//  [--watch] [--json] [engine options]`: sends the mesh, prints the job id (or the job as JSON).
#include <unistd.h>

#include <iostream>

#include "client/cpp/cli/remote_common.h"

namespace tetflow::cli {
namespace {

int RunSubmit(const std::vector<std::string>& args) {
  const std::vector<std::string> booleans = {"read-locally", "watch"};
  ParsedArgs p = ParseArgs(args, RemoteBooleanFlags(booleans));
  auto usage = [&](bool help) {
    std::fprintf(help ? stdout : stderr,
                 "usage: tetflow submit FILE --server ADDR [--name N] [--request-id R] "
                 "[--format F] [--read-locally] [--watch] [--json] [--OPTION VALUE | --set "
                 "OPTION=VALUE ...]\n%s",
                 ConnectionUsage());
    return help ? kOk : kUsage;
  };
  if (p.has("help")) return usage(true);
  if (p.positional.empty()) return usage(false);
  int rc = kOk;
  auto c = ConnectFromArgs(p, "submit", &rc);
  if (!c) return rc;
  auto reparsed = ReparseWithServerBooleans(*c, args, booleans);  // `--topology IN`: IN stays
  if (!reparsed.ok()) return ReportError("submit", reparsed.status());
  p = std::move(*reparsed);
  if (p.positional.size() != 1) return usage(false);
  const std::string path = p.positional[0];
  if (access(path.c_str(), R_OK) != 0) {
    std::fprintf(stderr, "tetflow submit: %s: cannot read\n", path.c_str());
    return kIoError;
  }
  auto opts = EngineOptionsFromArgs(p, {"name", "request-id", "format", "read-locally", "watch"});
  if (!opts.ok()) return ReportError("submit", opts.status());
  client::SubmitOptions so;
  so.engine_options = *opts;
  so.name = p.get("name");
  so.request_id = p.get("request-id");
  so.format = p.get("format");
  so.read_locally = p.has("read-locally");
  auto job = c->SubmitFile(path, so);
  if (!job.ok()) return ReportError("submit", job.status());
  if (p.has("json")) {
    std::cout << JobToJson(*job).dump() << std::endl;
  } else {
    std::cout << job->job_id() << std::endl;
  }
  if (!p.has("watch")) return kOk;
  auto done = WatchAndPrint(*c, job->job_id(), p.has("json"));
  if (!done.ok()) return ReportError("submit", done.status());
  return ExitCodeForJob("submit", *done);
}

}  // namespace

TETFLOW_REGISTER_COMMAND("submit", "submit FILE --server ADDR [options]",
                         "send a mesh to the server as a new job; prints the job id", RunSubmit);

}  // namespace tetflow::cli
