// `tetflow delete JOB... --server ADDR`: deletes jobs with their events and meshes (a queued or
// running job is cancelled first).
#include "client/cpp/cli/remote_common.h"

namespace tetflow::cli {
namespace {

int RunDelete(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, RemoteBooleanFlags());
  if (p.has("help") || p.positional.empty()) {
    std::fprintf(p.has("help") ? stdout : stderr, "usage: tetflow delete JOB... --server ADDR\n%s",
                 ConnectionUsage());
    return p.has("help") ? kOk : kUsage;
  }
  int rc = kOk;
  auto c = ConnectFromArgs(p, "delete", &rc);
  if (!c) return rc;
  for (const auto& id : p.positional) {
    absl::Status s = c->Delete(id);
    if (!s.ok()) rc = ReportError("delete", s);
  }
  return rc;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("delete", "delete JOB... --server ADDR",
                         "delete jobs, their events and meshes", RunDelete);

}  // namespace tetflow::cli
