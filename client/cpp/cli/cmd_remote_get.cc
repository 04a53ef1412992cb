// `tetflow get JOB [OUT] --server ADDR [--out-format F] [--binary] [--compress] [--json]`:
// with OUT, writes the result mesh there (format from the extension); without, prints the job.
#include <iostream>

#include "absl/strings/match.h"
#include "client/cpp/cli/remote_common.h"

namespace tetflow::cli {
namespace {

int RunGet(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, RemoteBooleanFlags({"binary", "compress"}));
  if (p.has("help") || p.positional.empty() || p.positional.size() > 2) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow get JOB [OUT] --server ADDR [--out-format F] [--binary] "
                 "[--compress] [--json]\n%s",
                 ConnectionUsage());
    return p.has("help") ? kOk : kUsage;
  }
  int rc = kOk;
  auto c = ConnectFromArgs(p, "get", &rc);
  if (!c) return rc;
  const std::string& id = p.positional[0];
  if (p.positional.size() == 1) {
    auto job = c->GetJob(id);
    if (!job.ok()) return ReportError("get", job.status());
    if (p.has("json")) {
      std::cout << JobToJson(*job).dump(1) << std::endl;
    } else {
      std::cout << JobLine(*job) << std::endl;
      if (!job->error().message().empty()) std::cout << "error: " << job->error().message() << "\n";
      if (job->has_final_stats())
        std::cout << "final:\n" << StatsToText(client::StatsFromProto(job->final_stats()));
    }
    return kOk;
  }
  WriteOptions wo;
  if (p.has("out-format")) {
    auto f = ParseFormatName(p.get("out-format"));
    if (!f.ok()) return ReportError("get", f.status());
    wo.format = *f;
  }
  wo.binary = p.has("binary");
  wo.compress = p.has("compress");
  const std::string& out = p.positional[1];
  absl::Status s = c->FetchResultToFile(id, out, wo);
  if (!s.ok()) {
    if (absl::StartsWith(s.message(), out + ":")) {
      std::fprintf(stderr, "tetflow get: %s\n", std::string(s.message()).c_str());
      return kIoError;
    }
    return ReportError("get", s);
  }
  std::fprintf(stderr, "tetflow get: wrote %s\n", out.c_str());
  return kOk;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("get", "get JOB [OUT] --server ADDR",
                         "write a job's result mesh to OUT (any format), or show the job", RunGet);

}  // namespace tetflow::cli
