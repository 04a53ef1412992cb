// Shared by the remote verbs (cmd_remote_*.cc): connection flags, engine options from flags,
// exit codes from errors and job states, and the per-step output.
//
// Connection flags of every remote verb:
//   --server ADDR       host:port (or env TETFLOW_SERVER)
//   --token-file F      bearer token file (or the token itself in env TETFLOW_TOKEN)
//   --tls               TLS with the system roots;  --tls-ca F  TLS trusting the CA in PEM file F
//   --deadline S        seconds per call (default 60);  --retry-seconds S  (default 30)
#pragma once

#include <cstdio>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/cpp/cli/command.h"
#include "client/cpp/lib/tetflow_client.h"
#include "nlohmann/json.hpp"

namespace tetflow::cli {

// Boolean flags understood by every remote verb (for ParseArgs).
std::vector<std::string> RemoteBooleanFlags(std::vector<std::string> more = {});
// Flags consumed by the connection (never engine options).
const std::set<std::string>& ConnectionFlags();
// Usage text of the connection flags.
const char* ConnectionUsage();

// Connects from the flags; prints the error and sets *exit_code on failure.
std::unique_ptr<client::Client> ConnectFromArgs(const ParsedArgs& p, const std::string& verb,
                                                int* exit_code);

// Engine options: `--set name=value` and every flag not in `known` (nor a connection flag),
// with '-' in the name read as '_' (`--outer-iterations 1` = outer_iterations=1).
absl::StatusOr<std::map<std::string, std::string>> EngineOptionsFromArgs(
    const ParsedArgs& p, const std::set<std::string>& known);

// Prints "tetflow VERB: MESSAGE" and returns the exit code for `s` (kBadInput for invalid
// input or an unknown job, kServerError for an unreachable or failing server, ...).
int ReportError(const std::string& verb, const absl::Status& s);
// 0 for SUCCEEDED, kJobFailed / kJobCancelled (with the reason on stderr) otherwise.
int ExitCodeForJob(const std::string& verb, const v1::Job& job);

// How WatchAndPrint() prints.
enum class WatchStyle {
  kWatch,    // `watch`: state changes too ("# RUNNING: started"); --json: EventToJson per event
  kImprove,  // `improve --server`: what the local `improve` prints (step lines / StepReportToJson)
};

// Watches `job_id` to its end, printing one line per step (or one JSON object per line with
// `json`) to stdout and, unless `quiet`, progress on stderr (a bar on a terminal). Returns the
// final job; `steps` (if given) receives the number of step events seen.
absl::StatusOr<v1::Job> WatchAndPrint(client::Client& c, const std::string& job_id, bool json,
                                      int64_t after_sequence = 0,
                                      WatchStyle style = WatchStyle::kWatch, bool quiet = false,
                                      int* steps = nullptr, int* rounds = nullptr);

// Parses `args` again with the server's boolean engine options as boolean flags (so that
// `--topology IN OUT` does not take IN as the value). Fails as DescribeOptions fails.
absl::StatusOr<ParsedArgs> ReparseWithServerBooleans(client::Client& c, const std::vector<std::string>& args,
                                     std::vector<std::string> booleans);

// The human line of a step event: the local `improve` line ("[ 1] patch_fairing   0.12s Q min
// ... dV ... disp ... iface dist ...h").
std::string StepLine(const v1::StepEvent& step);
// StepReportToJson of the event, without the keys the wire does not carry.
nlohmann::json StepToJson(const v1::StepEvent& step);
nlohmann::json EventToJson(const v1::JobEvent& e);
nlohmann::json JobToJson(const v1::Job& j);
std::string JobLine(const v1::Job& j);  // one line of `list`

}  // namespace tetflow::cli
