// `tetflow health --server ADDR [--service NAME] [--json]`: asks the server's grpc.health.v1
// service whether it serves; prints the status (SERVING, NOT_SERVING, ...). Exit 0 when SERVING,
// 5 otherwise (also when unreachable), so scripts and probes can use it as is. Needs no token.
#include <iostream>

#include "client/cpp/cli/remote_common.h"

namespace tetflow::cli {
namespace {

int RunHealth(const std::vector<std::string>& args) {
  ParsedArgs p = ParseArgs(args, RemoteBooleanFlags());
  if (p.has("help") || !p.positional.empty()) {
    std::fprintf(p.has("help") ? stdout : stderr,
                 "usage: tetflow health --server ADDR [--service NAME] [--json]\n"
                 "  --service NAME     a service's status (tetflow.v1.Tetflow); default: the server's\n%s",
                 ConnectionUsage());
    return p.has("help") ? kOk : kUsage;
  }
  int rc = kOk;
  auto c = ConnectFromArgs(p, "health", &rc);
  if (!c) return rc;
  const std::string service = p.get("service");
  auto status = c->Health(service);
  if (!status.ok()) return ReportError("health", status.status());
  if (p.has("json")) {
    std::cout << nlohmann::json{{"server", c->options().address}, {"service", service}, {"status", *status}}.dump()
              << std::endl;
  } else {
    std::cout << *status << std::endl;
  }
  return *status == "SERVING" ? kOk : kServerError;
}

}  // namespace

TETFLOW_REGISTER_COMMAND("health", "health --server ADDR [--service NAME]",
                         "whether the server serves (grpc.health.v1); exit 0 when SERVING", RunHealth);

}  // namespace tetflow::cli
