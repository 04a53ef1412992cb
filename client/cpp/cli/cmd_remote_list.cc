// `tetflow list --server ADDR [--state S[,S...]] [--json]`: this tenant's jobs, oldest first.
#include <iostream>

#include "absl/strings/str_split.h"
#include "client/cpp/cli/remote_common.h"

namespace tetflow::cli {
namespace {

int RunList(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, RemoteBooleanFlags());
  if (p.has("help") || !p.positional.empty()) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow list --server ADDR [--state QUEUED,RUNNING,...] [--json]\n%s",
                 ConnectionUsage());
    return p.has("help") ? kOk : kUsage;
  }
  std::vector<v1::JobState> states;
  if (p.has("state")) {
    for (absl::string_view s : absl::StrSplit(p.get("state"), ',', absl::SkipEmpty())) {
      auto st = client::ParseStateName(s);
      if (!st.ok()) return ReportError("list", st.status());
      states.push_back(*st);
    }
  }
  int rc = kOk;
  auto c = ConnectFromArgs(p, "list", &rc);
  if (!c) return rc;
  auto jobs = c->ListJobs(states);
  if (!jobs.ok()) return ReportError("list", jobs.status());
  for (const auto& j : *jobs) {
    if (p.has("json")) {
      std::cout << JobToJson(j).dump() << "\n";
    } else {
      std::cout << JobLine(j) << "\n";
    }
  }
  std::cout << std::flush;
  return kOk;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("list", "list --server ADDR [--state S]", "list the jobs on the server",
                         RunList);

}  // namespace tetflow::cli
